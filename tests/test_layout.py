"""The shape of the tree: imports flow one way (no cycles; the mechanics core imports no I/O
layer), and the README's layout table lists exactly the modules that exist."""
from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "pipeline"
#: what each layer may import from the project (the data flows config -> mechanics -> sweep
#: -> storage -> report; errors and the mechanics' plain specs are shared by all)
LAYER_IMPORTS = {
    "mechanics": {"errors", "mechanics"},
    "config": {"errors", "mechanics", "config", "storage"},
}


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _top_level(tree: ast.AST):
    """The nodes of a module outside function bodies (imports there run at import time)."""
    stack = [tree]
    while stack:
        node = stack.pop()
        yield node
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            stack.extend(ast.iter_child_nodes(node))


def _imports(path: Path, *, lazy: bool = True) -> set[str]:
    """Project modules the file imports; with ``lazy``, imports inside functions too."""
    out = set()
    tree = ast.parse(path.read_text())
    for node in (ast.walk(tree) if lazy else _top_level(tree)):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("pipeline")}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0 \
                and node.module.startswith("pipeline"):
            out.add(node.module)
            out |= {f"{node.module}.{a.name}" for a in node.names}
    return out


def _graph(*, lazy: bool = True) -> dict[str, set[str]]:
    files = {_module_name(p): p for p in PKG.rglob("*.py")}
    graph = {}
    for name, path in files.items():
        graph[name] = {m for m in _imports(path, lazy=lazy) if m in files and m != name}
    return graph


def test_no_import_cycles():
    graph = _graph()
    # a package's __init__ re-exporting its modules is not a cycle of ideas; leave packages out
    packages = {n for n in graph if (ROOT / n.replace(".", "/") / "__init__.py").exists()}
    g = {n: deps - packages for n, deps in graph.items() if n not in packages}
    state: dict[str, int] = {}
    cycles = []

    def visit(n, stack):
        state[n] = 1
        for m in g.get(n, ()):
            if state.get(m) == 1:
                cycles.append(stack[stack.index(m):] + [m])
            elif m not in state:
                visit(m, stack + [m])
        state[n] = 2

    for n in sorted(g):
        if n not in state:
            visit(n, [n])
    assert not cycles, f"import cycles: {cycles}"


def test_layers_import_only_what_comes_before_them():
    """At import time; a convenience method may import a later layer lazily (``Case.plot``
    draws with the report's drawing code), which the cycle test above still sees."""
    bad = []
    for name, deps in _graph(lazy=False).items():
        layer = name.split(".")[1] if "." in name else None
        allowed = LAYER_IMPORTS.get(layer)
        if allowed is None:
            continue
        for d in deps:
            top = d.split(".")[1] if "." in d else d
            if top not in allowed:
                bad.append(f"{name} imports {d}")
    assert not bad, bad


def test_readme_layout_table_matches_the_tree():
    text = (ROOT / "README.md").read_text()
    table = text[text.index("## Layout"):]
    table = table[:table.index("\n## ", 3)]
    listed = set()
    for cell in re.findall(r"^\| `([^`]+)` \|", table, flags=re.M):
        listed.add(cell)
    modules = set()
    for p in PKG.rglob("*.py"):
        rel = p.relative_to(PKG).as_posix()
        if p.name in ("__init__.py", "__main__.py"):
            continue
        modules.add(rel)
    # a package may be listed as a whole (`mechanics/exact/`), naming its modules in the row
    for cell in list(listed):
        if cell.endswith("/"):
            row = table[table.index(f"`{cell}`"):].split("\n", 1)[0]
            listed |= {cell + m for m in re.findall(r"`([a-z_]+\.py)`", row)}
            listed.discard(cell)
    assert modules - listed == set(), f"modules missing from the README layout table: {modules - listed}"
    assert listed - modules == set(), f"README layout rows naming no module: {listed - modules}"
