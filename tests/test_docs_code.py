"""Every ```python block of README.md and docs/*.md that imports foldframe imports public names
only, and runs.

The rule, for a block that imports foldframe:

* it imports from foldframe's public modules only: ``foldframe`` (the user's face: the names of
  ``foldframe.__all__``), ``foldframe.plugin`` (the author's: ``foldframe.plugin.__all__``) and
  ``foldframe.testing`` (its public functions); any other package is free (numpy, xarray, the
  tutorial's own ``foldframe_pressure``);
* it runs, as it is, in a scratch folder that holds the results the docs open, made here cheaply
  under the docs' names: ``results/skull_constraint`` (the skull hypothesis' three runs on the
  642-vertex scene at dt = 0.125, to t = 200), ``results/hypothesis1`` (the same sweep) and
  ``results/small.zarr`` (one short run); ``/tmp/hyp/skull``, the folder docs/compare_runs.md
  writes the same sweep to, is read as ``results/skull_constraint``.  The tutorial's example
  package ``docs/examples/foldframe-pressure`` is installed (a temporary dist-info), and the
  ``test_*`` functions a block defines are called;
* a block preceded by the line ``<!-- docs-code: not run: REASON -->`` is not run (its imports
  are still checked); keep these rare.
"""
from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

import foldframe
import foldframe.plugin
import foldframe.testing

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.S | re.M)
NOT_RUN = re.compile(r"<!--\s*docs-code:\s*not run:\s*(.+?)\s*-->\s*$")
#: absolute folders a page names, read as the scratch folder's
DOC_FOLDERS = {"/tmp/hyp/skull": "results/skull_constraint"}
PUBLIC = {
    "foldframe": {*foldframe.__all__, "plugin", "testing"},
    "foldframe.plugin": set(foldframe.plugin.__all__),
    "foldframe.testing": {n for n in vars(foldframe.testing) if not n.startswith("_")},
}
CHEAP_SKULL = """extends = "{hypotheses}/skull_constraint.toml"
[scene]
params = {{ subdivisions = 3 }}
[time]
dt = 0.125
snapshot_every = 100.0
"""
CHEAP_RUN = """extends = "{hypotheses}/base.toml"
name = "small"
[scene]
params = {{ subdivisions = 3 }}
[time]
t_end = 2.0
snapshot_every = 1.0
"""


@dataclass(frozen=True)
class Block:
    page: str  # relative to the repository
    line: int  # of the opening fence
    source: str
    not_run: str | None  # the reason, when the block is marked not to run

    def __str__(self) -> str:
        return f"{self.page}:{self.line}"


def code_blocks() -> list[Block]:
    """Every ```python block of the pages that imports foldframe, in page order."""
    blocks = []
    for page in PAGES:
        text = page.read_text()
        for match in FENCE.finditer(text):
            before = text[:match.start()].rstrip("\n").rsplit("\n", 1)[-1]
            marker = NOT_RUN.search(before)
            block = Block(str(page.relative_to(ROOT)), text.count("\n", 0, match.start()) + 1,
                          python_source(match.group(1)), marker.group(1) if marker else None)
            if IMPORTS_FOLDFRAME.search(block.source):
                blocks.append(block)
    return blocks


IMPORTS_FOLDFRAME = re.compile(r"^\s*(import|from)\s+foldframe\b", re.M)


def python_source(text: str) -> str:
    """The code of a block: as it is, or the statements of an interactive session (``>>>``)."""
    lines = text.splitlines()
    if not any(line.startswith(">>> ") for line in lines):
        return text
    return "".join(line[4:] + "\n" for line in lines if line.startswith((">>> ", "... ")))


def foldframe_imports(block: Block) -> list[tuple[str, str]]:
    """(module, name) of every import of foldframe in the block; name is "" for ``import module``."""
    found = []
    for node in ast.walk(ast.parse(block.source, filename=str(block))):
        if isinstance(node, ast.Import):
            found += [(a.name, "") for a in node.names if a.name.split(".")[0] == "foldframe"]
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "foldframe":
            found += [(node.module, a.name) for a in node.names]
    return found


def internal_imports(block: Block) -> list[str]:
    """The imports of the block that are not public names, as ``module`` or ``module.name``."""
    wrong = []
    for module, name in foldframe_imports(block):
        if name == "":
            public = module in PUBLIC
        else:
            public = name in PUBLIC.get(module, ())
        if not public:
            wrong.append(f"{module}.{name}" if name else module)
    return wrong


BLOCKS = code_blocks()


def test_the_pages_have_blocks_to_check():
    assert {b.page for b in BLOCKS} >= {"README.md", "docs/results.md", "docs/write_a_force_plugin.md"}


@pytest.mark.parametrize("block", [pytest.param(b, id=str(b)) for b in BLOCKS])
def test_a_block_imports_public_names_only(block):
    assert not internal_imports(block), (
        f"{block} imports {', '.join(internal_imports(block))}; a page imports from foldframe, "
        "foldframe.plugin and foldframe.testing only")


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    """A folder with the results the docs open, made by ``foldframe run`` on cheap specs, and the
    repository's ``hypotheses/`` (the docs' paths are the checkout's)."""
    from foldframe.cli import main

    folder = tmp_path_factory.mktemp("docs")
    specs = folder / "specs"
    specs.mkdir()
    (specs / "skull_constraint.toml").write_text(CHEAP_SKULL.format(hypotheses=ROOT / "hypotheses"))
    (specs / "small.toml").write_text(CHEAP_RUN.format(hypotheses=ROOT / "hypotheses"))
    results = folder / "results"
    common = ["--no-progress", "--no-view", "--threads", "1"]
    assert main(["run", str(specs / "skull_constraint.toml"), "--out", str(results / "skull_constraint"),
                 "--workers", "1", *common]) == 0
    assert main(["run", str(specs / "small.toml"), "--out", str(results / "small.zarr"), *common]) == 0
    (results / "hypothesis1").symlink_to(results / "skull_constraint", target_is_directory=True)
    (folder / "hypotheses").symlink_to(ROOT / "hypotheses", target_is_directory=True)  # paths from the checkout
    return folder


@pytest.fixture
def pressure_installed(monkeypatch, tmp_path):
    """The tutorial's example package, found through the entry-point group as if pip installed it."""
    from installed_dists import install_distribution

    from foldframe.core.registry import discover

    monkeypatch.syspath_prepend(str(ROOT / "docs" / "examples" / "foldframe-pressure"))
    install_distribution(monkeypatch, tmp_path / "site", "foldframe-pressure", "0.1.0", {},
                         {"pressure": "foldframe_pressure"})
    discover(refresh=True)
    yield
    monkeypatch.undo()
    discover(refresh=True)


@pytest.mark.parametrize("block", [pytest.param(b, id=str(b)) for b in BLOCKS if b.not_run is None])
def test_a_block_runs(block, scratch, pressure_installed, monkeypatch):
    monkeypatch.chdir(scratch)
    source = block.source
    for folder, here in DOC_FOLDERS.items():
        source = source.replace(f'"{folder}', f'"{here}').replace(f"'{folder}", f"'{here}")
    namespace: dict = {"__name__": "docs_block"}
    exec(compile(source, str(block), "exec"), namespace)  # noqa: S102  (the docs' own code)
    for name, value in list(namespace.items()):
        if name.startswith("test_") and callable(value):
            value()


def test_a_block_not_run_says_why():
    not_run = [b for b in BLOCKS if b.not_run is not None]
    assert all(len(b.not_run.split()) >= 3 for b in not_run), [str(b) for b in not_run]
