"""``mmots train-dt`` and ``mmots train-bc``: stage 2 from the command line.

    mmots train-dt --dataset DS --out M [--overwrite] [--config FILE] [--max-steps N] [--seed S] [--hidden-size 128 ...]
    mmots train-bc --dataset DS --out M ...        (the behaviour-cloning baseline: return_conditioned off)

The options after ``--dataset``, ``--out``, ``--overwrite``, ``--config``, ``--threads`` and ``--quiet`` are the fields of
:class:`~mmots.dt.config.DTConfig`; ``--config`` (a JSON or TOML file of them) gives their defaults.
``--steps`` is accepted for ``--max-steps``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import tyro

from mmots.cli.options import Device, option_given, parse, pre_parse, use_device
from mmots.dt.config import DTConfig


@dataclass(frozen=True)
class TrainDTArgs:
    """Train a Decision Transformer (or, with train-bc, behaviour cloning) on an mmots dataset directory."""

    dataset: Annotated[str, tyro.conf.arg(metavar="DS")]
    """dataset directory written by mmots collection"""
    out: Annotated[str, tyro.conf.arg(metavar="M")]
    """model directory to write (replaced atomically): missing or empty, or with --overwrite a model mmots
    wrote that holds nothing else"""
    overwrite: bool = False
    """replace the model already in --out (refused if it holds files mmots did not write)"""
    config: Annotated[str | None, tyro.conf.arg(metavar="FILE")] = None
    """JSON or TOML file of DTConfig fields (the defaults of the options below)"""
    threads: Annotated[int, tyro.conf.arg(metavar="N")] = 1
    """torch intra-op threads (1: the fastest for these small models, results/sizing.md)"""
    quiet: bool = False
    """no progress bar"""
    device: Device = "auto"
    """torch device of the training: cpu, cuda, or auto (cuda when torch sees a GPU; a GPU run is not
    bit-identical to a CPU one)"""
    dt: Annotated[DTConfig, tyro.conf.OmitArgPrefixes] = DTConfig()
    """the training run"""


def config_from_args(command: str, argv: list[str]) -> TrainDTArgs:
    """The parsed ``train-dt``/``train-bc`` command line: ``--config FILE``, then the options over it."""
    pre = pre_parse(argv, "--config")
    dt = DTConfig.from_file(pre.config) if pre.config else DTConfig()
    if command == "train-bc":
        dt = dt.replace(return_conditioned=False)
    default = TrainDTArgs(dataset=tyro.MISSING, out=tyro.MISSING, dt=dt)  # type: ignore[arg-type]
    return parse(TrainDTArgs, command, argv, default=default, aliases={"--steps": "--max-steps"})


def main(command: str, argv: list[str]) -> int:
    args = config_from_args(command, argv)
    if args.threads < 1:
        raise ValueError(f"--threads: expected an integer >= 1, got {args.threads}")
    device = use_device(command, args.device, given=option_given(argv, "--device"))
    from mmots._util import torch_threads
    from mmots.dt.train import train_dt

    # one thread by default: faster than torch's default for these small models (results/sizing.md)
    with torch_threads(args.threads):
        result = train_dt(
            args.dataset, args.out, args.dt, progress=not args.quiet, device=device, overwrite=args.overwrite
        )
    kind = "MAIDT" if args.dt.return_conditioned else "BC"
    print(
        f"{kind}: {result.steps} steps in {result.wall_s:.1f} s ({result.steps_per_s:.2f} steps/s); "
        f"train loss {result.train_loss:.4f}, eval_loss {result.eval_loss:.4f} -> {result.path}"
    )
    return 0
