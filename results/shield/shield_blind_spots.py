"""Why a lidar-only shield still lets teammates collide: how often the beams saw the UAV that was hit.

Flies a policy behind the shield on one cell (recorded), and for every pursuer that crashed into another
UAV looks at the observations of its last ``--steps`` steps: was the teammate it came closest to on one of
the 24 beams (a reading within 1 m of that teammate's surface distance)? A UAV body (0.5 m radius) beyond
the safe distance subtends less than 9 degrees, and the beams are 15 degrees apart. Prints JSON.

    python results/shield/shield_blind_spots.py --policy dt:results/models/maidt-seed0 --episodes 20
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from mmots.eval.protocol import Protocol
from mmots.registry import load_policy
from mmots.rollout import run_episodes
from mmots.safety import Shielded
from mmots.util import torch_threads


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", required=True, help="KIND:PATH of the inner policy")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=500, help="protocol seed (default 500, a development seed)")
    ap.add_argument("--capture-distance", type=float, default=8.0)
    ap.add_argument("--pursuers", type=int, default=4)
    ap.add_argument("--steps", type=int, default=4, help="last steps looked at before each crash")
    args = ap.parse_args(argv)
    protocol = Protocol(episodes=args.episodes, seed=args.seed)
    cfg = protocol.arena_config(args.capture_distance, args.pursuers)
    specs = protocol.episode_specs(args.pursuers)
    with torch_threads(1):
        shield = Shielded(load_policy(args.policy))
        recs = run_episodes(cfg, shield, [s.seed for s in specs], options=[s.options for s in specs])
    seen = np.zeros(args.steps, dtype=int)
    crashes = 0
    dist = [[] for _ in range(args.steps)]
    for r in recs:
        for a in r.pursuers:
            if r.collided_with.get(a) != "uav":
                continue
            crashes += 1
            T = len(r.observations[a])
            for j, t in enumerate(range(T - args.steps, T)):
                if t < 0:
                    continue
                others = [b for b in r.pursuers if b != a]
                pos = {b: r.positions[b][min(t, len(r.positions[b]) - 1)] for b in others}
                rel = {b: pos[b] - r.positions[a][t] for b in others}
                b = min(rel, key=lambda k: float(np.hypot(*rel[k])))
                d = float(np.hypot(*rel[b]))
                surface = d - cfg.uav_radius
                seen[j] += bool((np.abs(r.observations[a][t, :24] - surface) < 1.0).any())
                dist[j].append(d)
    report = {
        "policy": f"shielded:{args.policy}",
        "cell": [args.capture_distance, args.pursuers],
        "episodes": args.episodes,
        "protocol_seed": args.seed,
        "uav_crashes": crashes,
        "steps_before_crash": list(range(-args.steps + 1, 1)),
        "teammate_on_a_beam": seen.tolist(),
        "median_centroid_distance_m": [round(float(np.median(x)), 1) if x else None for x in dist],
        "interventions_per_decision": shield.interventions / max(shield.decisions, 1),
    }
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
