"""``mmots train-sac``: stage 1 from the command line (see :func:`mmots.marl.train.train_sac`).

Writes DIR/manifest.json, DIR/best/<agent_id>.zip (+ normalization.json), DIR/final/, DIR/checkpoints/,
DIR/episodes.csv and DIR/tensorboard/. The options after ``--out``, ``--config`` and ``--resume`` are the
fields of :class:`~mmots.marl.config.TrainSACConfig`; ``--config FILE`` gives their defaults.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Annotated

import tyro

from mmots.cli.options import Device, parse, pre_parse, use_device
from mmots.marl.config import TrainSACConfig


@dataclass(frozen=True)
class TrainSACArgs:
    """Train the stage-1 MAISAC experts."""

    out: Annotated[str, tyro.conf.arg(metavar="DIR")]
    """output directory"""
    config: Annotated[str | None, tyro.conf.arg(metavar="FILE")] = None
    """JSON, TOML or YAML: ArenaConfig fields, SAC kwargs and run settings (the defaults of the options below)"""
    resume: bool = False
    """continue the run in DIR from its newest complete checkpoint (the configuration must be the saved
    config.json's but for the budget)"""
    overwrite: bool = False
    """replace the train-sac run in DIR (deletes only what train-sac wrote; refused if DIR holds other files)"""
    device: Device = "cpu"
    """torch device of the SAC networks: cpu, cuda, or auto (cuda when torch sees a GPU). cpu by default, where
    stage 1 runs by default (small networks, one transition per step). --sharing shared: cpu only"""
    run: Annotated[TrainSACConfig, tyro.conf.OmitArgPrefixes] = TrainSACConfig()
    """the run (``--episodes`` or ``--timesteps`` replaces the other budget)"""


def build_config(argv: list[str]) -> TrainSACConfig:
    """The defaults of ``train-sac``'s config options: ``--config FILE`` with a budget given on the command
    line replacing the file's other budget (``--timesteps`` clears ``episodes`` and back)."""
    pre = pre_parse(argv, "--config", "--episodes", "--timesteps")
    cfg = TrainSACConfig.from_file(pre.config) if pre.config else TrainSACConfig()
    if pre.episodes is not None:
        cfg = cfg.replace(episodes=int(pre.episodes), timesteps=None)
    elif pre.timesteps is not None:
        cfg = cfg.replace(timesteps=int(pre.timesteps), episodes=None)
    return cfg


def main(command: str, argv: list[str]) -> int:
    default = TrainSACArgs(out=tyro.MISSING, run=build_config(argv))  # type: ignore[arg-type]
    args = parse(
        TrainSACArgs,
        command,
        argv,
        default=default,
        aliases={"--no-progress": "--no-progress-bar", "--quiet": "--no-progress-bar"},
    )
    from mmots.marl.train import train_sac

    if args.run.sharing == "shared" and args.device != "cpu":
        raise ValueError(f"--device: --sharing shared trains on cpu only, got --device {args.device}")
    device = use_device(command, args.device, announce=False)  # the printed manifest says it
    manifest = train_sac(  # --sharing shared: one SAC for every pursuer (mmots.marl.manager)
        args.run,
        args.out,
        resume=args.resume,
        overwrite=args.overwrite,
        device=device,
    )
    print(
        json.dumps(
            {
                k: manifest[k]
                for k in ("episodes", "num_timesteps", "best", "wall_s", "device")
                if k in manifest
            },
            indent=1,
        )
    )
    return 0
