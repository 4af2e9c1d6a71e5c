"""The cluttered rows of a run's Table 2, one Markdown table with what goes wrong.

``mmots reproduce ... --extra-layouts cluttered cluttered_random`` adds Table 2 rows on those layouts (a
``layout`` column; ``table2.md`` shows their success rate like every other row). This script reads the run's
per-seed cells of those rows (``layouts.csv``) and writes, for every policy and cluttered cell, the success
rate with the share of episodes in which a pursuer flew into an obstacle, into a teammate, into the wall, and
the time to capture, pooled over the pipeline seeds (mean success over seeds as in Table 2):

    python results/clutter/table2_clutter.py --run runs/full --out results/clutter/table2_cluttered.md
"""

from __future__ import annotations

import argparse
import csv
import io
import math
from pathlib import Path

from mmots.eval.tables import policy_label
from mmots.util import atomic_write_text

#: per policy: (CSV column suffix, what the table calls it)
PARTS = (
    ("mean_pct", "success %"),
    ("obstacle_collision_rate_pct", "into an obstacle %"),
    ("uav_collision_rate_pct", "into a teammate %"),
    ("wall_collision_rate_pct", "into the wall %"),
    ("time_to_capture_s", "time to capture (s)"),
)


def _num(text: str) -> float:
    return float(text) if text not in ("", None) else math.nan


def _typed(row: dict[str, str]) -> dict[str, object]:
    out: dict[str, object] = dict(row)
    for k, v in row.items():
        if k not in ("layout", "policy", "evader", "start"):
            out[k] = int(v) if k in ("episodes", "successes", "n_pursuers", "pipeline_seed") else _num(v)
    return out


def clutter_markdown(run: Path) -> str:
    """The Markdown table of the cluttered rows of the ``reproduce`` output ``run`` (its ``layouts.csv``: the
    per-seed cells, pooled here exactly as Table 2 pools them)."""
    from mmots.eval.tables import table2_csv

    source = run / "layouts.csv"
    if not source.is_file():
        raise SystemExit(f"{source}: missing (run reproduce with --extra-layouts)")
    with source.open(newline="") as f:
        cells = [_typed(r) for r in csv.DictReader(f)]
    rows = list(csv.DictReader(io.StringIO(table2_csv(cells))))
    policies = [
        c[: -len("_mean_pct")]
        for c in rows[0]
        if c.endswith("_mean_pct") and c != "paper_mean_pct" and not c.endswith("_clean_capture_mean_pct")
    ]
    policies = [p for p in policies if any(r[f"{p}_mean_pct"] for r in rows)]
    seeds = sorted({r[f"{p}_seeds"] for r in rows for p in policies if r[f"{p}_seeds"]})
    episodes = sorted({r[f"{p}_episodes"] for r in rows for p in policies if r[f"{p}_episodes"]})
    lines = [
        "Cluttered rows of Table 2 (`avoid` evader, Fig. 6 starts with 5 m jitter, protocol seed 1800 + pipeline "
        f"seed; pooled episodes per cell: {'/'.join(episodes)} over {'/'.join(seeds)} pipeline seeds). Each "
        "cell: success % (episodes in which a pursuer flew into an obstacle % / into a teammate % / into the "
        "wall %; mean time to capture, s).",
        "",
        "| layout | policy | " + " | ".join(f"{d} m / {n}" for n in (2, 3, 4) for d in (6, 7, 8)) + " |",
        "|---|---|" + "---|" * 9,
    ]
    for layout in dict.fromkeys(r["layout"] for r in rows):
        for p in policies:
            cells = []
            for n in ("2", "3", "4"):
                for d in ("6", "7", "8"):
                    hit = [
                        r
                        for r in rows
                        if r["layout"] == layout and r["n_pursuers"] == n and r["capture_distance_m"] == d
                    ]
                    if not hit or not hit[0][f"{p}_mean_pct"]:
                        cells.append("—")
                        continue
                    v = {k: _num(hit[0][f"{p}_{k}"]) for k, _ in PARTS}
                    ttc = "—" if math.isnan(v["time_to_capture_s"]) else f"{v['time_to_capture_s']:.0f} s"
                    cells.append(
                        f"{v['mean_pct']:.1f} ({v['obstacle_collision_rate_pct']:.0f} / "
                        f"{v['uav_collision_rate_pct']:.0f} / {v['wall_collision_rate_pct']:.0f}; {ttc})"
                    )
            lines.append(f"| {layout} | {policy_label(p)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", required=True, help="a reproduce output directory (its table2.csv)")
    ap.add_argument("--out", required=True, help="the Markdown file to write")
    a = ap.parse_args(argv)
    text = clutter_markdown(Path(a.run))
    atomic_write_text(Path(a.out), text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
