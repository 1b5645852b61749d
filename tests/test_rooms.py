"""The house rules of the package layout: no module imports another package's private names,
and no circle of imports inside a package (the layers themselves are import-linter's contracts)."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "goalrl"


def _imports(path: Path) -> list[tuple[str, str | None]]:
    """``(module, name)`` of every ``import`` / ``from ... import`` in a file (name None for
    ``import x``)."""
    found: list[tuple[str, str | None]] = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            found += [(node.module, alias.name) for alias in node.names]
        elif isinstance(node, ast.Import):
            found += [(alias.name, None) for alias in node.names]
    return found


def _package_of(path: Path) -> str:
    return ".".join(("goalrl", *path.relative_to(PACKAGE).parent.parts))


def _private_home(module: str, name: str | None) -> str | None:
    """The package a private import belongs to (None when nothing imported is private): the
    package holding a private module (``goalrl.backends._monitor`` -> ``goalrl.backends``), or
    the package of the module a private name lives in (``goalrl.core.results._fmt`` ->
    ``goalrl.core``)."""
    parts = module.split(".")
    for i, part in enumerate(parts):
        if part.startswith("_") and not part.startswith("__"):
            return ".".join(parts[:i])
    if name and name.startswith("_") and not name.startswith("__"):
        return ".".join(parts[:-1])
    return None


def test_no_module_imports_another_packages_private_names() -> None:
    crossing = []
    for path in sorted(PACKAGE.rglob("*.py")):
        own = _package_of(path)
        for module, name in _imports(path):
            home = _private_home(module, name) if module.startswith("goalrl") else None
            if home is not None and home != own:
                crossing.append(f"{path.relative_to(PACKAGE.parent)}: {module} {name or ''}")
    assert crossing == []


def _towers_edges(path: Path, modules: set[str]) -> set[str]:
    edges = set()
    for module, name in _imports(path):
        if module == "goalrl.towers" and name in modules:
            edges.add(name)
        elif module.startswith("goalrl.towers."):
            edges.add(module.split(".")[2])
    return edges


def test_the_towers_package_has_no_import_circle() -> None:
    files = {p.stem: p for p in (PACKAGE / "towers").glob("*.py")}
    graph = {m: _towers_edges(p, set(files)) - {m} for m, p in files.items()}

    def reaches(start: str, goal: str, seen: frozenset[str]) -> bool:
        return any(n == goal or (n not in seen and reaches(n, goal, seen | {n}))
                   for n in graph.get(start, ()))

    assert [m for m in graph if reaches(m, m, frozenset({m}))] == []
