"""Specifications of the package's layering: imports run one way, with no cycle between modules or packages.

The import graph is read from the source files with ``ast``, each file counted where it physically lies
(``mmots/cli/eval.py`` is ``mmots.cli.eval``, in the ``cli`` package). Its edges:

- every ``import`` / ``from ... import`` anywhere in a module: at the top, inside functions, under
  ``TYPE_CHECKING``, so an import hidden in a function to dodge a cycle at import time still counts;
  ``from pkg import name`` is an edge to the submodule ``pkg.name`` when there is one, else to ``pkg``;
- every string constant that names a module of the package, ``"mmots.x.y"`` or ``"mmots.x.y:attr"``: the
  registries' entries and the packages' lazy exports, which import that module when they are used.

Not edges: the import of a package's own ``__init__`` that Python makes before any of its submodules (a
submodule does not use it), and the lazy exports of the top-level ``mmots/__init__.py``. That module is a
facade for users (``from mmots import load_policy``): no module of the package imports those names from
it (:func:`test_no_module_imports_the_top_level_facade`), so its strings name modules above it without
making a path back down; ``__version__``, which it defines itself, is the one name the package reads there.
"""

from __future__ import annotations

import ast
import re
from functools import cache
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
        "mmots._manifest",
    ),
    ("mmots.envs",),
    ("mmots.rollout", "mmots.safety"),
    ("mmots.marl", "mmots.data"),
    ("mmots.dt",),
    ("mmots.eval",),
    ("mmots.pipeline",),
    ("mmots.cli", "mmots.__main__"),
)

#: a string constant naming a module of the package (``"mmots.envs.layouts:default_layout"``)
MODULE_STRING = re.compile(r"mmots(?:\.\w+)+(?::[\w.]+)?")

#: the package whose own module cycles are being broken elsewhere; see :func:`test_no_module_cycles_in_marl`
MARL = "mmots.marl"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def is_module(name: str) -> bool:
    path = ROOT.parent.joinpath(*name.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def node(module: str) -> str:
    """The package or top-level module that ``module`` belongs to: its first two name parts."""
    return ".".join(module.split(".")[:2])


def layer(module: str) -> int:
    n = node(module)
    for i, names in enumerate(LAYERS):
        if n in names:
            return i
    raise AssertionError(f"{module}: not in any layer of tests/test_layers.py (add it to LAYERS)")


def _strings(tree: ast.AST) -> set[str]:
    """The modules named by the string constants of ``tree``: every ``"pkg.module:attr"`` string, and every
    ``"pkg.module"`` string that is the name of a module (``"mmots.demo"``, an output kind, is not)."""
    return {
        n.value.partition(":")[0]
        for n in ast.walk(tree)
        if isinstance(n, ast.Constant)
        and isinstance(n.value, str)
        and MODULE_STRING.fullmatch(n.value)
        and (":" in n.value or is_module(n.value))
    }


@cache
def imports(path: Path) -> frozenset[str]:
    """Every mmots module that the source of ``path`` imports or names in a module string, wherever it is."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text(), str(path))
    found: set[str] = set()
    for stmt in ast.walk(tree):
        if isinstance(stmt, ast.Import):
            found.update(a.name for a in stmt.names)
        elif isinstance(stmt, ast.ImportFrom):
            if stmt.level:
                base = package.split(".")[: len(package.split(".")) - stmt.level + 1]
                target = ".".join(base + ([stmt.module] if stmt.module else []))
            else:
                target = stmt.module or ""
            for alias in stmt.names:
                sub = f"{target}.{alias.name}"
                found.add(sub if is_module(sub) else target)
    if name != "mmots":  # the top-level facade's lazy exports: see the module docstring
        # a string naming the module's own package (``resources.files("mmots.envs")``, its data files) is not
        # an edge: Python imported that package before the module
        found |= {m for m in _strings(tree) if not name.startswith(m + ".")}
    return frozenset(m for m in found if (m == "mmots" or m.startswith("mmots.")) and m != name)


def import_graph() -> dict[str, set[str]]:
    return {name: set(imports(path)) for name, path in modules().items()}


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan), each sorted: every import cycle."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return sorted(found)


def _module_cycles() -> list[list[str]]:
    return cycles(import_graph())


def test_every_module_has_a_layer():
    for module in import_graph():
        layer(module)


def test_every_module_string_names_a_module_that_exists():
    missing = [
        f"{src} names {dst}"
        for src, targets in import_graph().items()
        for dst in targets
        if not is_module(dst)
    ]
    assert not missing, "\n".join(missing)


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
    found = cycles(edges)
    assert not found, "import cycles between packages:\n" + "\n".join(" <-> ".join(c) for c in found)


def test_no_import_cycles_between_modules():
    found = [c for c in _module_cycles() if not all(node(m) == MARL for m in c)]
    assert not found, "import cycles between modules:\n" + "\n".join(" <-> ".join(c) for c in found)


def test_no_module_cycles_in_marl():
    found = [c for c in _module_cycles() if all(node(m) == MARL for m in c)]
    assert not found, "import cycles inside mmots.marl:\n" + "\n".join(" <-> ".join(c) for c in found)


def test_the_cycle_finder_finds_a_cycle_through_a_lazy_import():
    # a -> b at the top, b -> c in a function, c -> a by a registry string: one cycle of three
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_module_imports_the_top_level_facade():
    # only ``__version__`` (defined in mmots/__init__.py itself) is read from ``mmots``
    bad = []
    for name, path in modules().items():
        for stmt in ast.walk(ast.parse(path.read_text())):
            if isinstance(stmt, ast.ImportFrom) and stmt.module == "mmots" and not stmt.level:
                bad += [f"{name}: from mmots import {a.name}" for a in stmt.names if a.name != "__version__"]
            elif isinstance(stmt, ast.Import) and any(a.name == "mmots" for a in stmt.names):
                bad.append(f"{name}: import mmots")
    assert not bad, "\n".join(bad)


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


def test_the_registry_names_no_implementation():
    # the built-in names are registered by the packages that implement them (mmots.plugins entry points)
    assert _strings(ast.parse((ROOT / "registry.py").read_text())) == set()
    assert imports(ROOT / "registry.py") <= {"mmots.policy"}  # the Policy annotation, TYPE_CHECKING only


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
