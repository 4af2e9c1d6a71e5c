"""The arena at simulator scale (issue 17): the batched arena at N = 1, 16, 64, 256 episodes against VMAS at
the same N, and the evaluation grid's time against the commit before the batched arena.

Run alone (``python benchmarks/perf_arena.py``) or through ``benchmarks/perf.py`` (section ``arena``).

Batched arena: ``BatchedArena`` with 5 UAVs (4 pursuers with random actions and the ``avoid`` evader, game
mode, default layout, 24 beams), finished episodes reset with fresh seeds so the batch stays full; a joint
step is one episode advancing one step. Rates are medians over repeats of this process's CPU time
(``time.process_time``): on a shared machine wall time mostly measures the neighbours.

VMAS (the optional ``bench`` extra: ``pip install -e '.[bench]'``; CPU, one torch thread) runs its
``navigation`` scenario with 5 agents and 24 lidar rays at the same N, random actions; without ``vmas`` the
result says so (``vmas: not installed``) and its keys are left out.

Evaluation grid: the Table 2 grid (9 cells: 6/7/8 m x 2/3/4 pursuers, ``avoid`` evader, Fig. 6 starts)
flown by each policy of :data:`GRID_POLICIES` in a fresh process of this tree and in one of the commit
``before`` (default ``afc736e``, the last one flying one episode at a time; checked out into a temporary
``git worktree`` that is removed afterwards), both after a one-episode warm-up (numba compiles, torch
loads). Their success rates must agree, cell for cell (the batched arena flies the same episodes).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from mmots.envs.batched import BatchedArena

BATCH_SIZES = (1, 16, 64, 256)
#: the policies whose evaluation grid is timed: the arena-bound scripted pursuer and the stage-2 MAIDT
#: (a committed model; the same files in both trees)
GRID_POLICIES = ("scripted", "dt:results/models/maidt-seed0")
BEFORE = "afc736e"
ROOT = Path(__file__).resolve().parents[1]

# run in a fresh process with the tree to time on PYTHONPATH and as the working directory
_GRID_CHILD = r"""
import json, sys, time
from mmots.eval.grid import Grid, evaluate_grid
from mmots.eval.protocol import Protocol
policy, episodes = sys.argv[1], int(sys.argv[2])
evaluate_grid(policy, Grid((6.0,), (2,), Protocol(episodes=1)), progress=False)  # warm-up
t0, c0 = time.perf_counter(), time.process_time()
res = evaluate_grid(policy, Grid(protocol=Protocol(episodes=episodes)), progress=False)
wall, cpu = time.perf_counter() - t0, time.process_time() - c0
print(json.dumps({"wall_s": wall, "cpu_s": cpu, "success": [c.metrics.success_rate for c in res.cells]}))
"""


def batched_steps_per_second(n: int, steps: int, repeats: int) -> float:
    """Median joint steps/s of ``BatchedArena`` with ``n`` episodes of 5 UAVs (see the module docstring)."""
    arena = BatchedArena(dict(n_pursuers=4, mode="game"), n)
    for e in range(n):
        arena.reset(e, seed=e)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (steps, n, arena.m, 2)).astype(np.float32)
    seed = n
    rates = []
    for r in range(repeats + 1):
        done = 0
        t0 = time.process_time()
        for k in range(steps):
            done += len(arena.step(acts[k]).episodes)
            for e in np.nonzero(~arena.live.any(axis=1))[0].tolist():
                arena.reset(e, seed=seed)
                seed += 1
        if r:  # the first repeat warms up (numba compiles, caches fill)
            rates.append(done / (time.process_time() - t0))
    return statistics.median(rates)


def vmas_steps_per_second(n: int, steps: int, repeats: int) -> float | None:
    """Median joint steps/s of VMAS ``navigation`` (5 agents, 24 lidar rays, CPU) with ``n`` environments;
    ``None`` when ``vmas`` is not installed."""
    try:
        import torch
        import vmas
    except ImportError:
        return None
    env = vmas.make_env(
        "navigation", num_envs=n, device="cpu", continuous_actions=True, seed=0, n_agents=5, n_lidar_rays=24
    )
    env.reset()
    gen = torch.Generator().manual_seed(0)
    acts = [[torch.rand(n, 2, generator=gen) * 2 - 1 for _ in env.agents] for _ in range(steps)]
    rates = []
    for r in range(repeats + 1):
        t0 = time.process_time()
        for k in range(steps):
            env.step(acts[k])
        if r:
            rates.append(n * steps / (time.process_time() - t0))
    return statistics.median(rates)


def batched_section(quick: bool = False) -> dict[str, float | str]:
    """Joint steps/s of the batched arena and of VMAS at every N of :data:`BATCH_SIZES`, and their ratio."""
    out: dict[str, float | str] = {}
    repeats = 2 if quick else 5
    for n in BATCH_SIZES:
        steps = max(20, (1000 if quick else 4000) // n)
        ours = batched_steps_per_second(n, steps, repeats)
        out[f"batched_steps_per_s_5uav_n{n}"] = ours
        peer = vmas_steps_per_second(n, steps, repeats)
        if peer is None:
            out["vmas"] = "not installed (pip install -e '.[bench]')"
            continue
        out[f"vmas_steps_per_s_5agent_24ray_n{n}"] = peer
        out[f"batched_vs_vmas_n{n}"] = ours / peer
    return out


def _grid_in(tree: Path, policy: str, episodes: int) -> dict[str, object]:
    env = dict(os.environ, PYTHONPATH=str(tree), HF_HUB_OFFLINE="1", OMP_NUM_THREADS="1")
    done = subprocess.run(
        [sys.executable, "-c", _GRID_CHILD, policy, str(episodes)],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode:
        raise RuntimeError(f"evaluation grid in {tree} ({policy}) failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def grid_section(episodes: int, before: str = BEFORE) -> dict[str, float | str]:
    """Wall and CPU seconds of the evaluation grid, ``episodes`` per cell, in this tree and at ``before``."""
    out: dict[str, float | str] = {"grid_episodes_per_cell": float(episodes), "grid_before_commit": before}
    with tempfile.TemporaryDirectory(prefix="perf-before-") as tmp:
        old = Path(tmp) / "tree"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(old), before], check=True
        )
        try:
            for policy in GRID_POLICIES:
                key = policy.split(":", 1)[0]
                now, then = _grid_in(ROOT, policy, episodes), _grid_in(old, policy, episodes)
                if now["success"] != then["success"]:
                    raise RuntimeError(
                        f"{policy}: success rates differ: {now['success']} vs {then['success']}"
                    )
                for k in ("wall_s", "cpu_s"):
                    out[f"grid_{key}_{k}"] = float(now[k])  # type: ignore[arg-type]
                    out[f"grid_{key}_{k}_before"] = float(then[k])  # type: ignore[arg-type]
                out[f"grid_{key}_speedup_wall"] = float(then["wall_s"]) / float(now["wall_s"])  # type: ignore[arg-type]
                out[f"grid_{key}_speedup_cpu"] = float(then["cpu_s"]) / float(now["cpu_s"])  # type: ignore[arg-type]
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], check=False)
    return out


def run(quick: bool = False) -> dict[str, float | str]:
    out = batched_section(quick)
    out.update(grid_section(2 if quick else 10))
    return out


if __name__ == "__main__":
    print(json.dumps(run("--quick" in sys.argv), indent=2))
