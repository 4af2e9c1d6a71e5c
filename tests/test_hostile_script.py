"""``benchmarks/hostile.py`` is a driver, not a second copy of the cases: it runs the tests of the hostile spec
files through pytest and prints one table row per test; every kind of hostile input has its tests there, the
``kill -9`` resumes of every writing command included."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def hostile():
    import importlib.util

    spec = importlib.util.spec_from_file_location("hostile_script", ROOT / "benchmarks" / "hostile.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop(spec.name, None)


def _test_names(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return [n.name for n in tree.body if isinstance(n, ast.FunctionDef) and n.name.startswith("test_")]


def test_the_cases_are_every_hostile_spec_file_but_this_one(hostile):
    files = hostile.case_files()
    assert all(p.is_file() for p in files)
    names = {p.name for p in files}
    assert {p.name for p in (ROOT / "tests").glob("test_hostile_*.py")} - names == {Path(__file__).name}
    assert {"test_no_overwrite.py", "test_env_validation.py"} <= names
    for what in ("pickle", "files", "checks", "config", "writers", "interrupt", "kill", "leftovers", "ray"):
        assert f"test_hostile_{what}.py" in names, what


def test_every_writing_command_has_a_kill_9_case():
    kills = " ".join(_test_names(ROOT / "tests" / "test_hostile_kill.py"))
    for what in ("stage_1", "stage_2", "reproduce", "collect", "evaluate"):
        assert what in kills, what


def test_a_row_names_the_section_the_case_and_what_was_observed(hostile):
    collector = hostile.Collector()
    item = SimpleNamespace(
        nodeid="tests/test_hostile_files.py::test_a_truncated_file_is_a_one_line_error[config.json]",
        path=ROOT / "tests" / "test_hostile_files.py",
        function=SimpleNamespace(__doc__=None),
        module=SimpleNamespace(__doc__="Every number is covered. More text."),
    )
    collector.pytest_collection_finish(SimpleNamespace(items=[item]))

    def report(when: str, outcome: str, longrepr=None):
        return SimpleNamespace(
            nodeid=item.nodeid, when=when, duration=0.5, longrepr=longrepr,
            skipped=outcome == "skipped", failed=outcome == "failed",
        )  # fmt: skip

    collector.pytest_runtest_logreport(report("setup", "passed"))
    collector.pytest_runtest_logreport(
        report("call", "failed", "    assert x\nE   AssertionError: exit 0 | 1\nE   more")
    )
    (row,) = collector.rows.values()
    assert (row.section, row.case) == ("files", "a truncated file is a one line error [config.json]")
    assert row.expected == "Every number is covered."
    assert not row.ok and row.observed == "call failed: AssertionError: exit 0 | 1" and row.seconds == 1.0
    line = hostile.table([row]).splitlines()[-1]
    assert line.endswith("| **NOT OK** | 1.0 |") and "exit 0 \\| 1" in line


def test_the_slow_cases_run_unless_fast(hostile):
    full, fast = hostile.pytest_args(False, (), None), hostile.pytest_args(True, ("ctrl_c",), "k")
    assert full[full.index("-m") + 1] == "" and fast[fast.index("-m") + 1] == "not slow"
    assert fast[fast.index("-k") + 1] == "ctrl_c" and fast[fast.index("--basetemp") + 1] == "k"


@pytest.mark.slow  # a second pytest run in a fresh process
def test_the_driver_prints_the_table_and_exits_0_when_the_cases_pass(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "HF_HUB_OFFLINE": "1"}
    argv = [sys.executable, str(ROOT / "benchmarks" / "hostile.py"), "--fast", "--only", "one_line_drops"]
    r = subprocess.run(argv, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == "| § | case | expected | observed | ok | s |"
    assert lines[2].startswith("| checks | one line drops torchs advice") and "| passed | ok |" in lines[2]
    assert "1/1 cases ok, 0 not ok" in r.stdout
