"""The ``mmots`` command line (also ``python -m mmots``): one subcommand per stage of the pipeline.

``mmots --help`` lists :data:`COMMANDS` and imports nothing else: a command's module
(``mmots/cli/<package>.py``, named after the package it drives) is imported only when that command runs, so
the help does not pay for torch, transformers, datasets or stable-baselines3 (``benchmarks/perf_cli.py``
measures it).

Each command's options are built by :mod:`mmots.cli.options` from the configuration dataclasses.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
from collections.abc import Sequence

#: ``command: (module, one-line help)``; the module's ``main(command, argv)`` runs it
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("mmots.cli.envs", "fly scripted pursuers against an evader; save a trajectory PNG (and a GIF)"),
    "train-sac": (
        "mmots.cli.marl",
        "stage 1: train one SAC per pursuer (MAISAC) and save best/, checkpoints, episodes.csv",
    ),
    "collect": (
        "mmots.cli.data",
        "roll policies out over seeded episodes into a datasets table (the offline dataset)",
    ),
    "dataset-info": ("mmots.cli.data", "verify a dataset directory and print its manifest summary"),
    "export-minari": (
        "mmots.cli.data",
        "write datasets as Minari datasets (minari.load_dataset reads them)",
    ),
    "train-dt": ("mmots.cli.dt", "stage 2: train MAIDT (a Decision Transformer) on an offline dataset"),
    "train-bc": ("mmots.cli.dt", "stage 2: train the behaviour-cloning baseline on an offline dataset"),
    "evaluate": ("mmots.cli.eval", "fly a policy over the Table 2 grid (capture distance x pursuers)"),
    "reproduce": (
        "mmots.cli.pipeline",
        "the whole pipeline (stage 1, dataset, stage 2, grid) -> Table 2 and figures",
    ),
    "sweep": (
        "mmots.cli.pipeline",
        "the pipeline over a cross product of profile settings -> one comparison table",
    ),
}


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser: ``mmots COMMAND [OPTIONS]`` (each command parses its own options)."""
    from mmots import __version__

    width = max(map(len, COMMANDS))
    listing = "\n".join(f"  {name:{width}}  {text}" for name, (_, text) in COMMANDS.items())
    parser = argparse.ArgumentParser(
        prog="mmots",
        description="Multi-UAV pursuit-evasion with offline RL (a reproduction of MMOTS).",
        epilog=f"commands:\n{listing}\n\n`mmots COMMAND --help` shows the options of one command.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"mmots {__version__}")
    parser.add_argument("command", nargs="?", choices=list(COMMANDS), metavar="COMMAND")
    parser.add_argument("options", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not args or args[0].startswith("-"):
        parser.parse_args(args)  # --help, --version or an error; exits
        parser.print_help()
        return 0
    ns = parser.parse_args(args[:1])
    try:
        from mmots.registry import load_plugins

        load_plugins()  # plugins register their policy kinds, behaviours, layouts before a command's parser
        module = importlib.import_module(COMMANDS[ns.command][0])
        return int(module.main(ns.command, args[1:]) or 0)
    except ValueError as exc:  # bad input: a one-line message, not a traceback
        from mmots._util import one_line

        print(f"mmots {ns.command}: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # tyro's own usage errors and --help
        return exc.code if isinstance(exc.code, int) else 0 if exc.code is None else 2
    except BrokenPipeError:  # `mmots X --help | head`: the reader left; no traceback for that
        _quiet_broken_pipe()
        return 0
    except KeyboardInterrupt:  # Ctrl-C: what finished was committed atomically and is kept
        interrupted(ns.command)
        return INTERRUPTED_EXIT
    finally:
        from mmots._fs import release_locks

        release_locks()


#: the exit status of a command stopped by Ctrl-C (128 + SIGINT, as a shell reports it)
INTERRUPTED_EXIT = 130
#: what a command stopped by Ctrl-C prints (its one line)
INTERRUPTED_LINE = "interrupted; run the same command again to resume"


def interrupted(command: str) -> None:
    """Say :data:`INTERRUPTED_LINE` once on stderr, and ignore further Ctrl-C while the process winds down
    (a second press during the shutdown of a worker pool would otherwise print a traceback)."""
    import signal

    with contextlib.suppress(ValueError, OSError):  # not the main thread
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    with contextlib.suppress(OSError, ValueError):
        print(f"mmots {command}: {INTERRUPTED_LINE}", file=sys.stderr, flush=True)


def _quiet_broken_pipe() -> None:
    """Point stdout at /dev/null so that the interpreter's final flush does not raise again."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
