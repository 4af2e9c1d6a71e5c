"""Two processes running the same stage at once: one computes it, the other waits for the lock and reuses it."""

import json
import multiprocessing
import time
from pathlib import Path

from mmots.pipeline.cache import load_stage, run_stage

CONFIG = {"seed": 0, "options": {"steps": 3}}


def _slow_stage(config, work):
    """Announces that it started, then takes long enough for the second process to arrive."""
    with open(work.parent / "calls.txt", "a") as f:
        f.write("x\n")
    (work.parent / "started").write_text("1")
    time.sleep(2.0)
    (work / "weights.txt").write_text("trained")
    return work


def _run(root, result_file):
    lines = []
    run = run_stage(root, "sac", CONFIG, _slow_stage, log=lines.append)
    Path(result_file).write_text(json.dumps({"cached": run.cached, "root": str(run.root), "log": lines}))


def test_two_processes_running_one_stage_compute_it_once_and_both_get_it(tmp_path):
    root = tmp_path / "stages"
    ctx = multiprocessing.get_context("spawn")
    first = ctx.Process(target=_run, args=(root, tmp_path / "first.json"))
    first.start()
    deadline = time.monotonic() + 120
    while not (root / "started").exists():  # the first one is inside the stage, holding its lock
        assert first.is_alive() and time.monotonic() < deadline
        time.sleep(0.05)
    second = ctx.Process(target=_run, args=(root, tmp_path / "second.json"))
    second.start()
    first.join(120)
    second.join(120)
    assert first.exitcode == second.exitcode == 0
    a, b = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("first", "second"))
    assert (root / "calls.txt").read_text() == "x\n"  # computed once
    assert (a["cached"], b["cached"]) == (False, True) and a["root"] == b["root"]
    done = load_stage(root, "sac", CONFIG)
    assert done is not None and (done.artefact / "weights.txt").read_text() == "trained"
    assert not list(root.glob("*.partial"))
