"""``mmots demo``: a scripted episode in the arena, saved as a trajectory PNG (and optionally a GIF)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import tyro

from mmots.cli.options import parse
from mmots.envs.config import DEFAULT_EVADER, ArenaConfig

#: the ownership record's kind of a demo's output folder, and the names a demo writes there
DEMO_KIND = "mmots.demo"
DEMO_OWNED = ("trajectory.png", "episode.gif", "summary.json")


@dataclass(frozen=True)
class DemoArgs:
    """Fly scripted pursuers against an evader; save a trajectory PNG (and a GIF)."""

    out: str = "demo"
    """output directory: missing, empty, or an earlier demo's (then with ``--overwrite``)"""
    overwrite: bool = False
    """replace an earlier demo's output in ``--out`` (only the files a demo writes there; a folder holding
    anything else is refused)"""
    seed: int = 0
    """episode seed"""
    gif: bool = False
    """also write an animated GIF (episode.gif: the tracks growing, with axes and a clock; loops)"""
    arena: Annotated[ArenaConfig, tyro.conf.OmitArgPrefixes] = ArenaConfig(
        n_pursuers=3, mode="game", evader=DEFAULT_EVADER, start="fig6", start_jitter=5.0
    )
    """the arena and its game (the demo's defaults: 3 pursuers, game mode, the paper's jittered Fig. 6 starts)"""


def main(command: str, argv: list[str]) -> int:
    args = parse(DemoArgs, command, argv, aliases={"--pursuers": "--n-pursuers"})
    return run_demo(args)


def run_demo(args: DemoArgs) -> int:
    from mmots._fs import atomic_write_text, claim_output_dir
    from mmots.envs import plot_trajectories
    from mmots.eval.figures import TRACK_MARGIN_M
    from mmots.registry import load_policy
    from mmots.rollout import run_episodes

    cfg = args.arena
    out = Path(args.out)
    try:  # checked (and locked) before the episode is flown, so a bad --out costs nothing
        claim_output_dir(out, DEMO_KIND, DEMO_OWNED, overwrite=args.overwrite, flags=("--overwrite",))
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
        zoom_margin_m=TRACK_MARGIN_M,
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
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))
    return 0


def write_gif(cfg, rec, path: Path) -> Path:
    """The episode ``rec`` animated (:func:`mmots.eval.figures.trajectory_gif`: axes, clock, looping)."""
    from mmots.eval.figures import trajectory_gif

    return trajectory_gif(rec, cfg, path, title=f"scripted pursuers vs '{cfg.evader_behaviour}' evader")
