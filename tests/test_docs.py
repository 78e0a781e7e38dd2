"""The documents a newcomer reads (README.md, docs/) and the package's
layout: short README, links that resolve, each generated block written by
the one script it names, the README's headline figures as in
docs/results.md, small modules, layouts in signals.py alone; and the block
writer itself (scripts/docs_blocks.py)."""

import ast
import graphlib
import re
import subprocess
from pathlib import Path

import pytest

import docs_blocks

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))
RESULTS = ROOT / "docs" / "results.md"
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
BEGIN = re.compile(r"<!-- BEGIN (.+?): written by scripts/(\S+) -->")


def _headings(page: Path) -> list:
    """(line number, level, GitHub's anchor) of each heading of `page`
    outside its code blocks."""
    headings, code = [], False
    for i, line in enumerate(page.read_text().splitlines()):
        code ^= line.startswith("```")
        if line.startswith("#") and not code:
            title = line.lstrip("#").strip().lower()
            anchor = re.sub(r"\s", "-", re.sub(r"[^\w\s-]", "", title))
            headings.append((i, len(line) - len(line.lstrip("#")), anchor))
    return headings


def _anchors(page: Path) -> set:
    return {anchor for _, _, anchor in _headings(page)}


def _section(page: Path, anchor: str) -> str:
    """The text of `page` under the heading of `anchor`, up to the next
    heading of the same or a higher level."""
    lines = page.read_text().splitlines()
    headings = _headings(page)
    for k, (i, level, name) in enumerate(headings):
        if name == anchor:
            end = next((j for j, lower, _ in headings[k + 1:]
                        if lower <= level), len(lines))
            return "\n".join(lines[i + 1:end])
    raise AssertionError(f"{page.name} has no #{anchor}")


def test_readme_is_short():
    assert len(README.read_text().splitlines()) <= 250


@pytest.mark.parametrize("page", [README, *DOCS], ids=lambda p: p.name)
def test_every_link_resolves(page):
    """Every relative link or image of `page` names a file of the
    checkout, and its #anchor a heading of that file."""
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
    links = LINK.findall(text)
    assert links or page.name == "errors.md"
    for link in links:
        if re.match(r"[a-z]+://", link):
            continue
        path, _, anchor = link.partition("#")
        target = (page.parent / path).resolve() if path else page
        assert target.exists(), f"{page.name}: {link}"
        if anchor:
            assert anchor in _anchors(target), f"{page.name}: {link}"


def test_every_block_is_in_results_and_written_by_one_script():
    """Each generated block sits in docs/results.md, once, and names an
    existing script that writes docs blocks; its first line is the
    provenance of that script."""
    for page in [README, *DOCS]:
        if page != RESULTS:
            assert "<!-- BEGIN" not in page.read_text(), page.name
    text = RESULTS.read_text()
    blocks = BEGIN.findall(text)
    assert len(blocks) >= 15
    names = [name for name, _ in blocks]
    assert len(set(names)) == len(names), "a block name used twice"
    assert text.count("<!-- BEGIN") == len(blocks)
    for name, script in blocks:
        source = (ROOT / "scripts" / script).read_text()
        assert "replace_docs_block(" in source and "--update-docs" in source
        body = text.split(f"<!-- BEGIN {name}: written by scripts/{script} "
                          "-->\n", 1)[1]
        assert f"\n<!-- END {name} -->" in body, name
        assert body.startswith(f"Measured by `scripts/{script}"), name


def _headline_rows():
    table = README.read_text().split("| result | measured | details |")[1]
    rows = []
    for line in table.splitlines()[2:]:
        if not line.startswith("|"):
            break
        _, result, measured, details, _ = line.split("|")
        rows.append((result.strip(), measured.strip(), details.strip()))
    return rows


@pytest.mark.parametrize("row", _headline_rows(), ids=lambda r: r[0][:40])
def test_headline_figures_are_those_of_results(row):
    """Each number of the README's headline table is in the section of
    docs/results.md its row links to."""
    _, measured, details = row
    anchor = re.search(r"\(docs/results\.md#([\w-]+)\)", details).group(1)
    section = _section(RESULTS, anchor)
    numbers = re.findall(r"\d+(?:\.\d+)?", measured)
    assert numbers
    for number in numbers:
        assert re.search(rf"(?<![\d.]){re.escape(number)}(?![\d])",
                         section), f"{number} not in #{anchor}"


