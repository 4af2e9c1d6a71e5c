"""Speed of the arena: joint steps/s of the PettingZoo env with 2, 4 and 5 UAVs, and the lidar against a loop
of pymunk queries (the batched arena against VMAS is ``perf_arena.py``).

Run alone (``python benchmarks/perf_env.py``) or through ``benchmarks/perf.py``. Numbers are medians over
repeats of this process's CPU time (``time.process_time``): on a shared machine wall time mostly measures the
neighbours, CPU time measures one core's worth of work. The lidar comparison runs both implementations on the
same scenes in the same process.
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np
import pymunk

from mmots.envs import pursuit_evasion_v0
from mmots.envs.lidar import BEAM_ANGLES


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


def run(quick: bool = False) -> dict[str, float]:
    steps, repeats = (500, 3) if quick else (3000, 5)
    out = {
        "env_steps_per_s_2uav_train": joint_steps_per_second(1, 1, "train", steps, repeats),
        "env_steps_per_s_4uav_train": joint_steps_per_second(2, 2, "train", steps, repeats),
        "env_steps_per_s_5uav_game": joint_steps_per_second(4, 1, "game", steps, repeats),
    }
    out.update(lidar_comparison(50 if quick else 200, repeats))
    return out


if __name__ == "__main__":
    import argparse
    import json

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps and repeats (a smoke check)")
    print(json.dumps(run(parser.parse_args().quick), indent=2))
