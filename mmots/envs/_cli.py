"""``mmots demo``: a scripted episode in the arena, saved as a trajectory PNG (and optionally a GIF)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import tyro

from mmots.cli import parse
from mmots.envs.config import ArenaConfig

if TYPE_CHECKING:  # pragma: no cover
    from numpy.typing import ArrayLike


@dataclass(frozen=True)
class DemoArgs:
    """Fly scripted pursuers against an evader; save a trajectory PNG (and a GIF)."""

    out: str = "demo"
    """output directory"""
    seed: int = 0
    """episode seed"""
    gif: bool = False
    """also write an animated GIF (needs imageio: pip install mmots[gif])"""
    arena: Annotated[ArenaConfig, tyro.conf.OmitArgPrefixes] = ArenaConfig(
        n_pursuers=3, mode="game", evader="avoid", start="fig6", start_jitter=5.0
    )
    """the arena and its game (the demo's defaults: 3 pursuers, game mode, the paper's jittered Fig. 6 starts)"""


def main(command: str, argv: list[str]) -> int:
    args = parse(DemoArgs, command, argv, aliases={"--pursuers": "--n-pursuers"})
    return run_demo(args)


def run_demo(args: DemoArgs) -> int:
    from mmots.envs import plot_trajectories
    from mmots.registry import load_policy
    from mmots.rollout import run_episodes

    cfg = args.arena
    out = Path(args.out)
    try:  # checked before the episode is flown, so a bad --out costs nothing
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ValueError(f"out: cannot create the directory {str(out)!r} ({e.strerror or e})") from e
    (rec,) = run_episodes(cfg, load_policy("scripted"), [args.seed])
    png = plot_trajectories(
        cfg,
        rec.obstacles,
        rec.positions,
        out / "trajectory.png",
        title=f"scripted pursuers vs '{cfg.evader_behaviour}' evader: {rec.outcome} after {rec.length} steps",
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
