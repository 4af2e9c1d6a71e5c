"""The shield's tables: shielded beside unshielded, per cell, pooled over pipeline seeds.

Reads saved grids (the folders ``mmots evaluate --out`` and ``results/shield/shield_untuned.py`` write, or the
``mmots evaluate --out`` of the same protocol), keeps of every unshielded cell exactly the episodes its shielded twin
was flown on, and writes
``OUT.md``, ``OUT.csv`` and ``OUT_cells.csv`` (every per-seed cell behind them): success (mean ± std over seeds), the pooled rates of episodes in which a
pursuer crashed (any, into a UAV, an obstacle, the wall) and the mean time to capture (over the captures
of all seeds).

    python results/shield/shield_tables.py --out results/shield/table2_shielded \\
        --unshielded runs/table2_unshielded/*_seed? --shielded runs/shield_table2/*/ \\
        --causes results/diagnostics/crash_causes.md --title "..."
"""

from __future__ import annotations

import argparse
import csv
import io
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from mmots.eval.grid import GridResult
from mmots.eval.metrics import cell_metrics
from mmots.eval.tables import policy_label
from mmots.util import atomic_write_text

RATES = ("collision_rate", "uav_collision_rate", "obstacle_collision_rate", "wall_collision_rate")


def read_rows(paths: Iterable[str | Path]) -> list[dict[str, Any]]:
    rows = []
    for p in paths:
        with open(p, newline="") as f:
            rows += list(csv.DictReader(f))
    return rows


def read_evals(
    dirs: Iterable[str | Path], only: Mapping[Key, list[int]] | None = None
) -> list[dict[str, Any]]:
    """Per-seed cell rows from saved ``GridResult`` folders, recomputed from their per-episode outcomes.

    With ``only`` (:func:`episode_seeds` of the shielded runs), a cell keeps
    just those episodes (a run with fewer episodes per cell flies the first ones of the same protocol), so
    that shielded and unshielded numbers come from the very same episodes.
    """
    rows = []
    for d in dirs:
        res = GridResult.load(d)
        p = res.grid.protocol
        for c in res.cells:
            outcomes = c.outcomes
            if only is not None:
                key = _cell_key(res, c)
                if key not in only:
                    continue
                seeds = only[key]
                outcomes = outcomes[: len(seeds)]
                if [o.seed for o in outcomes] != seeds:
                    raise ValueError(f"{d}: cell {key} was not flown on the same episodes")
            rows.append(
                {
                    "policy": res.policy,
                    "evader": p.evader,
                    "start": p.start,
                    "pipeline_seed": res.pipeline_seed,
                    "capture_distance_m": c.capture_distance_m,
                    "n_pursuers": c.n_pursuers,
                    **cell_metrics(outcomes).as_dict(),
                }
            )
    return rows


def _cell_key(res, c) -> tuple:
    """The episodes' identity of a cell: (base policy, evader, start, pipeline seed, capture distance, team)."""
    p = res.grid.protocol
    return (_base(res.policy), p.evader, p.start, res.pipeline_seed, c.capture_distance_m, c.n_pursuers)


def _base(policy: str) -> str:
    return policy.removesuffix("+shield")


Key = tuple[str, str, str, int, float, int]


def episode_seeds(dirs: Iterable[str | Path]) -> dict[Key, list[int]]:
    """``{(policy without +shield, evader, start, pipeline seed, capture distance, pursuers): episode seeds}``."""
    out = {}
    for d in dirs:
        res = GridResult.load(d)
        for c in res.cells:
            key = _cell_key(res, c)
            out[key] = [o.seed for o in c.outcomes]
    return out


def read_causes(path: str | Path) -> dict[tuple[str, str, float, int], dict[str, float]]:
    """Pooled crash-cause rates (fractions) per (policy, evader, capture distance, pursuers) from crash_causes.md."""
    out = {}
    for line in Path(path).read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 10 or not cells[2].replace(".", "").isdigit():
            continue
        key = (cells[0], cells[1], float(cells[2]), int(cells[3]))
        out[key] = {
            "collision_rate": float(cells[6]) / 100,
            "uav_collision_rate": float(cells[7]) / 100,
            "obstacle_collision_rate": float(cells[8]) / 100,
            "wall_collision_rate": float(cells[9]) / 100,
        }
    return out


