"""``kill -9`` at any moment, then the same command again: every writing command resumes to the bytes of an
uninterrupted run, and what it replaces stays intact until the replacement is complete.

Each test runs the command in a subprocess, kills it with SIGKILL as soon as it reached the moment named
(a checkpoint written, a stage started, a temporary being filled, a cell saved), reruns it in this process
and compares with a straight run of the same command. All of them train or fly for real: ``slow``.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest

from mmots.cli import main

ROOT = Path(__file__).resolve().parents[1]
ARENA = {"mode": "train", "n_pursuers": 2, "n_evaders": 2, "max_steps": 20}
TINY_SAC = {"learning_starts": 10, "batch_size": 8, "buffer_size": 500, "policy_kwargs": {"net_arch": [8]}}
GRID4 = ["--capture-distance", "6", "8", "--pursuers", "2", "3", "--episodes", "2", "--max-steps", "120"]
TINY_DT = ["--context-length", "4", "--hidden-size", "16", "--n-layer", "1", "--n-head", "2",
           "--batch-size", "8", "--eval-steps", "10", "--logging-steps", "10", "--max-ep-len", "64",
           "--eval-windows", "16", "--quiet"]  # fmt: skip

pytestmark = pytest.mark.slow


def _env() -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}
    env.pop("MMOTS_TRUST_PICKLE", None)
    return env


def killed(argv: Sequence[str], when: Callable[[], bool], timeout_s: float = 240.0) -> None:
    """Run ``argv`` in a subprocess and ``kill -9`` it as soon as ``when()`` holds (fails if it finished or
    never got there)."""
    proc = subprocess.Popen(
        list(argv), env=_env(), cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    deadline = time.monotonic() + timeout_s
    try:
        while not when():
            if proc.poll() is not None:
                err = proc.stderr.read().decode() if proc.stderr else ""
                pytest.fail(f"finished (exit {proc.returncode}) before the kill point: {err[-300:]}")
            assert time.monotonic() < deadline, "never reached the kill point"
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def mmots_argv(*argv: str) -> list[str]:
    return [sys.executable, "-m", "mmots", *argv]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    """4 scripted train-mode episodes of 30 steps (2 per tier)."""
    out = tmp_path_factory.mktemp("ds") / "ds"
    argv = ["collect", "--out", str(out), "--episodes", "2", "--tiers", "expert=scripted", "random",
            "--arena", "max_steps=30", "--seed", "5", "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    return out


def test_stage_1_killed_mid_run_resumes_to_the_weights_of_an_uninterrupted_run(tmp_path):
    import torch

    from mmots.marl import TrainSACConfig, train_sac
    from mmots.marl._sb3 import load_actor

    cfg = TrainSACConfig(
        arena=ARENA, sac=TINY_SAC, seed=7, episodes=30, checkpoint_every=1, progress_bar=False
    )
    cfg_file = tmp_path / "k1.json"
    cfg_file.write_text(json.dumps(cfg.to_dict()))
    straight = tmp_path / "straight"
    train_sac(cfg, straight)
    out = tmp_path / "killed"
    killed(
        mmots_argv("train-sac", "--out", str(out), "--config", str(cfg_file)),
        lambda: (out / "checkpoints" / "ep000003" / "manifest.json").is_file(),
    )
    assert main(["train-sac", "--out", str(out), "--config", str(cfg_file), "--resume"]) == 0
    assert json.loads((out / "manifest.json").read_text())["resumed_from"]
    for a in ("pursuer_0", "pursuer_1"):
        s = load_actor(straight / "final" / f"{a}.zip").state_dict()
        k = load_actor(out / "final" / f"{a}.zip").state_dict()
        assert s.keys() == k.keys() and all(torch.equal(s[n], k[n]) for n in s), a


def test_stage_2_killed_mid_run_resumes_from_its_checkpoint_to_the_same_weights(dataset, tmp_path):
    argv = ["--dataset", str(dataset), "--max-steps", "60", "--save-steps", "10", *TINY_DT]
    straight = tmp_path / "straight"
    assert main(["train-dt", "--out", str(straight), *argv]) == 0
    out = tmp_path / "killed"
    work = out.parent / f".{out.name}.mmots-work" / "trainer"
    killed(
        mmots_argv("train-dt", "--out", str(out), *argv),
        lambda: any(work.glob("checkpoint-*/trainer_state.json")) and any(work.glob("checkpoint-2*")),
    )
    assert main(["train-dt", "--out", str(out), *argv]) == 0
    assert json.loads((out / "manifest.json").read_text())["resumed_from_step"]
    assert (out / "model.safetensors").read_bytes() == (straight / "model.safetensors").read_bytes()


REPRO = """
import sys
from mmots.pipeline import get_profile, reproduce
p = get_profile("smoke").replace(policies=("dt", "sac", "scripted"), capture_distances_m=(8.0,), n_pursuers=(2,),
                                 extra_evaders=(), extra_policies=())
