"""How fast the command line answers: ``mmots --help`` (budget: under 1 s), each command's ``--help``, and
``mmots sweep`` refusing a misspelled ``--set`` field (budget: under 1 s; ``sweep_typo_s``).

    python benchmarks/perf_cli.py [--repeats 5] [--out results/perf_cli.json]

Each number is the median wall-clock of ``repeats`` fresh ``python -m mmots ... --help`` processes (interpreter
start included: that is what a user waits for). ``mmots --help`` imports only :mod:`mmots.cli`; a command's
help imports that command's module and the configuration dataclasses it is generated from (tyro, pydantic and
the stage package), not the stage's heavy libraries where the package imports them lazily. The load average is
recorded beside the numbers: on a shared machine the neighbours' load is part of any wall-clock.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

#: the help screens measured: the top level (the 1 s budget) and every command's
HELPS = [[], *[[c] for c in ("demo", "train-sac", "collect", "train-dt", "evaluate", "reproduce")]]
BUDGET_S = 1.0
#: a sweep whose --set names no field: refused (exit 2) before any stage, tyro or heavy library is loaded
TYPO = ["sweep", "--profile", "smoke", "--set", "dt.hiden_size=8,16", "--out", "perf-cli-typo-never-written"]


def help_seconds(
    args: list[str], repeats: int, *, suffix: tuple[str, ...] = ("--help",), rc: int = 0
) -> float:
    """Median wall-clock (s) of ``python -m mmots ARGS --help`` (``ARGS SUFFIX``) in a fresh process, which
    must exit with ``rc``."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "mmots", *args, *suffix], capture_output=True)
        times.append(time.perf_counter() - t0)
        if done.returncode != rc:
            raise RuntimeError(f"mmots {' '.join([*args, *suffix])}: exit {done.returncode}, expected {rc}")
    return statistics.median(times)


def run(quick: bool = False, repeats: int = 5) -> dict[str, float]:
    """``{help_s_<command>: seconds}`` (the section ``cli`` of ``benchmarks/perf.py``)."""
    n = 1 if quick else repeats
    out = {f"help_s_{'_'.join(a).replace('-', '_') or 'mmots'}": help_seconds(a, n) for a in HELPS}
    out["sweep_typo_s"] = help_seconds(TYPO, n, suffix=(), rc=2)
    return out


def report(repeats: int) -> dict:
    return {
        "results": run(repeats=repeats),
        "targets": {"help_s_mmots": BUDGET_S, "sweep_typo_s": BUDGET_S},
        "meta": {
            "command": "python benchmarks/perf_cli.py --repeats " + str(repeats),
            "statistic": f"median wall-clock of {repeats} fresh processes (s)",
            "machine": platform.platform(),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "load_average": list(os.getloadavg()),
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        },
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="fresh processes per measurement (default 5)")
    ap.add_argument("--out", default="results/perf_cli.json", help="JSON file to write")
    args = ap.parse_args(argv)
    out = report(args.repeats)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out["results"], indent=2))
    return 0 if out["results"]["help_s_mmots"] < BUDGET_S else 1


if __name__ == "__main__":
    sys.exit(main())
