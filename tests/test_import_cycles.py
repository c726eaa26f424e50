"""No import cycle in ``backend`` or ``models``, read from the sources with ``ast``.

Every import counts, at module level or inside a function (an import hidden in a
function to dodge a cycle is still a cycle); only ``if TYPE_CHECKING:`` blocks are
left out (they never run).  An import of a package counts as an import of its
``__init__``; ``from pkg import name`` counts as importing ``pkg.name`` when that is a
module, else ``pkg``.  Importing ``a.b.c`` runs ``a`` and ``a.b`` first, so it counts as
importing those packages' ``__init__`` too (unless the importer is inside them: they
are running already); a package that re-exported a module leading back to its importer
would be a cycle (``backend.outcomes``, ADR 0022).
"""

from __future__ import annotations

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ("backend", "models")


def _module_name(root: pathlib.Path, path: pathlib.Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(tree: ast.AST, module: str, is_package: bool) -> list[tuple[str, list[str]]]:
    """``(target, names)`` of every import that runs: absolute module and imported names."""
    out: list[tuple[str, list[str]]] = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            out.extend((alias.name, []) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".") if is_package else module.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            out.append((target, [alias.name for alias in node.names]))
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return out


def import_graph(root: pathlib.Path, packages: tuple[str, ...]) -> dict[str, set[str]]:
    """Module -> the modules of ``packages`` it imports (first-party edges only)."""
    files = {
        _module_name(root, p): p for pkg in packages for p in sorted((root / pkg).rglob("*.py"))
    }
    graph: dict[str, set[str]] = {m: set() for m in files}
    for module, path in files.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for target, names in _imports(tree, module, path.name == "__init__.py"):
            for name in names or [None]:
                sub = f"{target}.{name}" if name else None
                dest = sub if sub in files else target
                while dest and dest not in files:
                    dest = dest.rpartition(".")[0]
                if dest and dest != module:
                    graph[module].add(dest)
                # importing a.b.c runs a and a.b first: their __init__ too, unless the
                # importer is inside them (they are running already)
                parent = dest.rpartition(".")[0]
                while parent:
                    if parent in files and not (module + ".").startswith(parent + "."):
                        graph[module].add(parent)
                    parent = parent.rpartition(".")[0]
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle as ``[a, b, ..., a]``, or None (depth-first search, sorted: deterministic)."""
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    stack: list[str] = []

    def dfs(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state:
                found = dfs(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = dfs(node)
            if found:
                return found
    return None


def test_no_import_cycle_in_backend_or_models():
    graph = import_graph(ROOT, PACKAGES)
    assert (
        "models.outcomes.compute" in graph and "backend.sessions.service" in graph
    )  # it read them
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def _write(root: pathlib.Path, files: dict[str, str]) -> None:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")


def test_the_checker_finds_a_cycle_through_a_function_level_import(tmp_path):
    _write(
        tmp_path,
        {
            "pkg/__init__.py": "",
            "pkg/a.py": "from pkg import b\n",
            "pkg/b.py": "import os\n\ndef f():\n    from .c import g\n    return g\n",
            "pkg/c.py": "from pkg.a import x\n",
            "pkg/d.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from pkg import a\n",
        },
    )
    graph = import_graph(tmp_path, ("pkg",))
    assert graph["pkg.b"] == {"pkg.c"} and graph["pkg.d"] == set()  # TYPE_CHECKING left out
    assert find_cycle(graph) == ["pkg.a", "pkg.b", "pkg.c", "pkg.a"]


def test_the_checker_counts_the_init_of_the_package_a_module_is_imported_from(tmp_path):
    _write(
        tmp_path,
        {
            "pkg/__init__.py": "",
            "pkg/low/__init__.py": "from pkg.low.reads import r\n",
            "pkg/low/store.py": "s = 1\n",
            "pkg/low/reads.py": "from pkg import user\n",
            "pkg/user.py": "from pkg.low import store\n",
        },
    )
    graph = import_graph(tmp_path, ("pkg",))
    assert graph["pkg.user"] == {"pkg.low.store", "pkg.low"}  # pkg/low/__init__ runs first
    assert graph["pkg.low.reads"] == {"pkg.user"}  # pkg is running already: no edge to it
    assert find_cycle(graph) == ["pkg.low", "pkg.low.reads", "pkg.user", "pkg.low"]


def test_the_checker_passes_a_package_without_cycles(tmp_path):
    _write(
        tmp_path,
        {
            "pkg/__init__.py": "from pkg.sub import y\n",
            "pkg/sub/__init__.py": "from .leaf import y\n",
            "pkg/sub/leaf.py": "y = 1\n",
            "pkg/top.py": "import pkg.sub.leaf\nfrom pkg import sub\n",
        },
    )
    graph = import_graph(tmp_path, ("pkg",))
    assert graph["pkg.sub"] == {"pkg.sub.leaf"}
    assert graph["pkg.top"] == {"pkg.sub.leaf", "pkg.sub"}
    assert find_cycle(graph) is None
