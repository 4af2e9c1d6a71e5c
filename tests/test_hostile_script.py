"""``benchmarks/hostile.py`` (the fuzz-and-fault script) keeps working: its fast cases (no training, no
subprocess) pass here, and every kind of hostile input has cases, the kill -9 resumes included."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "hostile.py"


@pytest.fixture(scope="module")
def hostile():
    spec = importlib.util.spec_from_file_location("hostile_script", PATH)
    module = importlib.util.module_from_spec(spec)
    sys.modules["hostile_script"] = module
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop("hostile_script", None)


def test_every_section_of_the_issue_and_every_kill_has_cases(hostile):
    sections = {c.section for c in hostile.CASES}
    assert sections == {"1", "2", "3", "4", "5", "6", "kill", "lost", "mixed", "one line", "ray"}
    kills = " ".join(c.name for c in hostile.CASES if c.section == "kill")
    for what in ("stage 1", "stage 2", "reproduce", "collect"):
        assert what in kills
    assert len({c.name for c in hostile.CASES}) == len(hostile.CASES) >= 45


def test_the_fast_cases_pass(hostile, tmp_path, capsys):
    rc = hostile.main(["--fast", "--keep", str(tmp_path / "work")])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "NOT OK" not in out and " 0 not ok" in out
