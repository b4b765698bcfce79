"""Imports inside the core flow one way: no module imports, even lazily inside a function, a module
that imports it back (query -> methods -> cover/sequence/radii, never the reverse)."""

from __future__ import annotations

import ast
from pathlib import Path

CORE = Path(__file__).resolve().parents[1] / "mocapsphere_core"


def module_name(path: Path) -> str:
    rel = path.relative_to(CORE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def core_imports(path: Path) -> set[str]:
    """Every mocapsphere_core module ``path`` imports, at module level or inside functions."""
    package = module_name(path).split(".")
    if path.name != "__init__.py":
        package = package[:-1]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            base = package[:len(package) - node.level + 1] if node.level else []
            target = ".".join(base + (node.module.split(".") if node.module else []))
            if not node.level and not target.startswith("mocapsphere_core"):
                continue
            names = [target] + [f"{target}.{a.name}" for a in node.names]
            found.update(n for n in names if n in MODULES)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name in MODULES)
    return found - {module_name(path)}


MODULES = {module_name(p) for p in CORE.rglob("*.py")}
# Known and deliberate: `load_index` of a sharded folder hands over to `distributed.shards`, which is
# built on `index` (a lazy import inside load_index, issue 13). Every other edge must flow one way.
ALLOWED_BACK_EDGES = {("mocapsphere_core.index", "mocapsphere_core.distributed.shards")}


def test_no_import_cycles_in_the_core():
    graph = {module_name(p): core_imports(p) for p in CORE.rglob("*.py")}
    for a, b in ALLOWED_BACK_EDGES:
        graph.get(a, set()).discard(b)
    assert "mocapsphere_core.methods" in graph["mocapsphere_core.query"]  # the parse sees imports
    assert "mocapsphere_core.query" in graph["mocapsphere_core.evaluate"]  # ...lazy ones too
    state: dict[str, int] = {}

    def visit(node, stack):
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                raise AssertionError(" -> ".join(stack + [node, nxt]))
            if nxt not in state:
                visit(nxt, stack + [node])
        state[node] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [])


def test_methods_never_import_the_query_module():
    for path in (CORE / "methods").glob("*.py"):
        assert "mocapsphere_core.query" not in core_imports(path), path.name
    assert "mocapsphere_core.query" not in core_imports(CORE / "suggest.py")