def _float(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def pool(rows: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """Mean ± std of the per-seed success rates, pooled rates, capture-weighted time to capture."""
    succ = [_float(r["success_rate"]) for r in rows]
    eps = [int(r["episodes"]) for r in rows]
    n = sum(eps)
    mean = sum(succ) / len(succ)
    std = math.sqrt(sum((s - mean) ** 2 for s in succ) / (len(succ) - 1)) if len(succ) > 1 else 0.0
    wins = [int(r["successes"]) for r in rows]
    ttc = [(_float(r["mean_time_to_capture_s"]), w) for r, w in zip(rows, wins) if w]
    out = {
        "seeds": len(rows),
        "episodes": n,
        "success_mean": mean,
        "success_std": std,
        "time_to_capture_s": sum(t * w for t, w in ttc) / sum(w for _, w in ttc) if ttc else math.nan,
        "timeout_rate": sum(_float(r["timeout_rate"]) * e for r, e in zip(rows, eps)) / n,
    }
    for k in RATES:
        vals = [_float(r.get(k)) for r in rows]
        out[k] = math.nan if any(math.isnan(v) for v in vals) else sum(v * e for v, e in zip(vals, eps)) / n
    return out


def _group(
    rows: Sequence[Mapping[str, Any]],
) -> dict[tuple[str, str, str, float, int], list[Mapping[str, Any]]]:
    g: dict[tuple[str, str, str, float, int], list[Mapping[str, Any]]] = {}
    for r in rows:
        key = (r["policy"], r["evader"], r["start"], float(r["capture_distance_m"]), int(r["n_pursuers"]))
        g.setdefault(key, []).append(r)
    return g


def _pct(x: float) -> str:
    return "—" if math.isnan(x) else f"{100 * x:.1f}"


def _s(x: float) -> str:
    return "—" if math.isnan(x) else f"{x:.1f}"


def build(
    unshielded: Sequence[Mapping[str, Any]],
    shielded: Sequence[Mapping[str, Any]],
    policies: Sequence[str],
    causes: Mapping[tuple[str, str, float, int], Mapping[str, float]] | None = None,
) -> tuple[list[str], list[list[Any]]]:
    """Markdown lines of the table body and the CSV rows (one per policy x cell)."""
    gu, gs = _group(unshielded), _group(shielded)
    md, table = [], []
    for pol in policies:
        for (p, evader, start, cd, n), srows in sorted(gs.items(), key=lambda kv: kv[0][3:]):
            if p != f"{pol}+shield":
                continue
            urows = gu.get((pol, evader, start, cd, n))
            if not urows:
                continue
            u, s = pool(urows), pool(srows)
            known = causes.get((pol, evader, cd, n)) if causes is not None else None
            if known is not None and math.isnan(u["uav_collision_rate"]):
                # runs from before `collided_with`: crash_causes.md flew the same episodes again with it;
                # where every crash there was into a UAV, every crash of any subset of them is too
                if known["obstacle_collision_rate"] == 0 and known["wall_collision_rate"] == 0:
                    u.update(
                        uav_collision_rate=u["collision_rate"],
                        obstacle_collision_rate=0.0,
                        wall_collision_rate=0.0,
                    )
            spread = lambda d: f"{100 * d['success_mean']:.1f} ± {100 * d['success_std']:.1f}"  # noqa: E731
            md.append(
                "| "
                + " | ".join(
                    [
                        policy_label(pol),
                        f"{cd:g}",
                        str(n),
                        spread(u),
                        spread(s),
                        f"{100 * (s['success_mean'] - u['success_mean']):+.1f}",
                        f"{_pct(u['collision_rate'])} → {_pct(s['collision_rate'])}",
                        f"{_pct(u['uav_collision_rate'])} → {_pct(s['uav_collision_rate'])}",
                        f"{_pct(u['obstacle_collision_rate'])} → {_pct(s['obstacle_collision_rate'])}",
                        f"{_pct(u['wall_collision_rate'])} → {_pct(s['wall_collision_rate'])}",
                        f"{_pct(u['timeout_rate'])} → {_pct(s['timeout_rate'])}",
                        f"{_s(u['time_to_capture_s'])} → {_s(s['time_to_capture_s'])}",
                    ]
                )
                + " |"
            )
            line: list[Any] = [pol, evader, start, f"{cd:g}", n]
            for d in (u, s):
                line += [
                    d["seeds"],
                    d["episodes"],
                    round(100 * d["success_mean"], 2),
                    round(100 * d["success_std"], 2),
                ]
                line += [
                    round(100 * d[k], 2) if not math.isnan(d[k]) else "" for k in (*RATES, "timeout_rate")
                ]
                line.append(
                    round(d["time_to_capture_s"], 2) if not math.isnan(d["time_to_capture_s"]) else ""
                )
            table.append(line)
    return md, table


HEAD_MD = [
    "policy",
    "capture distance (m)",
    "pursuers",
    "success % unshielded",
    "success % shielded",
    "Δ success (pts)",
    "any crash %",
    "crash into UAV %",
    "into obstacle %",
    "into wall %",
    "timeout %",
    "time to capture (s)",
]


def csv_head() -> list[str]:
    stats = ["seeds", "episodes", "success_mean_pct", "success_std_pct"]
    stats += [f"{k}_pct" for k in (*RATES, "timeout_rate")] + ["time_to_capture_s"]
    return ["policy", "evader", "start", "capture_distance_m", "n_pursuers"] + [
        f"{side}_{s}" for side in ("unshielded", "shielded") for s in stats
    ]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, help="output path without suffix (writes .md and .csv)")
    ap.add_argument(
        "--unshielded", nargs="+", required=True, help="cells.csv files of the unshielded policies"
    )
    ap.add_argument(
        "--shielded", nargs="+", required=True, help="cells.csv files of the NAME+shield policies"
    )
    ap.add_argument("--policies", default="dt,sac")
    ap.add_argument("--causes", default=None, help="crash_causes.md for unshielded rows without causes")
    ap.add_argument("--title", default="Shielded beside unshielded")
    ap.add_argument("--caption", default="")
    args = ap.parse_args(argv)
    causes = read_causes(args.causes) if args.causes else None
    shielded = read_evals(args.shielded)
    unshielded = read_evals(args.unshielded, only=episode_seeds(args.shielded))
    md, table = build(unshielded, shielded, args.policies.split(","), causes)
    text = [f"### {args.title}", "", "| " + " | ".join(HEAD_MD) + " |", "|" + "---|" * len(HEAD_MD), *md]
    text += ["", args.caption, ""]
    out = Path(args.out)
    atomic_write_text(out.with_suffix(".md"), "\n".join(text))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(csv_head())
    w.writerows(table)
    atomic_write_text(out.with_suffix(".csv"), buf.getvalue())
    # every per-seed cell behind the table (shielded and the same episodes unshielded)
    per_seed = unshielded + shielded
    buf = io.StringIO()
    w2 = csv.DictWriter(buf, fieldnames=list(per_seed[0]), lineterminator="\n")
    w2.writeheader()
    w2.writerows(per_seed)
    atomic_write_text(out.parent / f"{out.name}_cells.csv", buf.getvalue())
    print("\n".join(text))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
