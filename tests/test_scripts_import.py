"""The scripts outside the package (benchmarks/, examples/, the studies beside their results) name only things
mmots has (that the tools of benchmarks/ take ``--help`` and use only public names: test_benchmarks_help.py).

mypy checks the package alone, and most scripts import mmots inside functions, so a renamed or removed module
would otherwise surface only when someone runs the script.
"""

import ast
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted([*ROOT.glob("benchmarks/*.py"), *ROOT.glob("examples/*.py"), *ROOT.glob("results/*/*.py")])


def _mmots_imports(path: Path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("mmots"):
            for alias in node.names:
                yield node.module, alias.name
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("mmots"):
                    yield alias.name, None


@pytest.mark.parametrize("path", SCRIPTS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_mmots_name_a_script_imports_exists(path):
    missing = []
    for module, name in _mmots_imports(path):
        try:
            mod = importlib.import_module(module)
        except ImportError:
            missing.append(module)
            continue
        if name is not None and not hasattr(mod, name):
            try:
                importlib.import_module(f"{module}.{name}")
            except ImportError:
                missing.append(f"{module}.{name}")
    assert not missing, f"{path.name} imports names mmots does not have: {missing}"
