"""Loading a scenario from YAML: its keys and types checked against the
schema with the key path in each message, then Drake's yaml_load_typed,
then validate."""

import dataclasses
import re
import stat
import sys
import typing
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_load_typed

from quadbat_drake.scenario.checks import validate
from quadbat_drake.scenario.control import ControllerParams
from quadbat_drake.scenario.kinds import (
    controller_kinds, controller_type, kind_of)
from quadbat_drake.scenario.rules import ScenarioError, cut_short, shown
from quadbat_drake.scenario.schema import DEFAULT_KIND, Scenario
from quadbat_drake.scenario.types import check_type, field_types


DEFAULT_SCENARIO_PATH = (
    Path(__file__).resolve().parents[1] / "scenarios"
    / "paper_experiment.yaml")


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads exponent floats without a dot or an
    exponent sign (1e-6, 1.5e3) as numbers, as YAML 1.2 and Drake's
    yaml_load_typed do; PyYAML's YAML 1.1 rules read them as strings.
    A key given twice in one mapping is a ScenarioError naming its path
    and both lines (PyYAML, and Drake, would keep the last)."""

    def __init__(self, stream):
        super().__init__(stream)
        self._paths = {}  # node -> key path of the mapping ("ball.")
        self._named = set()  # ids of the nodes named (an alias: once)

    def _name(self, node, path: str) -> None:
        """Records the key path of the mappings in `node`, at `path` (a
        node an alias repeats keeps its first path)."""
        if id(node) in self._named:
            return
        self._named.add(id(node))
        if isinstance(node, yaml.MappingNode):
            self._paths[node] = path + "."
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                self._name(item, f"{path}[{i}]")

    def construct_mapping(self, node, deep=False):
        # A parent mapping is constructed before its children, so each
        # names its own before they are.
        path = self._paths.get(node, "")
        lines = {}
        for key_node, value_node in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue  # `<<`: its keys may be overridden
            key = self.construct_object(key_node)
            if not isinstance(key, typing.Hashable):
                break  # SafeLoader's error: invalid YAML
            line = key_node.start_mark.line + 1
            if key in lines:
                raise ScenarioError(f"{path}{key}: duplicate key (lines "
                                    f"{lines[key]} and {line})")
            lines[key] = line
            self._name(value_node, f"{path}{key}")
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def _check_raw(raw, cls, prefix: str) -> None:
    """Checks the raw YAML mapping against struct `cls` (the controller's
    section: against its kind's dataclass): unknown keys and wrong types,
    with the key path in the message."""
    if not isinstance(raw, dict):
        where = prefix.rstrip(".") or "scenario"
        raise ScenarioError(f"{where}: expected a mapping, got {shown(raw)}")
    if cls is ControllerParams:
        cls = controller_section(raw, prefix)
    hints = field_types(cls)
    for key, value in raw.items():
        path = f"{prefix}{key}"
        if path in MOVED:
            raise ScenarioError(f"{path}: is now {MOVED[path]}")
        if key not in hints:
            raise ScenarioError(f"{path}: {_unknown(key, cls)}")
        check_type(value, hints[key], path, _check_mapping)


def controller_section(raw: dict, prefix: str = "controller.") -> type:
    """The dataclass of the controller section `raw` (a mapping, at
    `prefix`): its kind's (DEFAULT_KIND when it names none)."""
    kind = raw.get("kind", DEFAULT_KIND)
    if not isinstance(kind, str) or kind not in controller_kinds():
        raise ScenarioError(
            f"{prefix}kind: must be one of {', '.join(controller_kinds())}, "
            f"got {shown(kind)}")
    return controller_type(kind)


def _unknown(key, cls) -> str:
    """Why `key` is no key of struct `cls`, and the keys it has."""
    known = ", ".join(field_types(cls))
    if not issubclass(cls, ControllerParams):
        return f"unknown key (known keys: {known})"
    owners = [kind for kind in controller_kinds()
              if key in field_types(controller_type(kind))]
    return (f"unknown key for controller.kind {kind_of(cls)}"
            + (f", a key of {', '.join(owners)}" if owners else "")
            + f" (its keys: {known})")


def _check_mapping(raw, cls, path: str) -> None:
    """_check_raw of the mapping at `path` (check_type's struct)."""
    _check_raw(raw, cls, path + ".")


# Keys moved to another section: old path -> new path.
MOVED = {
    "geometric": "controller (with kind: geometric)",
    "controller.planner": "planner.kind",
    **{f"controller.{name}": f"planner.{name}" for name in (
        "reference", "segment_two_duration", "segment_two_range",
        "return_duration")},
}


# Scenario files renamed: old name -> (file, variant), still loaded with a
# one-line notice on stderr.
RENAMED = {
    f"table2_target_x_{sign}_{x}.yaml": ("table2.yaml", f"target_x_{sign}_{x}")
    for sign in ("minus", "plus") for x in ("0.5", "1.0")}


def load_scenario(path: str | Path | None = None, *,
                  variant: str | None = None,
                  overrides: typing.Sequence[str] = ()) -> Scenario:
    """Loads and validates a scenario YAML file (default: the paper's);
    the Scenario is settled. `variant` names one scenario of a file of
    named variants (its root's children, Drake's child_name); each of
    `overrides`, "KEY=VALUE" (KEY a dotted path, VALUE YAML), sets one
    value over the file's."""
    path = Path(path) if path is not None else DEFAULT_SCENARIO_PATH
    if not path.exists() and path.name in RENAMED and variant is None:
        renamed, variant = RENAMED[path.name]
        print(f"notice: {path} is now {renamed} --variant {variant}",
              file=sys.stderr)
        path = path.with_name(renamed)
    text = _read(path)
    return scenario_from_yaml(text, source=str(path), variant=variant,
                              overrides=overrides)


def load_task_scenario(path: str | Path, *, juggling: bool, instead: str,
                       passing: bool = False,
                       variant: str | None = None,
                       overrides: typing.Sequence[str] = ()) -> Scenario:
    """load_scenario for a script of one task: a batting scenario
    (`juggling` false), a juggling one, or with `passing` a passing one.
    One of another task is a ScenarioError naming juggling.enabled and
    `instead`, what to do with it, or passing.enabled and the script that
    flies it."""
    scenario = load_scenario(path, variant=variant, overrides=overrides)
    enabled = scenario.juggling.enabled
    if enabled != juggling:
        raise ScenarioError(
            f"{path}: juggling.enabled is {str(enabled).lower()} (a "
            f"{'juggling' if enabled else 'batting'} scenario: {instead})")
    if juggling and scenario.passing.enabled != passing:
        raise ScenarioError(
            f"{path}: passing.enabled is "
            f"{str(scenario.passing.enabled).lower()} ("
            + ("a passing scenario: fly it with pass_ball.py)"
               if scenario.passing.enabled
               else "one vehicle: fly it with juggle.py)"))
    return scenario


def variants(path: str | Path) -> list[str]:
    """The variant names of a file of named variants, in file order (none
    for a scenario file)."""
    raw = _parse(_read(Path(path)), str(path))
    return list(raw) if _is_variants(raw) else []


MAX_SCENARIO_BYTES = 1_000_000  # a scenario file is a few kB
# values a document may expand to through its aliases (a scenario has
# about 200): more is an alias bomb, refused before it is walked
MAX_YAML_VALUES = 100_000
MAX_REASON = 120  # characters of PyYAML's reason a message keeps


def _read(path: Path) -> str:
    """The text of the scenario file at `path`: a regular file of at most
    MAX_SCENARIO_BYTES, checked before it is read."""
    try:
        status = path.stat()
        if not stat.S_ISREG(status.st_mode):
            raise ScenarioError(f"{path}: not a regular file")
        if status.st_size > MAX_SCENARIO_BYTES:
            raise ScenarioError(
                f"{path}: {status.st_size} bytes, more than a scenario "
                f"file may have ({MAX_SCENARIO_BYTES})")
        return path.read_text()
    except OSError as e:
        raise ScenarioError(f"{path}: cannot read scenario file "
                            f"({e.strerror})") from None
    except UnicodeDecodeError as e:
        raise ScenarioError(f"{path}: invalid YAML (not UTF-8 text at byte "
                            f"{e.start})") from None


def _expanded_size(node, sizes: dict) -> int:
    """The number of values `node` stands for, its aliases expanded
    (`sizes`: id -> size of the nodes counted, so each once)."""
    if id(node) not in sizes:
        sizes[id(node)] = 1  # a node inside itself: counted once
        children = node.value if isinstance(node, yaml.SequenceNode) else (
            [n for pair in node.value for n in pair]
            if isinstance(node, yaml.MappingNode) else [])
        sizes[id(node)] = 1 + sum(_expanded_size(c, sizes)
                                  for c in children)
    return sizes[id(node)]


def _parse(text: str, source: str):
    """The YAML document in `text`, read with _Loader (None if empty); a
    ScenarioError that keeps PyYAML's reason and line."""
    loader = None
    try:
        loader = _Loader(text)  # it reads the first characters already
        node = loader.get_single_node()
        if node is None:
            return None
        if _expanded_size(node, {}) > MAX_YAML_VALUES:
            raise ScenarioError(f"{source}: invalid YAML: its aliases "
                                f"expand it to more than {MAX_YAML_VALUES} "
                                "values")
        return loader.construct_document(node)
    except yaml.reader.ReaderError as e:
        raise ScenarioError(
            f"{source}: invalid YAML at byte {e.position}: character "
            f"#x{e.character:04x} is not allowed") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        reason = ", ".join(str(part) for part in (
            getattr(e, "context", None), getattr(e, "problem", None))
            if part)
        raise ScenarioError(f"{source}: invalid YAML{where}"
                            + (f": {cut_short(reason, MAX_REASON)}"
                               if reason else "")
                            ) from None
    finally:
        if loader is not None:
            loader.dispose()


def _is_variants(raw) -> bool:
    """A root of named scenarios: mappings of Scenario keys, under names
    that are none (a misspelt section is not a variant)."""
    keys = set(field_types(Scenario))
    return (isinstance(raw, dict) and bool(raw)
            and all(isinstance(v, dict) and set(v) <= keys
                    for v in raw.values())
            and not set(raw) & keys)


def _override(raw: dict, setting: str) -> None:
    """Sets KEY=VALUE (KEY a dotted path, VALUE YAML) in `raw`."""
    key, equals, value = setting.partition("=")
    if not equals or not key or not all(key.split(".")):
        raise ScenarioError(f"--set {setting}: expected KEY=VALUE, KEY a "
                            "dotted path such as ball.radius")
    section = raw
    *parents, name = key.split(".")
    for i, part in enumerate(parents):
        section = section.setdefault(part, {})
        if not isinstance(section, dict):
            raise ScenarioError(f"--set {setting}: "
                                f"{'.'.join(parents[:i + 1])} is not a "
                                "section")
    section[name] = _parse(value, f"--set {setting}")


def scenario_from_yaml(text: str, *, source: str = "<string>",
                       variant: str | None = None,
                       overrides: typing.Sequence[str] = ()) -> Scenario:
    """Parses and validates scenario YAML text (its `variant`, with the
    `overrides` of load_scenario); the Scenario is settled."""
    document = _parse(text, source)
    raw = {} if document is None else document
    if variant is not None:
        if not _is_variants(raw) or variant not in raw:
            known = ", ".join(raw) if _is_variants(raw) else "none"
            raise ScenarioError(f"{source}: no variant {shown(variant)} "
                                f"(its variants: {known})")
        raw = raw[variant]
    elif _is_variants(raw):
        raise ScenarioError(f"{source}: a file of named variants "
                            f"({', '.join(raw)}): choose one (--variant)")
    if not isinstance(raw, dict):
        _check_raw(raw, Scenario, "")  # the root must be a mapping
    for setting in overrides:
        _override(raw, setting)
    _check_raw(raw, Scenario, "")
    # Drake's loader reads the sections, and the controller's against its
    # kind's dataclass, each into a copy of the defaults (the controller's
    # holds no derived value: the file's values are its only settings).
    rest = {key: value for key, value in raw.items() if key != "controller"}
    section = raw.get("controller", {})
    cls = controller_section(section)
    try:
        loaded = yaml_load_typed(schema=Scenario, defaults=Scenario(),
                                 data=yaml.safe_dump(rest))
        loaded.controller = yaml_load_typed(schema=cls, defaults=cls(),
                                            data=yaml.safe_dump(section))
    except Exception as e:  # noqa: BLE001 -- the pre-check should catch all
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise ScenarioError(f"{source}: {first}") from None
    # The settings checked, a new Scenario settles them.
    return dataclasses.replace(validate(loaded))
