"""The ``mmots`` command line (also ``python -m mmots``): one subcommand per stage of the pipeline.

Each stage package registers its own subcommands in its ``_cli.py`` (``register(subparsers)``); this
module only assembles them, so ``mmots --help`` lists everything that is installed.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

#: the packages whose ``_cli`` modules add subcommands, in the order of the pipeline
COMMAND_MODULES = ("mmots.envs", "mmots.marl", "mmots.data", "mmots.dt", "mmots.eval")


def build_parser() -> argparse.ArgumentParser:
    from mmots import __version__

    parser = argparse.ArgumentParser(
        prog="mmots",
        description="Multi-UAV pursuit-evasion with offline RL (a reproduction of MMOTS).",
    )
    parser.add_argument("--version", action="version", version=f"mmots {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"{name}._cli")
        except ModuleNotFoundError as exc:  # a stage package that is not written yet must not break the rest
            if exc.name != f"{name}._cli":
                raise
            continue
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    from mmots.registry import load_plugins

    load_plugins()  # plugins register their policy kinds, behaviours, layouts before the parser is built
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:  # bad input: a one-line message, not a traceback
        print(f"mmots {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
