"""The arena at simulator scale: the batched arena at N = 1, 16, 64, 256 episodes against VMAS at
the same N (the evaluation grid's time against the commit before the batched arena is ``perf_grid.py``).

Run alone (``python benchmarks/perf_arena.py``) or through ``benchmarks/perf.py`` (section ``arena``).

Batched arena: ``BatchedArena`` with 5 UAVs (4 pursuers with random actions and the ``avoid`` evader, game
mode, default layout, 24 beams), finished episodes reset with fresh seeds so the batch stays full; a joint
step is one episode advancing one step. Rates are medians over repeats of this process's CPU time
(``time.process_time``): on a shared machine wall time mostly measures the neighbours.

VMAS (the optional ``bench`` extra: ``pip install -e '.[bench]'``; CPU, one torch thread) runs its
``navigation`` scenario with 5 agents and 24 lidar rays at the same N, random actions; without ``vmas`` the
result says so (``vmas: not installed``) and its keys are left out.
"""

from __future__ import annotations

import json
import statistics
import time

import numpy as np

from mmots.envs.batched import BatchedArena

BATCH_SIZES = (1, 16, 64, 256)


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


def run(quick: bool = False) -> dict[str, float | str]:
    return batched_section(quick)


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats and batch sizes (a smoke check)")
    print(json.dumps(run(parser.parse_args().quick), indent=2))
