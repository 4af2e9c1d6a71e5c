"""``benchmarks/`` holds maintained tools: each answers ``--help`` (exit 0, a usage line, no work done) and
imports no private mmots name; the studies beside their results (``results/<study>/*.py``) import none either.

``--help`` runs each script as ``__main__`` in this process (``runpy``), so that the libraries the scripts
import are loaded once for all of them; a script that did its work at import, or before parsing its
arguments, would show here as a slow case or a missing usage line.
"""

from __future__ import annotations

import ast
import contextlib
import io
import runpy
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TOOLS = sorted(ROOT.glob("benchmarks/*.py"))
STUDIES = sorted(ROOT.glob("results/*/*.py"))

#: seconds a ``--help`` may take once the libraries are imported (parsing arguments is all it does)
HELP_BUDGET_S = 20.0


def private_mmots_imports(path: Path) -> list[str]:
    """Every ``mmots`` module or name that ``path`` imports whose dotted path has a part starting with ``_``
    (``mmots._fs``, ``mmots.marl._sb3``, ``from mmots.pipeline.run import _job``), wherever the import is."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if (
            isinstance(node, ast.ImportFrom)
            and (node.module or "").split(".")[0] == "mmots"
            and not node.level
        ):
            found += [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            found += [a.name for a in node.names if a.name.split(".")[0] == "mmots"]
    return [name for name in found if any(part.startswith("_") for part in name.split(".")[1:])]


def test_the_check_sees_a_private_module_and_a_private_name(tmp_path):
    script = tmp_path / "s.py"
    script.write_text(
        "import mmots.util\nfrom mmots import load_policy\nfrom mmots._fs import file_sha256\n"
        "def f():\n    from mmots.pipeline.run import _job\n    import mmots.marl._sb3\n"
    )
    assert private_mmots_imports(script) == [
        "mmots._fs.file_sha256",
        "mmots.pipeline.run._job",
        "mmots.marl._sb3",
    ]


@pytest.mark.parametrize("path", [*TOOLS, *STUDIES], ids=lambda p: p.relative_to(ROOT).as_posix())
def test_a_script_imports_no_private_mmots_name(path):
    private = private_mmots_imports(path)
    assert not private, (
        f"{path.relative_to(ROOT)} imports private names: {private} (use mmots.util or public API)"
    )


@pytest.mark.parametrize("path", TOOLS, ids=lambda p: p.name)
def test_a_benchmark_tool_answers_help_and_does_nothing_else(path, monkeypatch, tmp_path):
    monkeypatch.setattr(sys, "argv", [str(path), "--help"])
    monkeypatch.setattr(sys, "path", [str(path.parent), *sys.path])  # as `python benchmarks/X.py` has it
    monkeypatch.chdir(tmp_path)  # anything it wrote would land here
    out = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as done:
        runpy.run_path(str(path), run_name="__main__")
    secs = time.perf_counter() - t0
    assert done.value.code in (0, None), f"{path.name} --help exited {done.value.code}"
    assert out.getvalue().lstrip().startswith("usage:"), out.getvalue()[:200]
    assert not list(tmp_path.iterdir()), (
        f"{path.name} --help wrote {sorted(p.name for p in tmp_path.iterdir())}"
    )
    assert secs < HELP_BUDGET_S, f"{path.name} --help took {secs:.1f} s"
