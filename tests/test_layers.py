"""The package's layers: every module imports only its own layer or lower ones, with no cycle.

geometry < core < plugin (the author's kit) < io < testing, scaffold (authors' tools) < report < experiments <
studies < cli;
``errors`` is below all of them.  Imports inside functions count too: a lazy import of a higher
layer is still a dependency on it.
"""
import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).parents[1] / "foldframe"
LAYERS = ["errors", "geometry", "core", "plugin", "io", "testing", "scaffold", "report", "experiments", "studies", "cli"]


def layer_of(module: str) -> int:
    """The layer index of ``foldframe.<part>...`` (the package itself counts as the kit's layer)."""
    parts = module.split(".")
    if len(parts) == 1:
        return LAYERS.index("plugin")
    return LAYERS.index(parts[1])


def modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _nodes(tree: ast.AST, runtime_only: bool):
    """Every node of ``tree``; with ``runtime_only``, not those under ``if TYPE_CHECKING:``."""
    todo = [tree]
    while todo:
        node = todo.pop()
        yield node
        if runtime_only and isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            todo.extend(node.orelse)
            continue
        todo.extend(ast.iter_child_nodes(node))


def imports_of(path: Path, module: str, runtime_only: bool = False) -> set[str]:
    """Every foldframe module ``path`` imports (resolving ``from foldframe.x import y`` to
    ``foldframe.x.y`` when ``y`` is a module); ``runtime_only`` leaves out type-checking imports."""
    known = modules()
    found = set()
    for node in _nodes(ast.parse(path.read_text()), runtime_only):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("foldframe")}
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("foldframe"):
            if node.module == "foldframe_plugins" or node.module.startswith("foldframe_plugins."):
                continue
            found.add(node.module)
            found |= {f"{node.module}.{a.name}" for a in node.names if f"{node.module}.{a.name}" in known}
    return {m for m in found if m.split(".")[0] == "foldframe"} - {module}


@pytest.mark.parametrize("module", sorted(modules()))
def test_a_module_imports_only_its_layer_or_lower_ones(module):
    if module == "foldframe":
        return
    mine = layer_of(module)
    higher = sorted(m for m in imports_of(modules()[module], module) if m != "foldframe" and layer_of(m) > mine)
    assert not higher, f"{module} ({LAYERS[mine]}) imports higher layers: {higher}"


def test_the_core_never_imports_a_plugin_by_name():
    for module, path in modules().items():
        assert "foldframe_plugins" not in path.read_text() or module.split(".")[1] in {"studies", "testing"}, module


@pytest.mark.parametrize("runtime_only", [True, False], ids=["at-run-time", "type-checking-imports-too"])
def test_no_import_cycle_between_modules(runtime_only):
    """Neither at run time nor through imports for type checking only: those are not executed,
    but a type-only circle still ties two modules' designs together."""
    graph = {m: {i for i in imports_of(p, m, runtime_only=runtime_only) if i in modules() and i != "foldframe"}
             for m, p in modules().items()}
    visiting, done = set(), set()

    def visit(node, path):
        if node in done:
            return
        assert node not in visiting, "import cycle: " + " -> ".join(path + [node])
        visiting.add(node)
        for nxt in sorted(graph[node]):
            if nxt.startswith(node + "."):  # a package importing its own submodules
                continue
            visit(nxt, path + [node])
        visiting.discard(node)
        done.add(node)

    for module in sorted(graph):
        visit(module, [])


def test_no_module_is_over_600_lines():
    long = {m: n for m, p in modules().items() if (n := len(p.read_text().splitlines())) > 600}
    plugins = Path(__file__).parents[1] / "plugins" / "foldframe_plugins"
    long |= {p.name: n for p in plugins.glob("*.py") if (n := len(p.read_text().splitlines())) > 600}
    assert not long, long


def long_functions(path: Path, most: int = 60) -> list[str]:
    """``file:line name (n lines)`` of every function in ``path`` longer than ``most`` lines."""
    tree = ast.parse(path.read_text())
    return [f"{path.name}:{node.lineno} {node.name} ({n} lines)" for node in ast.walk(tree)
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and (n := node.end_lineno - node.lineno + 1) > most]


def test_no_function_is_over_60_lines():
    plugins = Path(__file__).parents[1] / "plugins" / "foldframe_plugins"
    paths = [*modules().values(), *plugins.glob("*.py")]
    assert [f for p in paths for f in long_functions(p)] == []


def test_a_function_over_60_lines_is_found(tmp_path):
    body = "\n".join(f"    x{i} = {i}" for i in range(61))
    (tmp_path / "long.py").write_text(f"def short():\n    pass\n\n\ndef long():\n{body}\n")
    assert long_functions(tmp_path / "long.py") == ["long.py:5 long (62 lines)"]
