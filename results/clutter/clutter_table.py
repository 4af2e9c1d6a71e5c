"""Pursuit through clutter: every committed policy on layouts with obstacles between the starts and the evader.

Rows: the shipped ``cluttered`` layout (one layout for every episode) and ``cluttered_random`` (a new seeded
layout per episode, drawn from the episode's seed), both with the Table 2 protocol otherwise (Fig. 6
starts, 5 m jitter, the ``avoid`` evader). The protocol seed is ``CLUTTER_SEED + pipeline seed``; before
anything is flown, :func:`check_disjoint` asserts that no episode (hence no start state and no layout) is
one that training, collection, model selection or another table used.

Each ``NAME=SPEC`` policy (``{s}`` in SPEC is the pipeline seed) is flown for every pipeline seed and
layout into ``OUT/<layout>/<NAME>-seed<s>/`` (a ``GridResult``: ``cells.json``, ``cells.csv``,
``outcomes.jsonl``; an interrupted run resumes cell by cell), and the summary goes to ``--table``
(``.csv`` and ``.md``): success (mean ± std over seeds), the pooled % of episodes in which a pursuer crashed
into an obstacle, a teammate, the wall, the timeouts and the mean time to capture.

    python results/clutter/clutter_table.py --out runs/clutter --table results/clutter/clutter_table \\
        --seeds 0,1,2 --episodes 50 --capture-distance 8 --max-steps 600 \\
        --policy MAIDT=dt:results/models/maidt-seed{s} --policy scripted=scripted \\
        --policy "scripted, detours=scripted-detour"
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from mmots.envs.layouts_clutter import CLUTTER_PROTOCOL_SEED
from mmots.eval.grid import Grid, GridResult, evaluate_grid
from mmots.eval.metrics import cell_metrics, mean_std
from mmots.eval.protocol import Protocol
from mmots.util import atomic_write_text

#: protocol seed of pipeline seed s on the cluttered rows: CLUTTER_SEED + s (as ``reproduce``'s extra_layouts)
CLUTTER_SEED = CLUTTER_PROTOCOL_SEED
#: the rows: layout names of mmots.registry.OBSTACLE_LAYOUTS
LAYOUTS = ("cluttered", "cluttered_random")
#: protocol seeds other tables and model selection use (Table 2 and its extra rows: the pipeline seeds 0-2;
#: the per-team-size model selection: 100; development of the shield: 500; the shield's untuned table:
#: 1000-1002)
RESERVED_PROTOCOL_SEEDS = (0, 1, 2, 100, 500, 1000, 1001, 1002)


def clutter_protocol(layout: str, pipeline_seed: int, episodes: int = 100, max_steps: int = 3000) -> Protocol:
    """The cluttered row ``layout`` of pipeline seed ``pipeline_seed``."""
    return Protocol(
        episodes=episodes,
        seed=CLUTTER_SEED + pipeline_seed,
        start="fig6",
        start_jitter_m=5.0,
        evader="avoid",
        max_steps=max_steps,
        arena={"obstacles": layout},
    )


def used_episode_seeds(results: Path, reserved_episodes: int = 100) -> set[int]:
    """Every environment seed something else used: stage-1 training episodes (``episodes.csv`` of each
    committed ``sac-experts-seed*``), collection episodes (each dataset manifest's ``episode_seeds``) and
    the episodes of the reserved protocols (their first ``reserved_episodes``)."""
    used: set[int] = set()
    for path in sorted(results.glob("models/sac-experts-seed*/episodes.csv")):
        with path.open(newline="") as f:
            used |= {int(r["seed"]) for r in csv.DictReader(f)}
    for path in sorted(results.glob("datasets/seed*/manifest.json")):
        used |= {int(s) for s in json.loads(path.read_text())["config"]["episode_seeds"]}
    for seed in RESERVED_PROTOCOL_SEEDS:
        used |= set(Protocol(episodes=reserved_episodes, seed=seed).episode_seeds())
    return used


def check_disjoint(protocols: Iterable[Protocol], used: set[int]) -> None:
    """Raise ``AssertionError`` if a protocol seed is reserved or an episode seed was used elsewhere."""
    for p in protocols:
        assert p.seed not in RESERVED_PROTOCOL_SEEDS, f"protocol seed {p.seed} is used by another table"
        shared = sorted(set(p.episode_seeds()) & used)
        assert not shared, (
            f"protocol seed {p.seed}: episode seeds {shared[:5]} were used for training or selection"
        )


def summary_rows(results: Sequence[tuple[str, str, GridResult]]) -> list[dict[str, Any]]:
    """One row per layout x policy x cell, pooled over the pipeline seeds (rates in %)."""
    groups: dict[tuple[str, str, float, int], list[Any]] = {}
    for layout, name, res in results:
        for c in res.cells:
            groups.setdefault((layout, name, c.capture_distance_m, c.n_pursuers), []).append(c)
    rows = []
    for (layout, name, cd, n), cells in groups.items():
        outcomes = [o for c in cells for o in c.outcomes]
        pooled = cell_metrics(outcomes)
        mean, std = mean_std([c.metrics.success_rate for c in cells])
        rows.append(
            {
                "layout": layout,
                "policy": name,
                "capture_distance_m": cd,
                "n_pursuers": n,
                "seeds": len(cells),
                "episodes": pooled.episodes,
                "success_mean_pct": round(100 * mean, 1),
                "success_std_pct": round(100 * std, 1),
                "obstacle_collision_pct": round(100 * pooled.obstacle_collision_rate, 1),
                "teammate_collision_pct": round(100 * pooled.uav_collision_rate, 1),
                "wall_collision_pct": round(100 * pooled.wall_collision_rate, 1),
                "any_collision_pct": round(100 * pooled.collision_rate, 1),
                "timeout_pct": round(100 * pooled.timeout_rate, 1),
                "time_to_capture_s": (
                    ""
                    if math.isnan(pooled.mean_time_to_capture_s)
                    else round(pooled.mean_time_to_capture_s, 1)
                ),
            }
        )
    return rows


def write_table(rows: Sequence[dict[str, Any]], out: Path, title: str, caption: str) -> None:
    """``out.csv`` (every column) and ``out.md`` (one line per layout x policy x cell)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(out.with_suffix(".csv"), buf.getvalue())
    head = [
        "layout",
        "policy",
        "capture distance (m)",
        "pursuers",
        "seeds",
        "success %",
        "into obstacle %",
        "into teammate %",
        "into wall %",
        "timeout %",
        "time to capture (s)",
    ]
    lines = [f"### {title}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        spread = f" ± {r['success_std_pct']:.1f}" if r["seeds"] > 1 else ""
        cells = [
            r["layout"],
            r["policy"],
            f"{r['capture_distance_m']:g}",
            str(r["n_pursuers"]),
            str(r["seeds"]),
            f"{r['success_mean_pct']:.1f}{spread}",
            f"{r['obstacle_collision_pct']:.1f}",
            f"{r['teammate_collision_pct']:.1f}",
            f"{r['wall_collision_pct']:.1f}",
            f"{r['timeout_pct']:.1f}",
            str(r["time_to_capture_s"] if r["time_to_capture_s"] != "" else "—"),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", caption, ""]
    atomic_write_text(out.with_suffix(".md"), "\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--policy", action="append", required=True, help="NAME=SPEC, {s} = pipeline seed (repeatable)"
    )
    ap.add_argument("--out", required=True, help="folder of the per-seed grids (runs/..., resumable)")
    ap.add_argument("--table", help="write the summary to TABLE.csv and TABLE.md")
    ap.add_argument("--seeds", default="0,1,2", help="pipeline seeds (default 0,1,2)")
    ap.add_argument("--layouts", default=",".join(LAYOUTS))
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--capture-distance", default="6,7,8")
    ap.add_argument("--pursuers", default="2,3,4")
    ap.add_argument("--max-steps", type=int, default=3000, help="step limit of an episode (default 3000)")
    ap.add_argument("--results", default="results", help="the committed results (for the seed check)")
    ap.add_argument("--caption", default="", help="the table's caption")
    ap.add_argument("--only-table", action="store_true", help="fly nothing; summarise the grids in OUT")
    args = ap.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    layouts = args.layouts.split(",")
    cds = tuple(float(v) for v in args.capture_distance.split(","))
    ns = tuple(int(v) for v in args.pursuers.split(","))
    protocols = {
        (lay, s): clutter_protocol(lay, s, args.episodes, args.max_steps) for lay in layouts for s in seeds
    }
    check_disjoint(protocols.values(), used_episode_seeds(Path(args.results)))
    out = Path(args.out)
    results: list[tuple[str, str, GridResult]] = []
    for item in args.policy:
        name, _, spec = item.partition("=")
        if not spec:
            raise ValueError(f"--policy: expected NAME=SPEC, got {item!r}")
        for lay in layouts:
            for s in seeds:
                where = out / lay / f"{name}-seed{s}"
                if args.only_table:
                    if (where / "cells.json").is_file():
                        results.append((lay, name, GridResult.load(where)))
                    continue
                res = evaluate_grid(
                    spec.format(s=s),
                    Grid(cds, ns, protocols[(lay, s)]),
                    name=name,
                    pipeline_seed=s,
                    progress=False,
                    sample_cells=(),
                    checkpoint_dir=where / "cells",
                )
                res.save(where)
                results.append((lay, name, res))
                rows = res.rows()
                print(
                    json.dumps(
                        {
                            "layout": lay,
                            "policy": name,
                            "seed": s,
                            "success": [round(r["success_rate"], 3) for r in rows],
                            "obstacle": [round(r["obstacle_collision_rate"], 3) for r in rows],
                            "teammate": [round(r["uav_collision_rate"], 3) for r in rows],
                            "seconds": round(sum(r["seconds"] for r in rows), 1),
                        }
                    ),
                    flush=True,
                )
    if args.table and results:
        rows = summary_rows(results)
        title = f"Pursuit through clutter ({args.episodes} episodes per cell and pipeline seed)"
        write_table(rows, Path(args.table), title, args.caption)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
