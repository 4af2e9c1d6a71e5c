"""Pictures of the cluttered rows: one episode of a policy on the ``cluttered`` layout and on a ``cluttered_random`` one.

Flies ``--policy`` on the first episode of the clutter protocol of pipeline seed 0 (Fig. 6 starts, 5 m jitter,
the ``avoid`` evader, protocol seed ``CLUTTER_PROTOCOL_SEED``) and saves a Fig. 6-style trajectory plot per
layout into ``OUT/<layout>_<name>.png``.

    python results/clutter/clutter_layouts.py --policy scripted-detour --name scripted --out results/clutter
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mmots.envs.layouts_clutter import CLUTTER_PROTOCOL_SEED
from mmots.envs.render import plot_trajectories
from mmots.eval.protocol import Protocol
from mmots.registry import load_policy
from mmots.rollout import run_episodes


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", default="scripted", help="KIND[:PATH] (default scripted)")
    ap.add_argument("--name", default="scripted", help="file name part")
    ap.add_argument("--out", required=True)
    ap.add_argument("--pursuers", type=int, default=3)
    ap.add_argument("--episode", type=int, default=0, help="which episode of the protocol (default 0)")
    args = ap.parse_args(argv)
    for layout in ("cluttered", "cluttered_random"):
        p = Protocol(episodes=args.episode + 1, seed=CLUTTER_PROTOCOL_SEED, arena={"obstacles": layout})
        cfg = p.arena_config(8.0, args.pursuers)
        spec = p.episode_specs(args.pursuers)[args.episode]
        (rec,) = run_episodes(cfg, load_policy(args.policy), [spec.seed], options=spec.options, record=False)
        crashed = [f"{a} ({rec.collided_with[a]})" for a in rec.pursuers if rec.collided[a]]
        title = f"{args.name} on {layout}: {rec.outcome} after {rec.length} steps" + (
            f"; crashed: {', '.join(crashed)}" if crashed else ""
        )
        out = plot_trajectories(
            cfg, rec.obstacles, rec.positions, Path(args.out) / f"{layout}_{args.name}.png", title=title
        )
        print(out, rec.outcome, rec.length, crashed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
