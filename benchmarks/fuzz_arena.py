"""Reliability of the arena at scale: many short episodes of every mode and evader on random layouts.

    python benchmarks/fuzz_arena.py [--episodes 10000] [--batch 256] [--max-steps 40] [--seed 0]

Pursuers fly one of four NaN-free action streams: ``random`` (uniform in [-1, 1]), ``bangbang`` (random
signs), ``ram`` (full throttle, turning hard toward the nearest lidar return: it seeks contacts) and
``extreme`` (random signs times 1e30, which the arena clips). Every episode gets its own seed, so its own
random layout and starts. After every step the script counts, over the UAVs still in the world: non-finite
values (observations, positions, headings, speeds, yaw rates), centres outside the site or inside an
obstacle (static clearance < 0), speeds outside [0, v_max] and yaw rates beyond omega_max (1e-9 slack).
It prints the counts as JSON; all of them but ``episodes`` and ``steps`` must be 0.
``tests/test_batched_fuzz.py`` runs a short version.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time

import numpy as np

from mmots.envs.batched import BatchedArena
from mmots.envs.lidar import BEAM_ANGLES, clearance_rows

MODES = {"train": [dict(n_pursuers=2, n_evaders=2)], "game": [dict(n_pursuers=n) for n in (1, 2, 3, 4)]}
EVADERS = ("static", "avoid", "flee")
STREAMS = ("random", "bangbang", "ram", "extreme")
_SLACK = 1e-9


def _pursuer_actions(stream: str, arena: BatchedArena, rng: np.random.Generator) -> np.ndarray:
    n, m, n_p = arena.n, arena.m, arena.n_p
    acts = np.zeros((n, m, 2), dtype=np.float32)
    if stream == "random":
        acts[:, :n_p] = rng.uniform(-1.0, 1.0, (n, n_p, 2))
    elif stream == "bangbang":
        acts[:, :n_p] = np.sign(rng.uniform(-1.0, 1.0, (n, n_p, 2)))
    elif stream == "extreme":
        acts[:, :n_p] = np.sign(rng.uniform(-1.0, 1.0, (n, n_p, 2))) * np.float32(1e30)
    else:  # ram: full throttle toward the nearest return
        nearest = BEAM_ANGLES[arena.last_obs[:, :n_p, :24].argmin(axis=2)]
        bearing = (nearest + np.pi) % (2.0 * np.pi) - np.pi
        acts[:, :n_p, 0] = 1.0
        acts[:, :n_p, 1] = np.sign(bearing)
    return np.minimum(np.maximum(acts, -1.0), 1.0)  # the views clip; the arena takes clipped actions


def _violations(arena: BatchedArena) -> dict[str, int]:
    cfg = arena.config
    ee, ii = np.nonzero(arena.alive & arena.live.any(axis=1)[:, None])
    pos = arena.pos[ee, ii]
    speed, yaw = arena.speed[ee, ii], arena.yaw_rate[ee, ii]
    state = np.column_stack([pos, arena.heading[ee, ii], speed, yaw])
    obs_rows = arena.last_obs[ee, ii]
    finite = np.isfinite(state).all(axis=1) & np.isfinite(obs_rows).all(axis=1)
    stack, _ = arena._geom(np.arange(arena.n))
    m = arena.m
    static = clearance_rows(
        stack, arena.pos, arena.alive, ee, ii, np.zeros((m, m), dtype=bool), cfg.uav_radius
    )[0]
    outside = (np.abs(pos[:, 0]) > cfg.half_width) | (np.abs(pos[:, 1]) > cfg.half_height)
    vmax = np.asarray(arena.max_speeds)[ii]
    return {
        "non_finite": int((~finite).sum()),
        "outside_site": int(outside.sum()),
        "inside_obstacle": int(((static < 0.0) & ~outside).sum()),
        "speed_violations": int(((speed < -_SLACK) | (speed > vmax + _SLACK)).sum()),
        "yaw_rate_violations": int((np.abs(yaw) > cfg.max_yaw_rate + _SLACK).sum()),
    }


def run(episodes: int = 10000, batch: int = 256, max_steps: int = 40, seed: int = 0) -> dict[str, int]:
    """Fly at least ``episodes`` episodes (every mode, team, evader and action stream in turn, ``batch``
    at a time) and return the counts (see the module docstring)."""
    combos = [
        (mode, team, ev, stream)
        for mode, teams in MODES.items()
        for team, ev, stream in itertools.product(teams, EVADERS, STREAMS)
    ]
    counts = dict.fromkeys(("episodes", "steps", "non_finite", "outside_site", "inside_obstacle"), 0)
    counts.update(speed_violations=0, yaw_rate_violations=0)
    rng = np.random.default_rng([seed, 0xF022])
    next_seed = seed * 10_000_000
    k = 0
    while counts["episodes"] < episodes:
        mode, team, ev, stream = combos[k % len(combos)]
        k += 1
        n = min(batch, episodes - counts["episodes"])
        arena = BatchedArena(dict(mode=mode, evader=ev, obstacles="random", max_steps=max_steps, **team), n)
        for e in range(n):
            arena.reset(e, seed=next_seed)
            next_seed += 1
        for key, v in _violations(arena).items():
            counts[key] += v
        while arena.live.any():
            res = arena.step(_pursuer_actions(stream, arena, rng))
            counts["steps"] += len(res.episodes)
            for key, v in _violations(arena).items():
                counts[key] += v
        counts["episodes"] += n
    return counts


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=10000)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--max-steps", type=int, default=40)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    counts = run(args.episodes, args.batch, args.max_steps, args.seed)
    print(json.dumps({**counts, "wall_s": round(time.perf_counter() - t0, 1)}, indent=2))
    bad = {k: v for k, v in counts.items() if k not in ("episodes", "steps") and v}
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
