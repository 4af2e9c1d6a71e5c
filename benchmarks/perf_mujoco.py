"""Speed of the 3-D backend against the 2-D arena and against a bare MuJoCo loop of the same bodies.

    python benchmarks/perf_mujoco.py [--episodes 1 20] [--steps 40] [--repeats 5] [--cell-episodes 20]
                                     [--out results/sim_to_sim/perf.json]

Three loops over the same episodes (Fig. 6 starts, four pursuers and the evader, 24 beams each), measured in
one process, medians over ``--repeats``:

- ``arena_2d``: :class:`mmots.envs.batched.BatchedArena` stepped with fixed actions (every UAV given);
- ``arena_3d``: :class:`mmots.envs.mujoco.MujocoArena` stepped with the same actions (setpoint, cascaded
  controller at every MuJoCo step, MuJoCo, lidar by ``mj_multiRay``, the shared judging);
- ``bare_mujoco``: the 3-D arena's own MuJoCo model (the same bodies and rotors) stepped ``dt / timestep``
  times per environment step with the rotors' constant hover thrust: no controller, no lidar, no game.

A joint step is one environment step of one episode (all its UAVs). Then ``cell``: what one evaluation cell
costs on each backend (the scripted pursuer, 8 m x 4 pursuers, ``--cell-episodes`` episodes of the
protocol, batched as ``mmots evaluate`` flies them, after a one-episode cell of the same backend has warmed
up the process), and the whole Table 2 grid (9 cells x 100 episodes) extrapolated from it. Writes the numbers, the command and the machine's load to ``--out`` (JSON) and a
Markdown table beside it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np


def _arena_rate(cls: Any, n: int, steps: int, repeats: int, **kw: Any) -> float:
    """Joint steps per second of ``cls`` (median over repeats) on ``n`` episodes with fixed actions."""
    from mmots.eval.protocol import Protocol

    p = Protocol(episodes=n, max_steps=10_000, arena={"obstacles": "empty"})
    cfg = p.arena_config(8.0, 4)
    specs = p.episode_specs(4)
    arena = cls(cfg, n, **kw)
    act = np.zeros((n, arena.m, 2), dtype=np.float32)
    act[..., 0], act[..., 1] = 0.2, 0.0
    given = np.ones((n, arena.m), dtype=bool)
    rates = []
    for _ in range(repeats + 1):  # the first round compiles and warms up
        for e, s in enumerate(specs):
            arena.reset(e, seed=s.seed, options=s.options)
        t0 = time.perf_counter()
        done = 0
        for _ in range(steps):
            if not arena.live.all():
                break
            arena.step(act, given)
            done += 1
        rates.append(done * n / (time.perf_counter() - t0))
    return statistics.median(rates[1:])


def _bare_rate(n: int, steps: int, repeats: int) -> float:
    """Joint steps per second of the 3-D arena's MuJoCo model alone (constant hover thrust)."""
    import mujoco

    from mmots.envs.config import ArenaConfig
    from mmots.envs.mujoco import QUADROTOR, MujocoConfig
    from mmots.envs.mujoco.model import dynamics_xml

    s, cfg = MujocoConfig(), ArenaConfig(n_pursuers=4)
    bodies = n * cfg.n_pursuers + n
    model = mujoco.MjModel.from_xml_string(dynamics_xml(bodies, QUADROTOR, s.timestep_s, s.altitude_m))
    data = mujoco.MjData(model)
    ticks = int(round(cfg.dt / s.timestep_s))
    hover = QUADROTOR.mass_kg * 9.81  # the four rotors' thrust at hover, along body z (level)
    xfrc = data.xfrc_applied[1:]
    rates = []
    for _ in range(repeats + 1):
        mujoco.mj_resetData(model, data)
        t0 = time.perf_counter()
        for _ in range(steps):
            for _ in range(ticks):
                xfrc[:, 2] = hover
                mujoco.mj_step(model, data)
        rates.append(steps * n / (time.perf_counter() - t0))
    return statistics.median(rates[1:])


