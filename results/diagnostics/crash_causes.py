"""What the crashed pursuers hit: a Markdown table from ``mmots evaluate`` runs (one directory per run).

    python results/diagnostics/crash_causes.py --evals runs/diag/dt_seed0 runs/diag/dt_seed1 ... --out crash_causes.md
    python results/diagnostics/crash_causes.py --evals runs/full/stages/eval-*       # the grids of a reproduce run

The outcomes are read from those directories, never from ``results/`` (which keeps no outcomes):
``results/diagnostics/run.sh`` evaluates the published models afresh and then calls this script.

For every policy x evader x capture distance x team size, pooled over the runs given (e.g. the pipeline
seeds): the success rate, the share of episodes in which some pursuer crashed, and the share in which some
pursuer crashed into another UAV (its teammate: pursuer-evader closeness is a capture, never a collision),
into an obstacle, into the site wall. Causes come from the environment's ``collided_with`` info; grids
evaluated before it existed show "—".
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import defaultdict
from pathlib import Path

from mmots.eval.grid import GridResult
from mmots.eval.metrics import CRASH_CAUSES, cell_metrics
from mmots.util import atomic_write_text


def crash_table(results: list[GridResult]) -> str:
    """The Markdown table of the pooled crash causes of ``results``."""
    pooled: dict[tuple, list] = defaultdict(list)
    for res in results:
        for cell in res.cells:
            key = (res.policy, res.grid.protocol.evader, cell.capture_distance_m, cell.n_pursuers)
            pooled[key].extend(cell.outcomes)
    head = ["policy", "evader", "capture distance (m)", "pursuers", "episodes", "success %", "any crash %"]
    head += [f"crash into {kind} %" for kind in CRASH_CAUSES]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (policy, evader, cd, n), outs in sorted(pooled.items()):
        m = cell_metrics(outs)  # the metrics of the pooled episodes: one definition of every rate
        rates = [m.success_rate, m.collision_rate] + [
            getattr(m, f"{kind}_collision_rate") for kind in CRASH_CAUSES
        ]
        row = [policy, evader, f"{cd:g}", str(n), str(m.episodes)]
        row += ["—" if math.isnan(r) else f"{100 * r:.1f}" for r in rates]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--evals", nargs="+", required=True, help="output directories of `mmots evaluate`")
    p.add_argument("--out", default=None, help="Markdown file to write (default: print)")
    args = p.parse_args(argv)
    missing = [d for d in args.evals if not (Path(d) / "cells.json").is_file()]
    if missing:
        print(f"crash_causes: evals: no cells.json in {', '.join(missing)}", file=sys.stderr)
        return 2
    text = crash_table([GridResult.load(d) for d in args.evals])
    if args.out:
        atomic_write_text(args.out, text)
    else:
        print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
