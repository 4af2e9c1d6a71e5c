"""``mmots demo``: a scripted episode in the arena, saved as a trajectory PNG (and optionally a GIF)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover
    from numpy.typing import ArrayLike


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo", help="fly scripted pursuers against an evader; save a trajectory PNG (and a GIF)"
    )
    p.add_argument("--out", default="demo", help="output directory (default: ./demo)")
    p.add_argument("--pursuers", type=int, default=3, help="number of pursuers (default 3)")
    p.add_argument("--evader", default="avoid", choices=["static", "avoid", "flee"], help="evader behaviour")
    p.add_argument("--start", default="fig6", choices=["fig6", "random"], help="start states (default fig6)")
    p.add_argument("--obstacles", default="default", help="layout name: default, random, empty")
    p.add_argument("--seed", type=int, default=0, help="episode seed")
    p.add_argument("--max-steps", type=int, default=3000, help="truncation (steps)")
    p.add_argument(
        "--gif",
        action="store_true",
        help="also write an animated GIF (needs imageio: pip install mmots[gif])",
    )
    p.set_defaults(func=run_demo)


def run_demo(args: argparse.Namespace) -> int:
    from mmots.envs import ArenaConfig, plot_trajectories
    from mmots.registry import load_policy
    from mmots.rollout import run_episodes

    cfg = ArenaConfig(
        n_pursuers=args.pursuers,
        mode="game",
        evader=args.evader,
        start=args.start,
        start_jitter=5.0 if args.start == "fig6" else 0.0,
        obstacles=args.obstacles,
        max_steps=args.max_steps,
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (rec,) = run_episodes(cfg, load_policy("scripted"), [args.seed])
    png = plot_trajectories(
        cfg,
        rec.obstacles,
        rec.positions,
        out / "trajectory.png",
        title=f"scripted pursuers vs '{args.evader}' evader: {rec.outcome} after {rec.length} steps",
        captured_at=rec.time_to_capture,
    )
    summary = {
        "outcome": rec.outcome,
        "length": rec.length,
        "returns": rec.returns,
        "seed": args.seed,
        "png": str(png),
    }
    if args.gif:
        summary["gif"] = str(write_gif(cfg, rec, out / "episode.gif"))
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))
    return 0


def write_gif(cfg, rec, path: Path, every: int = 2) -> Path:
    """Render the recorded positions of ``rec`` frame by frame into an animated GIF."""
    try:
        import imageio.v2 as imageio
    except ImportError as exc:  # optional extra
        raise ValueError("--gif needs imageio: pip install 'mmots[gif]'") from exc
    import numpy as np

    from mmots.envs.render import render_frame

    names = rec.agent_ids
    n_p = len(rec.pursuers)
    T = max(len(rec.positions[a]) for a in names)
    pos = np.stack(
        [
            np.concatenate([rec.positions[a], np.repeat(rec.positions[a][-1:], T - len(rec.positions[a]), 0)])
            for a in names
        ],
        axis=1,
    )  # [T, M, 2]
    frames: list[ArrayLike] = []
    for t in range(0, T, every):
        d = pos[min(t + 1, T - 1)] - pos[t]
        heading = np.arctan2(d[:, 1], d[:, 0])
        alive = np.array([t < len(rec.positions[a]) for a in names])
        frames.append(render_frame(cfg, rec.obstacles, pos[t], heading, alive, n_p, pos[: t + 1]))
    imageio.mimsave(path, frames, duration=0.05)
    return path