def _cell_seconds(backend: str | None, episodes: int) -> dict[str, float]:
    from mmots.eval.grid import evaluate_cell
    from mmots.eval.protocol import Protocol
    from mmots.registry import load_policy

    policy = load_policy("scripted")
    # warm-up: compiles the numba kernels and builds the scene model once
    evaluate_cell(policy, Protocol(episodes=1), 8.0, 4, backend=backend)
    t0 = time.perf_counter()
    cell = evaluate_cell(policy, Protocol(episodes=episodes), 8.0, 4, backend=backend)
    seconds = time.perf_counter() - t0
    steps = sum(o.steps for o in cell.outcomes)
    return {
        "seconds": seconds,
        "episodes": episodes,
        "joint_steps": steps,
        "joint_steps_per_s": steps / seconds,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter
    )
    ap.add_argument(
        "--episodes", type=int, nargs="+", default=[1, 20], help="batch sizes (episodes stepped at once)"
    )
    ap.add_argument("--steps", type=int, default=40, help="environment steps per repeat (0.5 s each)")
    ap.add_argument(
        "--repeats", type=int, default=5, help="repeats per measurement (median; one more warms up)"
    )
    ap.add_argument(
        "--cell-episodes", type=int, default=20, help="episodes of the timed evaluation cell (0: skip)"
    )
    ap.add_argument("--out", type=Path, default=None, help="JSON file to write (and a .md beside it)")
    args = ap.parse_args(argv)

    from mmots.envs.batched import BatchedArena
    from mmots.envs.mujoco.arena import MujocoArena
    from mmots.util import set_torch_threads

    set_torch_threads(1)
    load_before = os.getloadavg()
    rows = []
    for n in args.episodes:
        r2 = _arena_rate(BatchedArena, n, args.steps, args.repeats)
        r3 = _arena_rate(MujocoArena, n, args.steps, args.repeats)
        rb = _bare_rate(n, args.steps, args.repeats)
        rows.append(
            {
                "episodes": n,
                "uavs_per_episode": 5,
                "arena_2d_joint_steps_per_s": r2,
                "arena_3d_joint_steps_per_s": r3,
                "bare_mujoco_joint_steps_per_s": rb,
                "slowdown_3d_vs_2d": r2 / r3,
                "arena_3d_share_in_bare_mujoco": r3 / rb,
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    cell: dict[str, Any] = {}
    if args.cell_episodes:
        cell = {
            "pymunk": _cell_seconds(None, args.cell_episodes),
            "mujoco": _cell_seconds("mujoco", args.cell_episodes),
        }
        for v in cell.values():
            v["table2_grid_hours_extrapolated"] = v["seconds"] / v["episodes"] * 100 * 9 / 3600
        print(json.dumps(cell), flush=True)
    import mujoco

    result = {
        "rows": rows,
        "cell_8m_4p_scripted": cell,
        "meta": {
            "command": " ".join(["python", *sys.argv]),
            "machine": platform.machine(),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "mujoco": mujoco.__version__,
            "load_average_before": load_before,
            "load_average_after": os.getloadavg(),
            "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        },
    }
    md = [
        "| episodes x 5 UAVs | 2-D arena (joint steps/s) | 3-D arena | bare MuJoCo loop | 3-D slowdown vs 2-D | 3-D / bare |",
        "| ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        md.append(
            f"| {r['episodes']} | {r['arena_2d_joint_steps_per_s']:.0f} | {r['arena_3d_joint_steps_per_s']:.1f} | "
            f"{r['bare_mujoco_joint_steps_per_s']:.1f} | {r['slowdown_3d_vs_2d']:.0f}x | "
            f"{r['arena_3d_share_in_bare_mujoco']:.2f} |"
        )
    for name, v in cell.items():
        md.append(
            f"\none cell (8 m x 4 pursuers, scripted, {v['episodes']} episodes) on {name}: {v['seconds']:.1f} s "
            f"({v['joint_steps_per_s']:.0f} joint steps/s); Table 2's grid (9 cells x 100 episodes) about "
            f"{60 * v['table2_grid_hours_extrapolated']:.1f} min"
        )
    print("\n".join(md))
    if args.out:
        from mmots.util import atomic_write_text

        atomic_write_text(args.out, json.dumps(result, indent=2) + "\n")
        atomic_write_text(args.out.with_suffix(".md"), "\n".join(md) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
