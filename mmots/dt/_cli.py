"""``mmots train-dt`` and ``mmots train-bc``: stage 2 from the command line.

    mmots train-dt --dataset DS --out M [--config FILE] [--steps N] [--seed S] [--set FIELD=VALUE ...]
    mmots train-bc --dataset DS --out M ...        (the behaviour-cloning baseline; same as train-dt --bc)

``--config`` reads a JSON or TOML file of :class:`~mmots.dt.config.DTConfig` fields; ``--steps``, ``--seed``
and ``--set`` override it. ``--list-fields`` prints every field with its help.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from mmots.dt.config import DTConfig


def _parse_value(text: str) -> Any:
    """``--set`` values are JSON (``3``, ``0.1``, ``true``, ``null``); anything else is a plain string."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def config_from_args(args: argparse.Namespace) -> DTConfig:
    """The :class:`DTConfig` that the parsed command line asks for."""
    config = DTConfig.from_file(args.config) if args.config else DTConfig()
    changes: dict[str, Any] = {}
    for item in args.set or ():
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--set: expected FIELD=VALUE, got {item!r}")
        changes[key.strip()] = _parse_value(value)
    if args.steps is not None:
        changes["max_steps"] = args.steps
    if args.seed is not None:
        changes["seed"] = args.seed
    if args.bc:
        changes["return_conditioned"] = False
    values = {**config.to_dict(), **changes}
    return DTConfig.from_dict(values)


def _run(args: argparse.Namespace) -> int:
    if args.list_fields:
        for name, text in DTConfig.help().items():
            print(f"{name:20s} {text}")
        return 0
    if not args.dataset or not args.out:
        raise ValueError("train-dt: --dataset and --out are required")
    config = config_from_args(args)
    if args.threads < 1:
        raise ValueError(f"--threads: expected an integer >= 1, got {args.threads}")
    from mmots._util import torch_threads
    from mmots.dt.train import train_dt

    # one thread: measured ~10x faster than torch's default on the shared 2-core machine (see mmots.dt.config)
    with torch_threads(args.threads):
        result = train_dt(args.dataset, args.out, config, progress=not args.quiet)
    kind = "MAIDT" if config.return_conditioned else "BC"
    print(
        f"{kind}: {result.steps} steps in {result.wall_s:.1f} s ({result.steps_per_s:.2f} steps/s); "
        f"train loss {result.train_loss:.4f}, eval_loss {result.eval_loss:.4f} -> {result.path}"
    )
    return 0


def _add(subparsers, name: str, bc: bool) -> None:
    what = "the behaviour-cloning baseline" if bc else "MAIDT (a Decision Transformer)"
    p = subparsers.add_parser(
        name,
        help=f"stage 2: train {what} on an offline dataset",
        description=f"Train {what} on an mmots dataset directory with a Hugging Face Trainer.",
    )
    p.add_argument("--dataset", metavar="DS", help="dataset directory written by mmots collection")
    p.add_argument("--out", metavar="M", help="model directory to write (replaced atomically)")
    p.add_argument("--config", metavar="FILE", help="JSON or TOML file of DTConfig fields")
    p.add_argument("--steps", type=int, help="gradient steps (DTConfig.max_steps)")
    p.add_argument("--seed", type=int, help="seed (DTConfig.seed)")
    p.add_argument(
        "--set", action="append", metavar="FIELD=VALUE", help="override one DTConfig field (repeatable)"
    )
    p.add_argument("--bc", action="store_true", default=bc, help="train the behaviour-cloning baseline")
    p.add_argument(
        "--threads", type=int, default=1, help="torch intra-op threads (default 1, measured fastest)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--list-fields", action="store_true", help="print the DTConfig fields and exit")
    p.set_defaults(func=_run)


def register(subparsers) -> None:
    """Add ``train-dt`` and ``train-bc`` to the ``mmots`` command line."""
    _add(subparsers, "train-dt", bc=False)
    _add(subparsers, "train-bc", bc=True)
