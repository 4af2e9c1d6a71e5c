"""Specification of the declared dependencies: ``setup.cfg`` declares exactly the third-party distributions
whose modules the package imports (read from the source with ``ast``, anywhere in a module), plus the few it
needs without importing them, each named here with the reason."""

from __future__ import annotations

import ast
import configparser
import re
import sys
from importlib import metadata
from pathlib import Path

import mmots

ROOT = Path(mmots.__file__).resolve().parent
SETUP_CFG = ROOT.parent / "setup.cfg"

#: distributions mmots needs but never imports (another library imports them)
NEEDED_WITHOUT_IMPORT = {
    "accelerate": "the transformers Trainer (mmots.dt.train) refuses to start without it",
    "tensorboard": "torch.utils.tensorboard's SummaryWriter (the TensorBoard logs) imports it",
}
#: the extras of tools, not of features: the test suite's, the type checker's and the benchmarks' own needs
TOOL_EXTRAS = ("dev", "test", "bench")
#: import names whose distribution is not installed here (an extra): the distribution they come from
UNINSTALLED = {"PIL": "pillow", "yaml": "pyyaml"}


def normalise(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def declared() -> set[str]:
    cfg = configparser.ConfigParser()
    cfg.read(SETUP_CFG)
    lines = cfg["options"]["install_requires"].splitlines()
    for extra, text in cfg["options.extras_require"].items():
        if extra not in TOOL_EXTRAS:
            lines += text.splitlines()
    names = (re.match(r"[A-Za-z0-9_.-]+", line.strip()) for line in lines if line.strip() and line[0] != "#")
    return {normalise(m.group(0)) for m in names if m}


def imported_modules() -> set[str]:
    found: set[str] = set()
    for path in ROOT.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                found.update(a.name.partition(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                found.add(node.module.partition(".")[0])
    return {m for m in found if m != "mmots" and m not in sys.stdlib_module_names}


def imported_distributions() -> dict[str, set[str]]:
    """``{import name: the distributions that provide it}``."""
    providers = metadata.packages_distributions()
    return {
        m: {normalise(d) for d in providers.get(m, [UNINSTALLED.get(m, m)])}
        for m in sorted(imported_modules())
    }


def test_every_imported_module_is_declared():
    have = declared()
    missing = [
        f"{m} (from {', '.join(sorted(d))})" for m, d in imported_distributions().items() if not d & have
    ]
    assert not missing, "imported but not declared in setup.cfg: " + ", ".join(missing)


def test_every_declared_dependency_is_imported_or_needed():
    used = {d for dists in imported_distributions().values() for d in dists} | set(NEEDED_WITHOUT_IMPORT)
    unused = sorted(declared() - used)
    assert not unused, "declared in setup.cfg but never imported by mmots: " + ", ".join(unused)


def test_the_needed_but_unimported_ones_are_declared():
    assert set(NEEDED_WITHOUT_IMPORT) <= declared()
