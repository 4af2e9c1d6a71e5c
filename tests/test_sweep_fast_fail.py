"""``mmots sweep`` with a misspelled ``--set`` field fails before the heavy libraries are imported: what it
imports is checked here in a fresh process (the time it takes is measured by benchmarks/perf_cli.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: what a stage imports and a field-name check must not: the learning libraries and the arena's physics
HEAVY = ("torch", "transformers", "datasets", "stable_baselines3", "numba", "pymunk", "matplotlib", "ray")

PROBE = f"""
import json, sys
from mmots import cli
rc = cli.main(sys.argv[1:])
print(json.dumps({{"rc": rc, "loaded": sorted(m for m in {HEAVY!r} if m in sys.modules)}}))
"""


def _sweep_in_a_fresh_process(tmp_path: Path, *args: str) -> tuple[dict, str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "HF_HUB_OFFLINE": "1"}
    proc = subprocess.run(
        [sys.executable, "-c", PROBE, "sweep", "--profile", "smoke", *args, "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=120,
    )
    return json.loads(proc.stdout.strip().splitlines()[-1]), proc.stderr


@pytest.mark.parametrize(
    ("setting", "match"),
    [
        ("dt.hiden_size=8,16", "dt (DTConfig) has no field 'hiden_size'"),
        ("sac.timestep=10", "sac (TrainSACConfig) has no field 'timestep'"),
        ("episods=3", "Profile has no field 'episods'"),
    ],
)
def test_a_misspelled_field_fails_without_importing_torch_or_the_arena(tmp_path, setting, match):
    result, err = _sweep_in_a_fresh_process(tmp_path, "--set", "data.episodes=1,2", "--set", setting)
    assert result["rc"] == 2
    assert match in err and err.count("\n") == 1
    assert result["loaded"] == []
    assert not (tmp_path / "o").exists()


def test_help_still_shows_the_options(tmp_path):
    """The early check reads only --set and steps aside for --help."""
    result, _ = _sweep_in_a_fresh_process(tmp_path, "--set", "dt.hiden_size=8", "--help")
    assert result["rc"] == 0
