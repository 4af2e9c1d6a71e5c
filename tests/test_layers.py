"""Specifications of the package's layering: imports run one way and no two packages import each other.

The import graph is read from the source with ``ast``: every ``import``/``from ... import`` anywhere in a
module (at the top, inside functions, under ``TYPE_CHECKING``) is an edge, so an import hidden in a function
to dodge a cycle at import time still counts. Names resolved through the registries' ``"pkg.module:attr"``
strings are not imports: they are how a lower layer reaches an implementation registered above it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import mmots

ROOT = Path(mmots.__file__).resolve().parent

#: the layers, lowest first: a module may import its own layer (without a cycle) and the layers below
LAYERS: tuple[tuple[str, ...], ...] = (
    (
        "mmots",
        "mmots.policy",
        "mmots.registry",
        "mmots.util",
        "mmots._util",
        "mmots._fs",
        "mmots._lazy",
        "mmots._config",
    ),
    ("mmots.envs",),
    ("mmots.rollout", "mmots.safety"),
    ("mmots.marl", "mmots.data"),
    ("mmots.dt",),
    ("mmots.eval",),
    ("mmots.pipeline",),
    ("mmots.cli",),
)


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def node(module: str) -> str:
    """The package or top-level module that ``module`` belongs to (``_cli`` modules belong to the CLI)."""
    parts = module.split(".")
    if parts[-1] in ("_cli", "__main__"):
        return "mmots.cli"
    return ".".join(parts[:2])


def layer(module: str) -> int:
    n = node(module)
    for i, names in enumerate(LAYERS):
        if n in names:
            return i
    raise AssertionError(f"{module}: not in any layer of tests/test_layers.py (add it to LAYERS)")


def imports(path: Path) -> set[str]:
    """Every mmots module that the source of ``path`` imports, wherever the import statement is."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for stmt in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(stmt, ast.Import):
            found.update(a.name for a in stmt.names)
        elif isinstance(stmt, ast.ImportFrom):
            if stmt.level:
                base = package.split(".")[: len(package.split(".")) - stmt.level + 1]
                target = ".".join(base + ([stmt.module] if stmt.module else []))
            else:
                target = stmt.module or ""
            found.add(target)
    return {m for m in found if m == "mmots" or m.startswith("mmots.")}


def import_graph() -> dict[str, set[str]]:
    return {module_name(p): imports(p) for p in sorted(ROOT.rglob("*.py"))}


def test_every_module_has_a_layer():
    for module in import_graph():
        layer(module)


def test_imports_never_go_up_a_layer():
    bad = [
        f"{src} (layer {layer(src)}) imports {dst} (layer {layer(dst)})"
        for src, targets in import_graph().items()
        for dst in sorted(targets)
        if layer(dst) > layer(src)
    ]
    assert not bad, "imports against the layer order:\n" + "\n".join(bad)


def test_packages_import_each_other_in_one_direction_only():
    edges: dict[str, set[str]] = {}
    for src, targets in import_graph().items():
        for dst in targets:
            if node(src) != node(dst):
                edges.setdefault(node(src), set()).add(node(dst))

    cycles: set[tuple[str, ...]] = set()

    def visit(n: str, path: list[str]) -> None:
        for m in sorted(edges.get(n, ())):
            if m in path:
                loop = path[path.index(m) :]
                i = loop.index(min(loop))
                cycles.add(tuple(loop[i:] + loop[:i]))  # one rotation per cycle
            else:
                visit(m, [*path, m])

    for start in sorted(edges):
        visit(start, [start])
    assert not cycles, "import cycles between packages:\n" + "\n".join(
        " -> ".join((*c, c[0])) for c in sorted(cycles)
    )


def test_base_modules_import_nothing_of_the_project_at_import_time():
    # mmots.policy imports nothing of mmots; mmots.registry only under TYPE_CHECKING (for annotations)
    assert imports(ROOT / "policy.py") == set()
    tree = ast.parse((ROOT / "registry.py").read_text())
    top = [s for s in tree.body if isinstance(s, (ast.Import, ast.ImportFrom))]
    assert all(
        not (getattr(s, "module", "") or "").startswith("mmots")
        and all(not a.name.startswith("mmots") for a in s.names)
        for s in top
    )


def _own_private_submodule(importer: str, package: str, name: str) -> bool:
    """``from mmots.marl import _sb3`` inside ``mmots.marl``: a package's private module, used by its own
    modules (the SB3 adapter), is not a private name reached across modules."""
    sub = ROOT.parent.joinpath(*package.split("."), name)
    return importer.startswith(package + ".") and (sub.with_suffix(".py").is_file() or sub.is_dir())


def test_no_private_name_is_imported_from_another_module():
    bad = []
    for path in sorted(ROOT.rglob("*.py")):
        for stmt in ast.walk(ast.parse(path.read_text())):
            if isinstance(stmt, ast.ImportFrom) and (stmt.module or "").startswith("mmots"):
                bad += [
                    f"{module_name(path)}: from {stmt.module} import {a.name}"
                    for a in stmt.names
                    if a.name.startswith("_")
                    and not a.name.startswith("__")
                    and not _own_private_submodule(module_name(path), stmt.module or "", a.name)
                ]
    assert not bad, "\n".join(bad)
