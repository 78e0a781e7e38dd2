"""The studies' runner, on Dask: task(i) for i in 0 to n - 1 on a
LocalCluster or a running scheduler, each record streamed to a JSON-lines
file as it finishes beside the study's identity (campaign.json), a task
that raises or whose worker dies a failed record; --resume keeps the
records already there once each is checked against the study's."""

import contextlib
import json
import logging
import os
import socket
import threading
from pathlib import Path

import dask
from distributed import Client, LocalCluster, as_completed
from distributed.comm import parse_address
from distributed.comm.addressing import parse_host_port
from tqdm import tqdm

from quadbat_drake.cli import MAX_WORKERS, check_count, directory_argument
from quadbat_drake.outputs import write_atomically
from quadbat_drake.scenario.rules import shown

CONNECT_TIMEOUT = 10  # s, to reach a running scheduler


class CampaignError(ValueError):
    """A study that cannot run: an unreachable scheduler, or a --resume
    that does not match the campaign in the directory."""


def add_campaign_options(parser, *, output_dir: Path, kept: str) -> None:
    """A campaign script's --workers, --scheduler, --output-dir (default
    `output_dir`) and --resume (keeping `kept`, e.g. "the runs already in
    runs.jsonl") on the argparse `parser`."""
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="LocalCluster worker processes (default: the "
                             "CPU count)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="a running Dask scheduler to submit to")
    parser.add_argument("--output-dir", type=directory_argument,
                        default=output_dir)
    parser.add_argument("--resume", action="store_true",
                        help=f"keep {kept}")


def check_workers(parser, args) -> None:
    """parser.error unless add_campaign_options' --workers is in range."""
    check_count(parser, "--workers", args.workers, most=MAX_WORKERS)


@contextlib.contextmanager
def open_client(workers: int, scheduler: str | None = None):
    """A Dask client of a new LocalCluster of `workers` single-threaded
    worker processes or, given `scheduler`, of the running scheduler at
    that address (CampaignError if it cannot be reached). Quiets
    distributed's logging to errors."""
    logging.getLogger("distributed").setLevel(logging.ERROR)
    # A task that has been running on two workers that died is failed.
    # The workers' statistical profiler and 20 ms event-loop ticks take
    # the GIL from the simulation (Python), slowing every case: off, and
    # ticks at 1 s. Workers of a running --scheduler keep their own
    # configuration.
    with dask.config.set({"distributed.scheduler.allowed-failures": 1,
                          "distributed.worker.profile.enabled": False,
                          "distributed.admin.tick.interval": "1s"}):
        if scheduler is None:
            # No dashboard; the scheduler's HTTP routes on a free port.
            with LocalCluster(n_workers=workers, threads_per_worker=1,
                              processes=True, dashboard_address=None,
                              scheduler_kwargs={"dashboard_address": ":0"},
                              silence_logs=logging.ERROR) as cluster, \
                    Client(cluster) as client:
                yield client
            return
        with _connected(scheduler) as client:
            yield client


def _connected(scheduler: str) -> Client:
    """A Client of the scheduler at `scheduler`, or CampaignError within
    CONNECT_TIMEOUT (and a little): a peer that answers but speaks no
    Dask (an HTTP server) would otherwise hold the handshake forever, so
    the Client is made on a daemon thread, left behind if it hangs. A
    TCP address that refuses the connection (nothing listens) is refused
    at once, not after the Client's retries for CONNECT_TIMEOUT."""
    try:
        protocol, location = parse_address(scheduler)
        host_port = parse_host_port(location)
    except ValueError:  # not an address: the Client says why
        protocol = None
    if protocol in ("tcp", "tls"):
        try:
            socket.create_connection(host_port,
                                     timeout=CONNECT_TIMEOUT).close()
        except OSError as e:
            raise CampaignError(
                f"--scheduler {scheduler}: cannot connect ({e})") from None
    made = {}

    def connect():
        try:
            made["client"] = Client(scheduler, timeout=CONNECT_TIMEOUT)
        except Exception as e:  # noqa: BLE001 -- reported below
            made["error"] = e
    thread = threading.Thread(target=connect, daemon=True)
    thread.start()
    thread.join(CONNECT_TIMEOUT + 2)
    if "client" in made:
        return made["client"]
    reason = (f"cannot connect ({made['error']})" if "error" in made else
              f"no Dask scheduler answered within {CONNECT_TIMEOUT} s")
    raise CampaignError(f"--scheduler {scheduler}: {reason}")


def error_failure(error: Exception) -> tuple[str, str]:
    """(failure, message) of a run that raised `error`, for its failed
    record: "error: Type: " and the message's first line, and the whole
    message (the type's name if it has none)."""
    message = str(error) or type(error).__name__
    return (f"error: {type(error).__name__}: {message.splitlines()[0]}",
            message)


def stream_records(client: Client, task, indices, failed):
    """Yields the record task(i) of each i in `indices`, run on `client`'s
    workers, as it finishes; a task that fails there (its worker died, it
    was cancelled) gives the record failed(i, error)."""
    futures = {client.submit(task, i, pure=False, retries=0): i
               for i in indices}
    for future in as_completed(futures):
        index = futures.pop(future)
        try:
            record = future.result()
        except Exception as e:  # noqa: BLE001 -- KilledWorker and the like
            record = failed(index, e)
        yield record