def test_no_module_above_500_lines():
    for module in (ROOT / "quadbat_drake").rglob("*.py"):
        lines = len(module.read_text().splitlines())
        assert lines <= 500, f"{module.relative_to(ROOT)}: {lines} lines"


def _package_imports() -> dict[str, set[str]]:
    """Each module of the package (dotted name) -> the package's modules
    it imports anywhere in it (a package's name is its __init__.py; a
    parent package's __init__.py that Python runs first is not
    counted)."""
    package = ROOT / "quadbat_drake"
    names = {}
    for path in package.rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        names[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] \
            = path
    graph = {}
    for name, path in names.items():
        imported = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module:
                imported |= {f"{node.module}.{a.name}" for a in node.names
                             if f"{node.module}.{a.name}" in names}
                imported.add(node.module)
        graph[name] = {m for m in imported if m in names and m != name}
    return graph


def test_the_package_has_no_import_cycle():
    """No module of the package imports, through any chain of imports,
    one that imports it (graphlib's topological order exists)."""
    graphlib.TopologicalSorter(_package_imports()).prepare()


# The package's layers, lowest first: the prefixes of the modules in
# each (the longest prefix decides; "" is the first layer's).
LAYERS = [
    # what every system reads: parameters, layouts, the model's equations
    ("", "quadbat_drake.scenario", "quadbat_drake.signals",
     "quadbat_drake.quadrotor_model", "quadbat_drake.world"),
    # the systems
    ("quadbat_drake.plants", "quadbat_drake.sensors",
     "quadbat_drake.estimators", "quadbat_drake.planning",
     "quadbat_drake.control"),
    # the stations: the controllers' plug-ins and the diagram
    ("quadbat_drake.control.controllers", "quadbat_drake.control.geometric",
     "quadbat_drake.control.subspace_lqr", "quadbat_drake.diagram",
     "quadbat_drake.passing_diagram"),
    # the simulation, its metrics and outputs
    ("quadbat_drake.simulation", "quadbat_drake.metrics",
     "quadbat_drake.aim_budget", "quadbat_drake.juggling",
     "quadbat_drake.plotting", "quadbat_drake.replay",
     "quadbat_drake.outputs", "quadbat_drake.cli",
     "quadbat_drake.passing"),
    # the studies
    ("quadbat_drake.studies",),
]


def _layer(module: str) -> int:
    """The index in LAYERS of `module` (a dotted name)."""
    prefixes = [(len(p), i) for i, layer in enumerate(LAYERS) for p in layer
                if module == p or module.startswith(p + ".") or p == ""]
    return max(prefixes)[1]


def test_the_package_is_layered():
    """Systems below stations below the simulation below the studies: no
    module imports one of a layer above its own."""
    upward = [(m, i) for m, imported in _package_imports().items()
              for i in imported if _layer(i) > _layer(m)]
    assert not upward
    assert _layer("quadbat_drake.control.geometric_controller") == 1
    assert _layer("quadbat_drake.control.geometric") == 2


def test_every_layout_is_in_signals():
    """No module but signals.py declares a vector layout, so none imports
    another system's module for one."""
    for module in (ROOT / "quadbat_drake").rglob("*.py"):
        if module.name != "signals.py":
            assert "namedview(" not in module.read_text(), module.name


PAGE = """intro
<!-- BEGIN table: written by scripts/a.py -->
old
<!-- END table -->
<!-- BEGIN other: written by scripts/b.py -->
kept
<!-- END other -->
"""


