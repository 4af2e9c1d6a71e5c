"""The sim-to-sim table: each policy's Table 2 cells on the 2-D arena beside the 3-D backend, without and with wind.

    python results/sim_to_sim/make_table.py --runs DIR [--out results/sim_to_sim]

``DIR/<condition>/<policy>-seed<s>/`` are the ``mmots evaluate --out`` outputs of ``run.sh`` (conditions ``2d``,
``mujoco``, ``wind``; the same protocol: protocol seed = pipeline seed, ``run.sh``'s episodes per cell (100 by
default), Fig. 6 starts, the avoid evader). From each finished run's ``outcomes.jsonl`` it writes ``OUT/cells/<condition>/<policy>-seed<s>.csv``
(per cell: episodes, successes, clean captures, pursuers lost by cause, capture steps, and the cell's wall-clock
seconds from ``cells.json``), then ``OUT/table.csv`` (one row per policy x condition x cell, pooled over the seeds
found) and ``OUT/table.md`` (then the nine cells pooled, and what a grid cost per condition). A run still missing
(unfinished) is left out and the seeds of every column are named in the table.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import statistics
from collections import defaultdict
from pathlib import Path
from typing import Any

POLICIES = {
    "default": "the shipped flight (default:{s})",
    "dt-team": "MAIDT (team:results/models/maidt-team-seed{s})",
    "sac": "SAC experts (sac:results/models/sac-experts-seed{s}/best)",
    "scripted": "scripted pursuer",
}
CONDITIONS = {"2d": "2-D arena", "mujoco": "3-D, no wind", "wind": "3-D, wind 3 m/s + 1 m/s gusts"}
CELLS = [(cd, n) for cd in (6.0, 7.0, 8.0) for n in (2, 3, 4)]
CAUSES = ("uav", "obstacle", "wall")
FIELDS = [
    "episodes",
    "successes",
    "clean_captures",
    *(f"lost_{c}" for c in CAUSES),
    "capture_steps",
    "dt_s",
    "seconds",
]


def run_seconds(run: Path) -> dict[tuple[float, int], float]:
    """Per cell of one run: the wall-clock seconds its evaluation took (``cells.json``)."""
    rows = json.loads((run / "cells.json").read_text())["rows"]
    return {(float(r["capture_distance_m"]), int(r["n_pursuers"])): float(r["seconds"]) for r in rows}


def run_cells(outcomes: Path) -> dict[tuple[float, int], dict[str, float]]:
    """Per cell of one run: counts over its episodes (see the module docstring)."""
    out: dict[tuple[float, int], dict[str, float]] = {}
    for line in outcomes.read_text().splitlines():
        if not line:
            continue
        d = json.loads(line)
        o, key = d["outcome"], (float(d["cell"][0]), int(d["cell"][1]))
        c = out.setdefault(key, dict.fromkeys(FIELDS, 0.0))
        c["episodes"] += 1
        c["successes"] += bool(o["success"])
        c["clean_captures"] += bool(o["success"]) and o["pursuers_crashed"] == 0
        for cause in CAUSES:
            c[f"lost_{cause}"] += (o.get("crash_causes") or {}).get(cause, 0)
        c["capture_steps"] += o["steps"] if o["success"] else 0
        c["dt_s"] = o["dt_s"]
    return out


def pooled(per_seed: list[dict[str, float]]) -> dict[str, float]:
    """Success and clean-capture rates (mean and std over seeds), pursuers lost per episode by cause, mean time
    to capture (s) over the captures, pooled over the seeds' episodes."""
    n = sum(c["episodes"] for c in per_seed)
    rates = [c["successes"] / c["episodes"] for c in per_seed]
    mean = sum(rates) / len(rates)
    caps = sum(c["successes"] for c in per_seed)
    out = {
        "seeds": len(per_seed),
        "episodes": n,
        "success_mean": mean,
        "success_std": (sum((r - mean) ** 2 for r in rates) / len(rates)) ** 0.5,
        "clean_capture_rate": sum(c["clean_captures"] for c in per_seed) / n,
        "time_to_capture_s": sum(c["capture_steps"] * c["dt_s"] for c in per_seed) / caps
        if caps
        else math.nan,
    }
    for cause in CAUSES:
        out[f"lost_{cause}_per_episode"] = sum(c[f"lost_{cause}"] for c in per_seed) / n
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=Path, required=True)
    ap.add_argument("--out", type=Path, default=Path("results/sim_to_sim"))
    args = ap.parse_args(argv)

    cells: dict[tuple[str, str], dict[tuple[float, int], list[dict[str, float]]]] = defaultdict(
        lambda: defaultdict(list)
    )
    seeds: dict[tuple[str, str], list[int]] = defaultdict(list)
    for cond in CONDITIONS:
        for pol in POLICIES:
            for s in (0, 1, 2):
                run = args.runs / cond / f"{pol}-seed{s}"
                if not (run / "cells.json").is_file():
                    continue  # not finished
                per_cell = run_cells(run / "outcomes.jsonl")
                for key, sec in run_seconds(run).items():
                    per_cell[key]["seconds"] = sec
                dst = args.out / "cells" / cond / f"{pol}-seed{s}.csv"
                dst.parent.mkdir(parents=True, exist_ok=True)
                with open(dst, "w", newline="") as f:
                    w = csv.writer(f, lineterminator="\n")
                    w.writerow(["capture_distance_m", "n_pursuers", *FIELDS])
                    for (cd, n), c in sorted(per_cell.items()):
                        w.writerow([cd, n, *(c[k] for k in FIELDS)])
                seeds[(cond, pol)].append(s)
                for key, c in per_cell.items():
                    cells[(cond, pol)][key].append(c)

    table: list[dict[str, Any]] = []
    for pol in POLICIES:
        for cond in CONDITIONS:
            for cd, n in CELLS:
                per_seed = cells.get((cond, pol), {}).get((cd, n))
                if per_seed:
                    table.append(
                        {
                            "policy": pol,
                            "condition": cond,
                            "capture_distance_m": cd,
                            "n_pursuers": n,
                            **pooled(per_seed),
                        }
                    )
    with open(args.out / "table.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(table[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(table)

    per_run = {int(c["episodes"]) for by_cell in cells.values() for runs in by_cell.values() for c in runs}
    episodes = "/".join(str(e) for e in sorted(per_run))
    md = [
        "# Sim-to-sim: Table 2's grid on the 2-D arena and on 6-DoF quadrotors in MuJoCo",
        "",
        "Each entry: success % (mean ± std over the pipeline seeds) · clean capture % (captured with every pursuer "
        "intact, pooled) · pursuers lost per episode to a teammate / an obstacle / a wall · mean time to capture (s); "
        "the ± is left out where a column has one seed. "
        f"Protocol seed = pipeline seed, {episodes} episodes per cell and seed (the protocol's first {episodes} of "
        "each cell), Fig. 6 starts with 5 m jitter, `avoid` evader, 3000-step limit; the same seeded episodes in "
        "every column.",
        "",
    ]
    for pol, title in POLICIES.items():
        conds = [c for c in CONDITIONS if cells.get((c, pol))]
        md += [f"## {title}", ""]
        if not conds:
            md += [f"Not flown yet: its runs go to `DIR/<condition>/{pol}-seed<s>/` (see README.md).", ""]
            continue
        md.append("seeds: " + "; ".join(f"{CONDITIONS[c]} {sorted(seeds[(c, pol)])}" for c in conds))
        md.append("")
        md.append("| cell | " + " | ".join(CONDITIONS[c] for c in conds) + " |")
        md.append("|---|" + "---|" * len(conds))
        for cd, n in CELLS:
            cols = []
            for c in conds:
                per_seed = cells[(c, pol)].get((cd, n))
                if not per_seed:
                    cols.append("")
                    continue
                s = pooled(per_seed)
                pm = f" ± {100 * s['success_std']:.1f}" if s["seeds"] > 1 else ""
                cols.append(
                    f"{100 * s['success_mean']:.1f}{pm} · {100 * s['clean_capture_rate']:.0f} · "
                    f"{s['lost_uav_per_episode']:.2f}/{s['lost_obstacle_per_episode']:.2f}/{s['lost_wall_per_episode']:.2f} · "
                    f"{s['time_to_capture_s']:.1f}"
                )
            md.append(f"| {cd:g} m × {n} | " + " | ".join(cols) + " |")
        md.append("")
    md += [
        "## All nine cells together",
        "",
        "Per policy and condition, the nine cells' episodes pooled (every seed found): success %, clean capture %, "
        "pursuers lost per episode to a teammate / an obstacle / a wall, mean time to capture (s).",
        "",
        "| policy | " + " | ".join(CONDITIONS.values()) + " |",
        "|---|" + "---|" * len(CONDITIONS),
    ]
    for pol in POLICIES:
        cols = []
        for c in CONDITIONS:
            runs = [r for per_seed in cells.get((c, pol), {}).values() for r in per_seed]
            if not runs:
                cols.append("")
                continue
            n = sum(r["episodes"] for r in runs)
            caps = sum(r["successes"] for r in runs)
            lost = "/".join(f"{sum(r[f'lost_{k}'] for r in runs) / n:.2f}" for k in CAUSES)
            ttc = sum(r["capture_steps"] * r["dt_s"] for r in runs) / caps if caps else math.nan
            cols.append(
                f"{100 * caps / n:.1f} · {100 * sum(r['clean_captures'] for r in runs) / n:.1f} · {lost} · {ttc:.1f}"
            )
        md.append(f"| {pol} | " + " | ".join(cols) + " |")
    md += [
        "",
        "## What a grid cost",
        "",
        "Wall-clock seconds of one run (9 cells, one pipeline seed; median over the finished runs, from the "
        "`seconds` column of `cells/`), serial, on the machine and under the load the runs had.",
        "",
        "| policy | " + " | ".join(CONDITIONS.values()) + " |",
        "|---|" + "---|" * len(CONDITIONS),
    ]
    for pol in POLICIES:
        cols = []
        for c in CONDITIONS:
            by_cell = cells.get((c, pol), {})
            n_runs = len(seeds.get((c, pol), []))
            if not n_runs:
                cols.append("")
                continue
            mid = statistics.median(sum(by_cell[k][r]["seconds"] for k in by_cell) for r in range(n_runs))
            cols.append(f"{mid:.0f} ({n_runs} run{'s' if n_runs > 1 else ''})")
        md.append(f"| {pol} | " + " | ".join(cols) + " |")
    md.append("")
    (args.out / "table.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
