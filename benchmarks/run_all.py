"""Reproduce the paper's Table 2 and figures: ``mmots reproduce``, then (quick profile) the committed models.

    python benchmarks/run_all.py --profile smoke|quick|full --out DIR [--quiet] [... mmots reproduce options]
    python benchmarks/run_all.py --profile quick --out DIR --no-committed   # the pipeline alone

Every stage is cached under ``DIR/stages``; run the same command again to resume an interrupted run.

The quick profile is a plumbing check: its own models train for minutes and its table says that every stage
ran, not how well the method flies. So after it, this script flies the shipped ``default`` flight of pipeline
seed 0 (the committed team MAIDT ``results/models/maidt-team-seed0``, one model per team size, behind the
radar safety filter: :mod:`mmots.eval.default_flight`) on the paper's full Table 2 protocol (9 cells x 100
seeded episodes of up to 3000 steps, the ``avoid`` evader; what ``mmots evaluate --workers 2`` prints: success
and losses), so the run ends with a true result beside the plumbing check. ``--no-committed`` leaves it out;
other profiles never fly it.
"""

import sys
from pathlib import Path

from mmots.cli import main

ROOT = Path(__file__).resolve().parents[1]
#: the committed team MAIDT the default flight wraps (results/models/index.json lists every committed model)
COMMITTED = ROOT / "results" / "models" / "maidt-team-seed0"


def _profile(argv: list[str]) -> str | None:
    for i, arg in enumerate(argv):
        if arg == "--profile" and i + 1 < len(argv):
            return argv[i + 1]
        if arg.startswith("--profile="):
            return arg.split("=", 1)[1]
    return None


def run(argv: list[str]) -> int:
    committed = "--no-committed" not in argv
    argv = [a for a in argv if a != "--no-committed"]
    rc = main(["reproduce", *argv])
    if rc != 0 or not committed or _profile(argv) != "quick" or {"-h", "--help"} & set(argv):
        return rc
    if not (COMMITTED / "team.json").is_file():
        print(f"run_all: {COMMITTED} is not here; the committed models' flight is left out", file=sys.stderr)
        return rc
    print(
        "\nrun_all: the quick table above checks the plumbing. The shipped default flight of pipeline seed 0 "
        f"(the committed team MAIDT {COMMITTED.name} behind the radar safety filter) on the paper's protocol "
        "(9 cells x 100 episodes of up to 3000 steps, avoid evader):",
        flush=True,
    )
    quiet = ["--quiet"] if "--quiet" in argv else []
    return main(["evaluate", "--policy", "default", "--seed", "0", "--workers", "2", *quiet])


if __name__ == "__main__":  # the guard matters: evaluation workers are spawned processes
    sys.exit(run(sys.argv[1:]))
