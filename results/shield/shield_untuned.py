"""The shield where nothing was tuned: random starts, one seeded random obstacle layout, the ``flee`` evader.

Flies each ``NAME=SPEC`` policy over the capture distance x team size grid on a protocol that neither the
policies nor the shield were developed on (protocol seed disjoint from the Table 2 seeds 0, 1, 2), and
writes one ``GridResult`` per policy into ``OUT/NAME`` (``cells.json``, ``cells.csv``, ``outcomes.jsonl``).
An interrupted run resumes cell by cell (``OUT/NAME/cells/``).

    python results/shield/shield_untuned.py --out runs/shield_untuned --seed 1000 --layout-seed 1000 \\
        --policy dt=dt:results/models/maidt-seed0 \\
        --policy dt+shield=shielded:dt:results/models/maidt-seed0
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from mmots.envs.config import ArenaConfig
from mmots.envs.layouts import random_layout
from mmots.eval.grid import Grid, evaluate_grid
from mmots.eval.protocol import Protocol


def untuned_protocol(episodes: int, seed: int, layout_seed: int, max_steps: int = 3000) -> Protocol:
    """Random starts, the ``flee`` evader and the random layout drawn from ``layout_seed`` (one for all episodes)."""
    layout = random_layout(ArenaConfig(), np.random.default_rng(layout_seed))
    return Protocol(
        episodes=episodes,
        seed=seed,
        start="random",
        evader="flee",
        max_steps=max_steps,
        arena={"obstacles": [dict(o) for o in layout]},
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", action="append", required=True, help="NAME=SPEC (repeatable)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int, default=1000, help="protocol seed (default 1000)")
    ap.add_argument("--pipeline-seed", type=int, default=0, help="the policies' pipeline seed (a label)")
    ap.add_argument("--layout-seed", type=int, default=1000, help="seed of the random obstacle layout")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--capture-distance", default="6,7,8")
    ap.add_argument("--pursuers", default="2,3,4")
    ap.add_argument("--max-steps", type=int, default=3000, help="step limit of an episode (default 3000)")
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args(argv)
    protocol = untuned_protocol(args.episodes, args.seed, args.layout_seed, args.max_steps)
    grid = Grid(
        tuple(float(v) for v in args.capture_distance.split(",")),
        tuple(int(v) for v in args.pursuers.split(",")),
        protocol,
    )
    out = Path(args.out)
    for item in args.policy:
        name, _, spec = item.partition("=")
        if not spec:
            raise ValueError(f"--policy: expected NAME=SPEC, got {item!r}")
        res = evaluate_grid(
            spec,
            grid,
            name=name,
            pipeline_seed=args.pipeline_seed,
            workers=args.workers,
            progress=False,
            sample_cells=(),
            checkpoint_dir=out / name / "cells",
        )
        res.save(out / name)
        rows = res.rows()
        print(
            json.dumps(
                {
                    "policy": name,
                    "success": [round(r["success_rate"], 3) for r in rows],
                    "collision": [round(r["collision_rate"], 3) for r in rows],
                    "seconds": round(sum(r["seconds"] for r in rows), 1),
                }
            ),
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
