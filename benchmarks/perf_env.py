"""Speed of the arena: joint steps/s with 2 and 5 UAVs, the lidar against a loop of pymunk queries, and the
batched arena at N = 1, 16, 64, 256 episodes against VMAS at the same N.

Run alone (``python benchmarks/perf_env.py``) or through ``benchmarks/perf.py``. Numbers are medians over
repeats of this process's CPU time (``time.process_time``): on a shared machine wall time mostly measures the
neighbours, CPU time measures one core's worth of work. The lidar comparison runs both implementations on the
same scenes in the same process.

The batched section steps ``BatchedArena`` (5 UAVs: 4 pursuers with random actions and the ``avoid`` evader,
game mode, default layout, 24 beams), resetting finished episodes with fresh seeds so the batch stays full; a
joint step is one episode advancing one step. VMAS (an optional bench extra: ``pip install vmas``; CPU, one
torch thread) runs its ``navigation`` scenario with 5 agents and 24 lidar rays at the same N; without
``vmas`` those keys are left out.
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np
import pymunk

from mmots.envs import pursuit_evasion_v0
from mmots.envs.batched import BatchedArena
from mmots.envs.lidar import BEAM_ANGLES

BATCH_SIZES = (1, 16, 64, 256)


def joint_steps_per_second(n_pursuers: int, n_evaders: int, mode: str, steps: int, repeats: int) -> float:
    """Median joint env steps/s with random pursuer actions on the default layout (resets included)."""
    env = pursuit_evasion_v0.parallel_env(n_pursuers=n_pursuers, n_evaders=n_evaders, mode=mode)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (steps, n_pursuers, 2)).astype(np.float32)
    names = [f"pursuer_{i}" for i in range(n_pursuers)]
    rates = []
    for r in range(repeats + 1):
        env.reset(seed=r)
        t0 = time.process_time()
        for k in range(steps):
            if not env.agents:
                env.reset()
            env.step({a: acts[k, i] for i, a in enumerate(names) if a in env._alive_set})
        if r:  # the first repeat warms up (numba compiles, caches fill)
            rates.append(steps / (time.process_time() - t0))
    return statistics.median(rates)


def pymunk_lidar(env, row: int) -> np.ndarray:
    """The peer: one ``segment_query_first`` per beam (what a straightforward pymunk lidar does)."""
    w = env.world
    p, psi, rng = w.pos[row], w.heading[row], env.config.lidar_range
    start = (float(p[0]), float(p[1]))
    filt = pymunk.ShapeFilter(group=row + 1)
    out = np.empty(len(BEAM_ANGLES))
    for k, ang in enumerate(BEAM_ANGLES):
        end = (p[0] + rng * math.cos(psi + ang), p[1] + rng * math.sin(psi + ang))
        hit = w.space.segment_query_first(start, end, 0.0, filt)
        out[k] = rng if hit is None else hit.alpha * rng
    return out


def lidar_comparison(n_scenes: int = 200, repeats: int = 5) -> dict[str, float]:
    """Ours (all UAVs at once) vs the pymunk loop on the same 5-UAV scenes: speed ratio and max difference."""
    env = pursuit_evasion_v0.parallel_env(n_pursuers=4, mode="game", max_steps=100000)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    scenes = []
    for _ in range(n_scenes):
        if not env.agents:
            env.reset()
        env.step({a: rng.uniform(-1, 1, 2) for a in env.agents if a.startswith("pursuer")})
        rows = np.nonzero(env.world.alive)[0]
        scenes.append((env.world.pos.copy(), env.world.heading.copy(), env.world.alive.copy()))
    # replay each scene into the world so both implementations see exactly the same bodies
    max_diff = 0.0
    t_ours, t_ref = [], []
    for _ in range(repeats):
        a = b = 0.0
        for pos, heading, alive in scenes:
            w = env.world
            for i in np.nonzero(alive)[0]:
                w.place(int(i), pos[i, 0], pos[i, 1], heading[i])
            rows = np.nonzero(w.alive)[0]
            t0 = time.process_time()
            ours = w.lidar(rows)
            t1 = time.process_time()
            ref = np.stack([pymunk_lidar(env, int(r)) for r in rows])
            t2 = time.process_time()
            a += t1 - t0
            b += t2 - t1
            max_diff = max(max_diff, float(np.abs(ours - ref).max()))
        t_ours.append(a)
        t_ref.append(b)
    ours_s, ref_s = statistics.median(t_ours), statistics.median(t_ref)
    return {
        "lidar_ours_us_per_scene": 1e6 * ours_s / n_scenes,
        "lidar_pymunk_us_per_scene": 1e6 * ref_s / n_scenes,
        "lidar_speedup": ref_s / ours_s,
        "lidar_max_abs_diff_m": max_diff,
    }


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
        if r:  # the first repeat warms up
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


def batched_section(quick: bool = False) -> dict[str, float]:
    """Joint steps/s of the batched arena and of VMAS at every N of :data:`BATCH_SIZES`, and their ratio."""
    out: dict[str, float] = {}
    repeats = 2 if quick else 3
    for n in BATCH_SIZES:
        steps = max(20, (1500 if quick else 6000) // n)
        ours = batched_steps_per_second(n, steps, repeats)
        out[f"batched_steps_per_s_5uav_n{n}"] = ours
        peer = vmas_steps_per_second(n, steps, repeats)
        if peer is not None:
            out[f"vmas_steps_per_s_5agent_24ray_n{n}"] = peer
            out[f"batched_vs_vmas_n{n}"] = ours / peer
    return out


def run(quick: bool = False) -> dict[str, float]:
    steps, repeats = (500, 3) if quick else (3000, 5)
    out = {
        "env_steps_per_s_2uav_train": joint_steps_per_second(1, 1, "train", steps, repeats),
        "env_steps_per_s_4uav_train": joint_steps_per_second(2, 2, "train", steps, repeats),
        "env_steps_per_s_5uav_game": joint_steps_per_second(4, 1, "game", steps, repeats),
    }
    out.update(lidar_comparison(50 if quick else 200, repeats))
    out.update(batched_section(quick))
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))