def run_records(client: Client, task, count: int, *, directory: Path,
                identity: dict, resume: bool = False, failed,
                extendable: str = "cases", records_file: str = "cases.jsonl",
                desc: str | None = None, unit: str = "case",
                postfix=None) -> tuple[list[dict], int]:
    """Runs task(i) (a record: a dict whose "case" is i) for i in 0 to
    `count` - 1 on `client`, streaming the records to
    directory/`records_file` as they finish, behind a tqdm bar of `unit`s
    (postfix(records): its text). The campaign's `identity` (a dict of
    JSON values: config, scenario and options) goes to
    directory/campaign.json; with `resume`, the records of the same
    identity already in the file are kept and not run again (every key
    but "config" and `extendable`, the one that may grow, must match).
    failed(i, error): the record of a task that raised on its worker.
    Returns every record of the file and the number run."""
    path = directory / records_file
    records = _start(directory, identity, path, resume, extendable,
                     count=count, failed=failed)
    done = {r["case"] for r in records}
    todo = [i for i in range(count) if i not in done]
    with path.open("a") as f, tqdm(total=len(records) + len(todo),
                                   initial=len(records), desc=desc,
                                   unit=unit) as bar:
        for record in stream_records(client, task, todo, failed):
            f.write(json.dumps(record) + "\n")
            f.flush()
            records.append(record)
            if postfix is not None:
                bar.set_postfix_str(postfix(records), refresh=False)
            bar.update()
    return records, len(todo)


def _start(directory: Path, identity: dict, path: Path, resume: bool,
           extendable: str, *, count: int, failed) -> list[dict]:
    """Writes directory/campaign.json and a `path` of the records to keep:
    none, or with `resume` the complete ones already there, which are
    returned once checked (_check_resume, _check_records: nothing is
    written when they are refused)."""
    identity = json.loads(json.dumps(identity))
    records = []
    if resume and path.exists():
        _check_resume(directory / "campaign.json", identity, extendable)
        records = read_records(path)
        _check_records(path, records, count, failed, extendable)
    write_atomically(path, "".join(json.dumps(r) + "\n"
                                   for r in records).encode())
    write_atomically(directory / "campaign.json",
                     (json.dumps(identity, indent=1) + "\n").encode())
    return records


def _check_resume(path: Path, identity: dict, extendable: str) -> None:
    """CampaignError unless the campaign in `path` has the `identity`
    (all but its config and `extendable`), naming the first option that
    differs."""
    try:
        previous = json.loads(path.read_bytes())
    except OSError as e:
        raise CampaignError(f"--resume: cannot read {path} "
                            f"({e.strerror})") from None
    except ValueError:  # not JSON, or not UTF-8
        raise CampaignError(f"--resume: {path} is not a campaign's (not "
                            "JSON)") from None
    if not isinstance(previous, dict):
        raise CampaignError(f"--resume: {path} is not a campaign's (not a "
                            "mapping)")
    for key, value in identity.items():
        if key in ("config", extendable) or previous.get(key) == value:
            continue
        if key == "scenario":
            raise CampaignError(
                f"--resume: the scenario of --config {identity['config']} "
                f"differs from the campaign's ({path})")
        raise CampaignError(
            f"--resume: --{key} {value} differs from the campaign's "
            f"{previous.get(key)} ({path})")


def _check_records(path: Path, records: list, count: int, failed,
                   extendable: str) -> None:
    """CampaignError naming the file and line of the first of `records`
    (those of `path` kept to resume) that is not one the campaign would
    have written: a mapping with an index ("case") below `count`, once,
    the keys of the campaign's record of that index (failed(i, error)
    makes one) and, where that record's values are not None, their
    types, and its seed (and learning, for a juggling run)."""
    lines = {}
    for number, record in enumerate(records, 1):
        where = f"--resume: {path}: line {number}"
        index = record.get("case") if isinstance(record, dict) else None
        if type(index) is not int:
            raise CampaignError(f"{where} is not a record (no case index)")
        if not 0 <= index < count:
            raise CampaignError(f"{where}: case {index} is beyond the "
                                f"campaign's {count} (--{extendable})")
        if index in lines:
            raise CampaignError(f"{where}: case {index} again (line "
                                f"{lines[index]})")
        lines[index] = number
        expected = failed(index, CampaignError("a template"))
        missing = sorted(set(expected) - set(record))
        extra = sorted(set(record) - set(expected))
        if missing or extra:
            key, kind = (missing[0], "no") if missing else (extra[0],
                                                             "an unknown")
            raise CampaignError(f"{where}: {kind} key {key!r}")
        for key, value in expected.items():
            if value is None or record[key] is None:
                continue
            if not _same_kind(record[key], value):
                raise CampaignError(
                    f"{where}: {key} is {shown(record[key])}, not a "
                    f"{type(value).__name__}")
        for key in ("seed", "learning"):
            if key in expected and record[key] != expected[key]:
                raise CampaignError(
                    f"{where}: {key} {shown(record[key])} is not case "
                    f"{index}'s ({expected[key]!r}): another campaign's "
                    "record")


def _same_kind(value, like) -> bool:
    """Whether `value` has the JSON type of `like` (an int is a number,
    a bool is not)."""
    if isinstance(like, bool) or isinstance(value, bool):
        return isinstance(value, bool) and isinstance(like, bool)
    if isinstance(like, (int, float)):
        return isinstance(value, (int, float))
    return isinstance(value, type(like))


def read_records(path: Path) -> list[dict]:
    """The records of a cases.jsonl file in file order, without a final
    line cut short (by a campaign killed while writing it)."""
    try:
        lines = path.read_bytes().splitlines()
    except OSError as e:
        raise CampaignError(f"--resume: cannot read {path} "
                            f"({e.strerror})") from None
    records = []
    for number, line in enumerate(lines, 1):
        try:
            records.append(json.loads(line))
        except ValueError:  # not JSON, or not UTF-8
            if number < len(lines):
                raise CampaignError(f"--resume: {path}: line {number} is "
                                    "not a record (not JSON)") from None
    return records