reproduce(p, sys.argv[1], progress=False, log=None)
"""


def test_reproduce_killed_during_stage_2_reuses_the_finished_stages_and_gives_the_same_table(tmp_path):
    from mmots.pipeline import get_profile, reproduce

    profile = get_profile("smoke").replace(
        policies=("dt", "sac", "scripted"), capture_distances_m=(8.0,), n_pursuers=(2,), extra_evaders=(),
        extra_policies=(),
    )  # fmt: skip
    straight = tmp_path / "straight"
    reproduce(profile, straight, progress=False, log=None)
    out = tmp_path / "killed"
    killed([sys.executable, "-c", REPRO, str(out)], lambda: any((out / "stages").glob("dt-*")))
    again = reproduce(profile, out, progress=False, log=None)
    assert sum(r.cached for r in again.stages) >= 1
    assert (out / "table2.csv").read_bytes() == (straight / "table2.csv").read_bytes()


def test_collect_overwrite_killed_mid_write_leaves_the_old_dataset_intact_and_a_rerun_is_a_straight_run(
    dataset, tmp_path
):
    import shutil

    from mmots.data import load_dataset, read_manifest
    from mmots.data.hashing import content_sha256

    ds = tmp_path / "ds"
    shutil.copytree(dataset, ds)
    old = read_manifest(ds)["content_sha256"]
    argv = ["--episodes", "40", "--tiers", "expert=scripted", "--arena", "max_steps=60", "--seed", "9",
            "--batch-episodes", "2", "--no-progress"]  # fmt: skip
    killed(
        mmots_argv("collect", "--out", str(ds), "--overwrite", *argv),
        lambda: any(ds.parent.glob(f".{ds.name}.tmp-*")),
    )
    assert content_sha256(load_dataset(ds)) == old  # the old table is whole until it is replaced
    assert main(["collect", "--out", str(ds), "--overwrite", *argv]) == 0
    straight = tmp_path / "straight"
    assert main(["collect", "--out", str(straight), *argv]) == 0
    assert read_manifest(ds)["content_sha256"] == read_manifest(straight)["content_sha256"]
    assert not list(ds.parent.glob(f".{ds.name}.tmp-*"))  # the rerun cleaned what the killed one left


def test_evaluate_killed_after_its_first_cell_runs_the_rest_on_rerun_to_the_same_cells(tmp_path):
    def rows(d: Path) -> list[dict[str, str]]:
        with open(d / "cells.csv") as f:
            return [{k: v for k, v in row.items() if k != "seconds"} for row in csv.DictReader(f)]

    argv = ["evaluate", "--policy", "scripted", *GRID4, "--quiet"]
    straight = tmp_path / "straight"
    assert main([*argv, "--out", str(straight)]) == 0
    out = tmp_path / "killed"
    killed(mmots_argv(*argv, "--out", str(out)), lambda: any((out / "cells").glob("cell_*.json")))
    assert main([*argv, "--out", str(out)]) == 0
    assert rows(out) == rows(straight)