def test_a_block_is_replaced_with_its_provenance(tmp_path):
    page = tmp_path / "results.md"
    page.write_text(PAGE)
    docs_blocks.replace_docs_block("table", "| new |", script="a.py",
                                   page=page)
    text = page.read_text()
    assert "old" not in text and "kept" in text
    body = text.split("scripts/a.py -->\n")[1].split("<!-- END table")[0]
    provenance, blank, table = body.splitlines()
    assert re.fullmatch(r"Measured by `scripts/a\.py[^`]*` at commit \S+.* "
                        r"on .+, \d+ cores, Python [\d.]+, drake [\d.]+\.",
                        provenance)
    assert (blank, table) == ("", "| new |")


def test_a_block_is_written_by_its_script_alone(tmp_path):
    page = tmp_path / "results.md"
    page.write_text(PAGE)
    with pytest.raises(ValueError, match="block 'table' is written by "
                       "another script, not scripts/b.py"):
        docs_blocks.replace_docs_block("table", "x", script="b.py", page=page)
    with pytest.raises(ValueError, match="no 'missing' block of "
                       "scripts/a.py"):
        docs_blocks.replace_docs_block("missing", "x", script="a.py",
                                       page=page)
    assert page.read_text() == PAGE
    assert docs_blocks.docs_has_block("table", "a.py", page)
    assert not docs_blocks.docs_has_block("table", "b.py", page)


FILE_NAME = re.compile(r"`([\w./-]+\.(?:py|yaml|md|svg|png))[`:\s]")


@pytest.mark.parametrize("page", [README, *DOCS], ids=lambda p: p.name)
def test_every_file_named_exists(page):
    """Each path a page names in code (`planning/reference.py`,
    `scripts/juggle.py`) and each scenario file (`juggling.yaml`) is in
    the checkout: under its root, the package, scripts/, tests/ or the
    scenarios; outputs are not (runs write them)."""
    text = page.read_text()
    roots = [ROOT, ROOT / "quadbat_drake", ROOT / "scripts", ROOT / "tests",
             ROOT / "quadbat_drake" / "scenarios", ROOT / "docs"]
    for name in set(FILE_NAME.findall(text)):
        if name.startswith(("outputs/", "DIR/", "../", "RUN_DIR/")):
            continue
        if "*" in name or ("/" not in name and not name.endswith(".yaml")):
            continue
        assert any((root / name).exists() for root in roots), \
            f"{page.name}: {name}"


PROVENANCE = re.compile(r"Measured by `scripts/(\S+)((?: [^`]*)?)` at commit "
                        r"([0-9a-f]{7,40})")


def _git(*args) -> subprocess.CompletedProcess:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True,
                          text=True)


# Blocks whose provenance lines were written by hand (issue 31) and which
# have not been re-flown since: each fails the check below until its
# script writes it again (strict: a re-flown block must leave this list).
STALE_BLOCKS: set[str] = set()


@pytest.mark.skipif(_git("rev-parse", "--git-dir").returncode != 0,
                    reason="not a git checkout")
@pytest.mark.parametrize("name", [
    pytest.param(name, marks=pytest.mark.xfail(
        strict=True, reason="provenance written by hand, not re-flown"))
    if name in STALE_BLOCKS else name
    for name, _ in BEGIN.findall(RESULTS.read_text())])
def test_a_blocks_provenance_names_what_existed_at_its_commit(name):
    """A block's provenance line names a commit of this repository at
    which its script existed and every option the line gives,
    --update-docs among them, was declared (by the script or the
    package's shared options): a line written by hand for a commit whose
    script could not have written it fails."""
    text = RESULTS.read_text()
    body = text.split(f"<!-- BEGIN {name}: written by ", 1)[1]
    match = PROVENANCE.search(body.split("\n", 2)[1])
    assert match, f"{name}: no provenance line"
    script, args, commit = match.groups()
    shown = _git("show", f"{commit}:scripts/{script}")
    assert shown.returncode == 0, \
        f"{name}: scripts/{script} not at commit {commit}"
    for option in re.findall(r"(?<!\S)(--[\w-]+)", args):
        # The script declares its options, or the package's shared ones.
        found = _git("grep", "-qF", f'"{option}"', commit, "--",
                     f"scripts/{script}", "quadbat_drake")
        assert found.returncode == 0, \
            f"{name}: scripts/{script} took no {option} at commit {commit}"
