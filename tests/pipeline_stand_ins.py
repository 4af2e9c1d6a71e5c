"""Stand-in pipeline stages for the backend, lock and sweep tests: module-level (so worker processes and Ray
tasks can receive them), counting their computations in files (a worker's counters would stay in it)."""

import functools
import json
import os
import signal
from pathlib import Path

from mmots.eval.grid import Grid, evaluate_grid
from mmots.pipeline import Profile


def tiny(**changes):
    """A tiny profile: one seed, a 2 x 2 grid of 2 episodes of 30 steps, the flee row for MAIDT."""
    base = Profile(
        name="test",
        seeds=(0,),
        policies=("dt", "bc", "sac", "scripted"),  # the paper-literal columns: their stand-ins are below
        capture_distances_m=(6.0, 8.0),
        n_pursuers=(2, 4),
        episodes=2,
        eval_max_steps=30,
        extra_evaders=("flee",),
        extra_policies=("dt",),
        extra_episodes=2,
        workers=1,
    )
    return base.replace(**changes)


def _count(work, name):
    with open(Path(work).parent / f"calls-{name}.txt", "a") as f:  # the stage cache folder, shared by all
        f.write(f"{os.getpid()}\n")


def calls(out, name):
    """How many times stage ``name`` was computed under the run directory ``out``."""
    p = Path(out) / "stages" / f"calls-{name}.txt"
    return len(p.read_text().splitlines()) if p.exists() else 0


def train(name, config, work, *, kill=False, fail=False):
    """A training stage: leaves what the report reads (episodes.csv, log_history.json)."""
    _count(work, name)
    if kill and not (work / "attempted").exists():  # the first attempt dies as if `kill -9`'d
        (work / "attempted").write_text("1")
        os.kill(os.getpid(), signal.SIGKILL)
    if fail:
        raise RuntimeError(f"{name} interrupted")
    assert all(p for p in config["inputs"].values())
    if name == "sac":
        (work / "episodes.csv").write_text("episode,return_pursuer_0,return_pursuer_1\n0,1,2\n1,3,4\n")
    if name == "dt":
        (work / "log_history.json").write_text(
            json.dumps([{"step": 1, "loss": 1.0}, {"step": 2, "loss": 0.5}])
        )
    return work


def evaluate(config, work):
    """The evaluation stage, flying the scripted pursuer under each policy's name."""
    _count(work, "eval")
    grid = Grid.from_dict(config["grid"])
    return evaluate_grid(
        "scripted", grid, name=config["policy"], pipeline_seed=config["seed"], progress=False
    ).save(work)


def stages(**special):
    """``{stage: function}`` for ``reproduce(stages=...)``; ``special={"dt": {"kill": True}}`` changes one."""
    out = {k: functools.partial(train, k, **special.get(k, {})) for k in ("sac", "data", "dt", "bc")}
    return {**out, "eval": evaluate}
