"""``mmots train-sac``: stage 1 from the command line (see :func:`mmots.marl.train.train_sac`)."""

from __future__ import annotations

import argparse
import json


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "train-sac",
        help="stage 1: train one SAC per pursuer (MAISAC) and save best/, checkpoints, episodes.csv",
        description="Train the stage-1 MAISAC experts. Writes DIR/manifest.json, DIR/best/<agent_id>.zip "
        "(+ normalization.json), DIR/final/, DIR/checkpoints/, DIR/episodes.csv and DIR/tensorboard/.",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument(
        "--config", metavar="FILE", help="JSON/YAML: ArenaConfig fields, SAC kwargs and run settings"
    )
    budget = p.add_mutually_exclusive_group()
    budget.add_argument("--episodes", type=int, metavar="N", help="total budget in joint episodes")
    budget.add_argument("--timesteps", type=int, metavar="N", help="total budget in joint env steps")
    p.add_argument("--seed", type=int, metavar="S", help="run seed (overrides the config)")
    p.add_argument(
        "--resume", action="store_true", help="continue from the newest complete checkpoint in DIR"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--sharing",
        choices=("independent", "shared"),
        default="independent",
        help="independent: one SAC per pursuer (MAISAC, the paper's); shared: one SAC for every pursuer "
        "through SuperSuit (mmots.marl.shared)",
    )
    p.set_defaults(func=run_train_sac)


def build_config(args: argparse.Namespace):
    """The :class:`TrainSACConfig` from ``--config`` plus command-line overrides."""
    from mmots.marl.config import TrainSACConfig

    cfg = TrainSACConfig.from_file(args.config) if args.config else TrainSACConfig()
    changes: dict = {}
    if args.seed is not None:
        changes["seed"] = args.seed
    if args.episodes is not None:
        changes.update(episodes=args.episodes, timesteps=None)
    if args.timesteps is not None:
        changes.update(timesteps=args.timesteps, episodes=None)
    if getattr(args, "no_progress", False):
        changes["progress_bar"] = False
    return cfg.replace(**changes) if changes else cfg


def run_train_sac(args: argparse.Namespace) -> int:
    from mmots.marl.train import train_sac

    cfg = build_config(args)
    if getattr(args, "sharing", "independent") == "shared":  # one SAC for all pursuers (mmots.marl.shared)
        from mmots.marl.shared import train_shared_sac

        manifest = train_shared_sac(cfg, args.out, resume=args.resume)
    else:
        manifest = train_sac(cfg, args.out, resume=args.resume)
    print(json.dumps({k: manifest[k] for k in ("episodes", "num_timesteps", "best", "wall_s")}, indent=1))
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run ``train-sac`` alone (``python -m mmots.marl._cli train-sac ...``)."""
    parser = argparse.ArgumentParser(prog="mmots")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
