"""The safety study: the radar filter's guarantee, the safety levers on selection seeds, and Table 2 re-flown.

    python results/safety/study.py guarantee --episodes 10000 --batch 500 --out runs/safety/guarantee-scripted
    python results/safety/study.py guarantee --episodes 2000 --inner 'team:results/models/maidt-team-seed{s}' \
        --out runs/safety/guarantee-maidt
    python results/safety/study.py cost --episodes 30 --out results/safety/cost.json
    python results/safety/study.py grazes --capture-distance 8 --pursuers 4 --seed 0 --out results/safety/grazes.json
    python results/safety/study.py levers --out runs/safety/levers
    python results/safety/study.py levers-table --out runs/safety/levers --results results/safety
    python results/safety/study.py table2 --out runs/safety/table2 --results results
    python results/safety/study.py clutter --columns default --seeds 0 --out runs/safety/clutter
    python results/safety/study.py table2 --columns default dt-team --merge --clutter runs/safety/clutter \
        --out runs/safety/table2

``guarantee`` flies every pursuer of 4-pursuer games behind the radar filter (``radar:`` around ``--inner``: the
scripted pursuer by default, or the committed team MAIDT of pipeline seeds 0, 1, 2 in turn; capture distances
6, 7, 8 m in turn; Fig. 6 starts with jitter)
on protocol seeds ``GUARANTEE_SEED + b`` (batch ``b``), which no other evaluation uses, and counts the
collisions that remain, the filter's interventions and infeasible decisions, and its cost per decision.

``grazes`` traces every obstacle loss of one selection cell behind each filter kind (``radar``, ``radar-memory``,
``radar-corners``): how near the pursuer came, what was nearest (a polygon's vertex, a face, a circle) and what
the lidar said the step before.

``levers`` flies each safety lever (:data:`LEVERS`) over Table 2's grid on the selection protocol seeds
``SELECTION_SEED + s`` for pipeline seed ``s`` (never a Table 2 episode), 100 episodes per cell; ``levers-table``
writes ``levers.csv`` (one row per lever, evader, seed and cell) and ``levers.md`` (means over seeds).

``table2`` flies the committed models of every Table 2 column (and ``default``) on the full profile's protocol
(protocol seed = pipeline seed; ``avoid``, ``flee``, ``static``) and writes ``table2.md``/``.csv``,
``cells.csv`` and Fig. 8 into ``--results``. Every command resumes: a finished grid is not flown again.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from mmots.eval.grid import Grid, GridResult, evaluate_grid, outcome_from_record
from mmots.eval.metrics import cell_metrics
from mmots.eval.protocol import Protocol

ROOT = Path(__file__).resolve().parents[2]
MODELS = ROOT / "results" / "models"
#: protocol seeds of the guarantee batches (Table 2 uses 0-2, the levers 100-102, clutter 1800-1802)
GUARANTEE_SEED = 50_000
#: the selection protocol seed of pipeline seed 0 (as results/stage2_levers/stage2_levers.py's target-return sweep)
SELECTION_SEED = 100
#: the selection protocol seed of pipeline seed 0 on a cluttered layout (Table 2's cluttered rows use 1800 + s)
CLUTTER_SELECTION_SEED = 2800
#: the cluttered layouts the clutter levers fly, and their cells (the capture distance barely matters there:
#: every loss is an obstacle hit on the way)
CLUTTER_LAYOUTS = ("cluttered", "cluttered_random")
CLUTTER_DISTANCES_M, CLUTTER_PURSUERS = (8.0,), (2, 3, 4)
CLUTTER_CELLS = [(cd, n) for cd in CLUTTER_DISTANCES_M for n in CLUTTER_PURSUERS]
SEEDS = (0, 1, 2)
CELLS = [(cd, n) for cd in (6.0, 7.0, 8.0) for n in (2, 3, 4)]

#: Table 2's columns: key -> spec of the committed model of pipeline seed {s}
COLUMNS = {
    "default": "default:{s}",
    "dt-team": "team:" + str(MODELS / "maidt-team-seed{s}"),
    "bc-team": "team:" + str(MODELS / "bc-team-seed{s}"),
    "bc10-team": "team:" + str(MODELS / "bc10-team-seed{s}"),
    "dt": "dt:" + str(MODELS / "maidt-seed{s}"),
    "sac": "sac:" + str(MODELS / "sac-experts-seed{s}" / "best"),
    "scripted": "scripted",
}
#: the full profile's columns per evader (its ``policies`` and ``extra_policies``)
EVADER_COLUMNS = {
    "avoid": tuple(COLUMNS),
    "flee": ("default", "dt-team", "bc-team", "dt", "sac", "scripted"),
    "static": ("default", "dt-team", "bc-team", "dt", "sac", "scripted"),
}
#: the radar filter's policy kinds: plain, with memory, with memory and corner guards
FILTERS = ("radar", "radar-memory", "radar-corners")
#: the safety levers: name -> (spec template, evaders flown)
LEVERS = {
    "maidt": (COLUMNS["dt-team"], ("avoid", "flee")),
    "maidt+shield": ("shielded:" + COLUMNS["dt-team"], ("avoid",)),
    "maidt+radar": ("radar:" + COLUMNS["dt-team"], ("avoid", "flee")),
    "maidt+radar+memory": ("radar-memory:" + COLUMNS["dt-team"], ("avoid", "flee")),
    "maidt+radar+corners": ("radar-corners:" + COLUMNS["dt-team"], ("avoid", "flee")),
    "bc": (COLUMNS["bc-team"], ("avoid",)),
    "bc+radar": ("radar:" + COLUMNS["bc-team"], ("avoid", "flee")),
    "sac+radar": ("radar:" + COLUMNS["sac"], ("avoid",)),
    "scripted+radar": ("radar:scripted", ("avoid",)),
}


def _grid(seed: int, evader: str, episodes: int = 100) -> Grid:
    return Grid((6.0, 7.0, 8.0), (2, 3, 4), Protocol(episodes=episodes, seed=seed, evader=evader))


def _fly(spec: str, name: str, grid: Grid, pipeline_seed: int, out: Path, workers: int) -> GridResult:
    if (out / "cells.json").is_file():
        return GridResult.load(out)
    res = evaluate_grid(
        spec, grid, name=name, pipeline_seed=pipeline_seed, workers=workers, checkpoint_dir=out / "cells"
    )
    res.save(out)
    return res


def guarantee(args: argparse.Namespace) -> int:
    from mmots.registry import load_policy
    from mmots.rollout import run_episodes
    from mmots.safety import RadarFiltered

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    log = out / "batches.jsonl"
    done = [json.loads(line) for line in log.read_text().splitlines()] if log.is_file() else []
    n_batches = math.ceil(args.episodes / args.batch)
    for b in range(len(done), n_batches):
        seed, cd = SEEDS[b % 3], (6.0, 7.0, 8.0)[(b // 3) % 3]
        policy = load_policy(f"{args.filter}:{args.inner.format(s=seed)}")
        assert isinstance(policy, RadarFiltered)
        spent = [0.0]
        inner_filter = policy.filter

        def timed(*a: Any, _f: Any = inner_filter, spent: list[float] = spent) -> np.ndarray:
            t0 = time.perf_counter()
            r = _f(*a)
            spent[0] += time.perf_counter() - t0
            return r

        policy.filter = timed  # type: ignore[method-assign]
        proto = Protocol(episodes=args.batch, seed=GUARANTEE_SEED + b, evader=args.evader)
        cfg = proto.arena_config(cd, 4)
        specs = proto.episode_specs(4)
        t0 = time.perf_counter()
        recs = run_episodes(
            cfg, policy, [s.seed for s in specs], options=[s.options for s in specs], record=False
        )
        wall = time.perf_counter() - t0
        outs = [outcome_from_record(r, cfg.dt) for r in recs]
        m = cell_metrics(outs)
        row = {
            "batch": b,
            "pipeline_seed": seed,
            "capture_distance_m": cd,
            "protocol_seed": GUARANTEE_SEED + b,
            "episodes": len(outs),
            "successes": m.successes,
            "clean_captures": m.clean_captures,
            "teammate_collisions": int(sum(o.crash_causes["uav"] for o in outs)),
            "obstacle_collisions": int(sum(o.crash_causes["obstacle"] for o in outs)),
            "wall_collisions": int(sum(o.crash_causes["wall"] for o in outs)),
            "steps": int(sum(o.steps for o in outs)),
            "decisions": policy.decisions,
            "interventions": policy.interventions,
            "infeasible": policy.infeasible,
            "filter_s": spent[0],
            "wall_s": wall,
        }
        with log.open("a") as f:
            f.write(json.dumps(row) + "\n")
        done.append(row)
        print(json.dumps(row), flush=True)
    tot = {
        k: sum(r[k] for r in done)
        for k in done[0]
        if k not in ("batch", "pipeline_seed", "capture_distance_m", "protocol_seed")
    }
    tot["ms_per_decision"] = 1000 * tot["filter_s"] / tot["decisions"]
    tot["ms_per_decision_median_batch"] = float(
        np.median([1000 * r["filter_s"] / r["decisions"] for r in done])
    )
    (out / "summary.json").write_text(json.dumps(tot, indent=1) + "\n")
    print(json.dumps(tot, indent=1))
    return 0


def cost(args: argparse.Namespace) -> int:
    """The filter's cost when one game is flown alone (every call filters that game's 4 pursuers)."""
    from mmots.registry import load_policy
    from mmots.rollout import run_episodes

    proto = Protocol(episodes=args.episodes, seed=GUARANTEE_SEED + 1000, evader="avoid")
    cfg = proto.arena_config(8.0, 4)
    result: dict[str, Any] = {"episodes": args.episodes, "capture_distance_m": 8.0, "n_pursuers": 4}
    inners = (("scripted", "scripted"), ("maidt", COLUMNS["dt-team"].format(s=0)))
    for (label, inner), kind in ((li, k) for k in args.filters for li in inners):
        if kind != "radar":  # the plain filter's rows keep their names
            label = f"{label}+{kind}"
        policy = load_policy(f"{kind}:{inner}")
        calls: list[float] = []
        inner_filter = policy.filter

        def timed(*a: Any, _f: Any = inner_filter, calls: list[float] = calls) -> np.ndarray:
            t0 = time.perf_counter()
            r = _f(*a)
            calls.append(time.perf_counter() - t0)
            return r

        policy.filter = timed  # type: ignore[method-assign]
        t0 = time.perf_counter()
        for spec in proto.episode_specs(4):
            run_episodes(cfg, policy, [spec.seed], options=[spec.options], record=False)
        wall = time.perf_counter() - t0
        result[label] = {
            "calls": len(calls),
            "decisions": policy.decisions,
            "median_ms_per_call": 1000 * float(np.median(calls)),
            "p95_ms_per_call": 1000 * float(np.percentile(calls, 95)),
            "ms_per_decision": 1000 * sum(calls) / policy.decisions,
            "share_of_wall": sum(calls) / wall,
        }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))
    return 0


def levers(args: argparse.Namespace) -> int:
    out = Path(args.out)
    names = args.levers or list(LEVERS)
    for name in names:
        spec, evaders = LEVERS[name]
        for evader in evaders:
            if args.evaders and evader not in args.evaders:
                continue
            for s in args.seeds:
                d = out / name / f"{evader}-seed{s}"
                _fly(spec.format(s=s), name, _grid(SELECTION_SEED + s, evader), s, d, args.workers)
                print(f"{name} {evader} seed {s}: done", flush=True)
    return 0


def clutter_levers(args: argparse.Namespace) -> int:
    """Fly levers on the cluttered layouts (the full profile's arena and episodes) at 8 m x 2/3/4 pursuers, on
    the selection protocol seeds ``CLUTTER_SELECTION_SEED + s`` (no Table 2 episode)."""
    from mmots.pipeline import get_profile

    prof = get_profile("full")
    out = Path(args.out)
    for name in args.levers:
        spec, _ = LEVERS[name]
        for layout in args.layouts:
            for s in args.seeds:
                proto = prof.protocol(s, "avoid", layout).replace(seed=CLUTTER_SELECTION_SEED + s)
                grid = Grid(CLUTTER_DISTANCES_M, CLUTTER_PURSUERS, proto)
                d = out / name / f"{layout}-seed{s}"
                _fly(spec.format(s=s), name, grid, s, d, args.workers)
                print(f"{name} {layout} seed {s}: done", flush=True)
    return 0


def _nearest_feature(p: np.ndarray, obstacles: Any) -> tuple[float, str]:
    """The distance (m) from ``p`` to the nearest obstacle surface and what is nearest there: ``vertex``,
    ``edge`` (a polygon's face between its ends) or ``circle``."""
    best, kind = math.inf, ""
    for ob in obstacles:
        if ob["type"] == "circle":
            d = float(np.hypot(*(p - np.asarray(ob["center"], float)))) - ob["radius"]
            best, kind = (d, "circle") if d < best else (best, kind)
            continue
        v = np.asarray(ob["vertices"], float)
        for a, b in zip(v, np.roll(v, -1, axis=0)):
            t = float(np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0))
            d = float(np.hypot(*(p - (a + t * (b - a)))))
            if d < best:
                best, kind = d, "vertex" if t in (0.0, 1.0) else "edge"
    return best, kind


def grazes(args: argparse.Namespace) -> int:
    """Every obstacle loss of one selection cell, traced: how near the pursuer came, whether a polygon's
    vertex, a face or a circle was nearest, how far the nearest static lidar return (and remembered one) said
    the obstacle was the step before, and the filter's infeasible decisions."""
    from mmots.registry import load_policy
    from mmots.rollout import run_episodes
    from mmots.safety import RadarFiltered

    result: dict[str, Any] = {"capture_distance_m": args.capture_distance, "n_pursuers": args.pursuers,
                              "evader": args.evader, "pipeline_seed": args.seed,
                              "protocol_seed": SELECTION_SEED + args.seed, "episodes": args.episodes}  # fmt: skip
    proto = Protocol(episodes=args.episodes, seed=SELECTION_SEED + args.seed, evader=args.evader)
    cfg = proto.arena_config(args.capture_distance, args.pursuers)
    specs = proto.episode_specs(args.pursuers)
    for kind in args.filters:
        policy = load_policy(f"{kind}:{COLUMNS['dt-team'].format(s=args.seed)}")
        assert isinstance(policy, RadarFiltered)
        recs = run_episodes(cfg, policy, [x.seed for x in specs], options=[x.options for x in specs])
        losses = []
        for r in recs:
            for a in r.pursuers:
                if r.collided_with.get(a) != "obstacle":
                    continue
                pos, obs = r.positions[a], r.observations[a]
                end = len(pos) - 1
                d_end, nearest = _nearest_feature(pos[end], r.obstacles)
                d_before, _ = _nearest_feature(pos[end - 1], r.obstacles)
                lid = obs[end - 1][:24]
                losses.append({"episode_seed": r.seed, "pursuer": a, "step": end, "distance_m": round(d_end, 3),
                               "distance_before_m": round(d_before, 3), "nearest": nearest,
                               "nearest_return_before_m": round(float(lid.min()), 3)})  # fmt: skip
        result[kind] = {
            "successes": int(sum(r.success for r in recs)),
            "obstacle_losses": len(losses),
            "nearest": {k: sum(x["nearest"] == k for x in losses) for k in ("vertex", "edge", "circle")},
            "decisions": policy.decisions,
            "infeasible": policy.infeasible,
            "losses": losses,
        }
        print(kind, json.dumps({k: v for k, v in result[kind].items() if k != "losses"}), flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1) + "\n")
    return 0


FIELDS = (
    "success_rate",
    "clean_capture_rate",
    "collision_rate",
    "pursuers_lost_mean",
    "uav_lost_mean",
    "obstacle_lost_mean",
    "wall_lost_mean",
    "mean_time_to_capture_s",
)


def levers_table(args: argparse.Namespace) -> int:
    out, res_dir = Path(args.out), Path(args.results)
    rows: list[dict[str, Any]] = []
    flown = [
        (name, spec, evader, "default", s, f"{evader}-seed{s}", SELECTION_SEED + s)
        for name, (spec, evaders) in LEVERS.items()
        for evader in evaders
        for s in SEEDS
    ]
    flown += [
        (name, spec, "avoid", layout, s, f"{layout}-seed{s}", CLUTTER_SELECTION_SEED + s)
        for name, (spec, _) in LEVERS.items()
        for layout in CLUTTER_LAYOUTS
        for s in SEEDS
    ]
    for name, spec, evader, layout, s, folder, protocol_seed in flown:
        d = out / name / folder
        if not (d / "cells.json").is_file():
            continue
        for r in GridResult.load(d).rows():
            rows.append(
                {
                    "lever": name,
                    "spec": spec.format(s=s).replace(str(ROOT) + "/", ""),
                    "evader": evader,
                    "layout": layout,
                    "pipeline_seed": s,
                    "protocol_seed": protocol_seed,
                    "capture_distance_m": r["capture_distance_m"],
                    "n_pursuers": r["n_pursuers"],
                    "episodes": r["episodes"],
                    **{k: r[k] for k in FIELDS},
                }
            )
    # the committed rows of grids not under --out now (flown by an earlier run) are kept as they are
    done = {(r["lever"], r["evader"], r["layout"], r["pipeline_seed"]) for r in rows}
    if (res_dir / "levers.csv").is_file():
        kept = []
        with (res_dir / "levers.csv").open(newline="") as f:
            committed = list(csv.DictReader(f))
        for r in committed:
            r = {**r, "layout": r.get("layout") or "default", "pipeline_seed": int(r["pipeline_seed"])}
            if (r["lever"], r["evader"], r["layout"], r["pipeline_seed"]) in done:
                continue
            for k in ("protocol_seed", "n_pursuers", "episodes"):
                r[k] = int(r[k])
            for k in ("capture_distance_m", *FIELDS):
                r[k] = float(r.get(k) or "nan")
            kept.append(r)
        rows = kept + rows
    res_dir.mkdir(parents=True, exist_ok=True)
    columns = list(dict.fromkeys(k for r in rows for k in r))
    with (res_dir / "levers.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    lines = [
        "| lever | evader | seeds | cell (m, pursuers) | success % | clean capture % | episodes losing a pursuer % "
        "| pursuers lost / episode (teammate, obstacle, wall) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    keys = list(dict.fromkeys((r["lever"], r["evader"], r["layout"]) for r in rows))
    for lever, evader, layout in keys:
        sel = [r for r in rows if (r["lever"], r["evader"], r["layout"]) == (lever, evader, layout)]
        seeds = sorted({r["pipeline_seed"] for r in sel})
        cells = CELLS if layout == "default" else CLUTTER_CELLS
        for cd, n in [*cells, (None, None)]:
            c = [r for r in sel if cd is None or (r["capture_distance_m"] == cd and r["n_pursuers"] == n)]
            mean = {k: float(np.mean([r[k] for r in c])) for k in FIELDS}
            label = f"all {len(cells)} cells" if cd is None else f"{cd:g}, {n}"
            where = evader if layout == "default" else f"{evader}, `{layout}`"
            lines.append(
                f"| {lever} | {where} | {','.join(map(str, seeds))} | {label} | {100 * mean['success_rate']:.1f} | "
                f"{100 * mean['clean_capture_rate']:.1f} | {100 * mean['collision_rate']:.1f} | "
                f"{mean['pursuers_lost_mean']:.3f} ({mean['uav_lost_mean']:.3f}, {mean['obstacle_lost_mean']:.3f}, "
                f"{mean['wall_lost_mean']:.3f}) |"
            )
    (res_dir / "levers.md").write_text(
        "# Safety levers on the selection seeds\n\n"
        f"Each lever flown over Table 2's grid on protocol seed {SELECTION_SEED} + s for pipeline seed s "
        f"(on a cluttered layout: 8 m x 2/3/4 pursuers on protocol seed {CLUTTER_SELECTION_SEED} + s; 100 episodes "
        "per cell; no Table 2 episode), means over the seeds. Made by `python results/safety/study.py levers`, "
        "`clutter-levers` and `levers-table` (this folder's README).\n\n" + "\n".join(lines) + "\n"
    )
    print((res_dir / "levers.md").read_text())
    return 0


def table2(args: argparse.Namespace) -> int:
    from mmots.eval import figures
    from mmots.eval.tables import write_table2

    out, res_dir = Path(args.out), Path(args.results)
    results = []
    for evader, cols in EVADER_COLUMNS.items():
        if args.evaders and evader not in args.evaders:
            continue
        for key in args.columns or cols:
            if key not in cols:
                continue
            for s in args.seeds:
                d = out / key / f"{evader}-seed{s}"
                if args.finished_only and not (d / "cells.json").is_file():
                    continue
                results.append(_fly(COLUMNS[key].format(s=s), key, _grid(s, evader), s, d, args.workers))
                print(f"{key} {evader} seed {s}: done", flush=True)
    if args.columns and not args.merge:
        return 0
    rows = [r for res in results for r in res.rows()]
    layout_rows: list[dict[str, Any]] = []
    if (
        args.merge
    ):  # the committed cells of the columns not flown here, and the cluttered rows, kept as they are
        flown = {(r["policy"], r["evader"], str(r["pipeline_seed"])) for r in rows}
        kept = [
            r
            for r in _read_rows(res_dir / "cells.csv")
            if (r["policy"], r["evader"], str(r["pipeline_seed"])) not in flown
        ]
        rows = [*rows, *kept]
        flown_layouts = _clutter_rows(Path(args.clutter)) if args.clutter else []
        keys = {(r["policy"], r["layout"], str(r["pipeline_seed"])) for r in flown_layouts}
        kept_layouts = [
            r
            for r in _read_rows(res_dir / "layouts.csv")
            if (r["policy"], r["layout"], str(r["pipeline_seed"])) not in keys
        ]
        layout_rows = [*kept_layouts, *flown_layouts]
        if flown_layouts:
            _write_csv(res_dir / "layouts.csv", layout_rows)
    write_table2([*rows, *layout_rows], res_dir)
    _write_csv(res_dir / "cells.csv", rows)
    figures.fig8_success_bars(rows, res_dir / "fig8_success_rate.png")
    return 0


def clutter(args: argparse.Namespace) -> int:
    """Fly ``--columns`` on the cluttered rows of the full profile (its layouts, protocol and episodes)."""
    from mmots.pipeline import get_profile

    prof = get_profile("full")
    for layout in args.layouts:
        for key in args.columns:
            for s in args.seeds:
                d = Path(args.out) / key / f"{layout}-seed{s}"
                _fly(COLUMNS[key].format(s=s), key, prof.grid(s, "avoid", layout), s, d, args.workers)
                print(f"{key} {layout} seed {s}: done", flush=True)
    return 0


def _clutter_rows(out: Path) -> list[dict[str, Any]]:
    """The cluttered rows flown by :func:`clutter` under ``out`` (each naming its ``layout``)."""
    rows = []
    for cells in sorted(out.glob("*/*-seed*/cells.json")):
        layout = cells.parent.name.rsplit("-seed", 1)[0]
        rows += [{"layout": layout, **r} for r in GridResult.load(cells.parent).rows()]
    return rows


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    fields = list(dict.fromkeys(k for r in rows for k in r))
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields, lineterminator="\n", restval="")
        w.writeheader()
        w.writerows(rows)


#: the text columns of a cells CSV (every other column is a number)
TEXT_FIELDS = ("policy", "evader", "start", "layout")


def _read_rows(path: Path) -> list[dict[str, Any]]:
    """The rows of a committed ``cells.csv``/``layouts.csv``, numbers parsed; empty fields left out."""
    if not path.is_file():
        return []
    out = []
    with path.open(newline="") as f:
        for row in csv.DictReader(f):
            parsed: dict[str, Any] = {}
            for k, v in row.items():
                if v == "":
                    continue
                if k in TEXT_FIELDS:
                    parsed[k] = v
                else:
                    num = float(v)
                    parsed[k] = int(num) if num.is_integer() and k in INT_FIELDS else num
            out.append(parsed)
    return out


#: the integer columns of a cells CSV
INT_FIELDS = ("pipeline_seed", "n_pursuers", "episodes", "successes", "clean_captures")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    g = sub.add_parser("guarantee", help="the radar filter on many 4-pursuer games")
    g.add_argument("--episodes", type=int, default=10_000)
    g.add_argument("--batch", type=int, default=250)
    g.add_argument("--evader", default="avoid")
    g.add_argument(
        "--inner",
        default="scripted",
        help="the spec flown behind the filter ({s}: the pipeline seed), e.g. " + COLUMNS["dt-team"],
    )
    g.add_argument("--filter", default="radar", choices=FILTERS, help="the filter's policy kind")
    g.add_argument("--out", required=True)
    c = sub.add_parser("cost", help="the filter's cost per decision, one game flown at a time")
    c.add_argument("--episodes", type=int, default=30)
    c.add_argument(
        "--filters", nargs="+", default=["radar"], choices=FILTERS, help="the filters' policy kinds"
    )
    c.add_argument("--out", required=True)
    gz = sub.add_parser("grazes", help="trace every obstacle loss of one selection cell")
    gz.add_argument("--filters", nargs="+", default=list(FILTERS), choices=FILTERS)
    gz.add_argument("--capture-distance", type=float, default=8.0)
    gz.add_argument("--pursuers", type=int, default=4)
    gz.add_argument("--evader", default="flee")
    gz.add_argument("--seed", type=int, default=0, help="the pipeline seed (protocol seed 100 + it)")
    gz.add_argument("--episodes", type=int, default=30)
    gz.add_argument("--out", required=True)
    lv = sub.add_parser("levers", help="fly the safety levers on the selection seeds")
    lv.add_argument("--out", required=True)
    lv.add_argument("--levers", nargs="*", choices=list(LEVERS))
    lv.add_argument("--workers", type=int, default=1)
    lv.add_argument("--evaders", nargs="*", help="fly only these of each lever's evaders")
    lv.add_argument("--seeds", nargs="*", type=int, default=list(SEEDS), help="fly only these pipeline seeds")
    cv = sub.add_parser("clutter-levers", help="fly safety levers on the cluttered layouts' selection seeds")
    cv.add_argument("--out", required=True)
    cv.add_argument("--levers", nargs="+", choices=list(LEVERS), required=True)
    cv.add_argument("--layouts", nargs="*", default=list(CLUTTER_LAYOUTS), choices=list(CLUTTER_LAYOUTS))
    cv.add_argument("--seeds", nargs="*", type=int, default=list(SEEDS))
    cv.add_argument("--workers", type=int, default=1)
    lt = sub.add_parser("levers-table", help="levers.csv and levers.md from the flown levers")
    lt.add_argument("--out", required=True)
    lt.add_argument("--results", default=str(ROOT / "results" / "safety"))
    t2 = sub.add_parser("table2", help="fly the committed models of every Table 2 column")
    t2.add_argument("--out", required=True)
    t2.add_argument("--results", default=str(ROOT / "results"))
    t2.add_argument("--columns", nargs="*", choices=list(COLUMNS), help="fly only these (no tables written)")
    t2.add_argument("--workers", type=int, default=1)
    t2.add_argument(
        "--seeds", nargs="*", type=int, default=list(SEEDS), help="fly only these pipeline seeds' grids"
    )
    t2.add_argument("--evaders", nargs="*", choices=list(EVADER_COLUMNS), help="fly only these evaders' rows")
    t2.add_argument(
        "--merge",
        action="store_true",
        help="keep the committed cells.csv rows of the (column, evader, seed) grids not flown and layouts.csv's "
        "cluttered rows",
    )
    t2.add_argument(
        "--finished-only", action="store_true", help="fly nothing: use the grids already finished under --out"
    )
    t2.add_argument("--clutter", help="add the cluttered rows flown by `clutter --out DIR` (with --merge)")
    cl = sub.add_parser("clutter", help="fly columns on the full profile's cluttered rows")
    cl.add_argument("--out", required=True)
    cl.add_argument("--columns", nargs="*", default=["default"], choices=list(COLUMNS))
    cl.add_argument("--layouts", nargs="*", default=["cluttered", "cluttered_random"])
    cl.add_argument("--seeds", nargs="*", type=int, default=list(SEEDS))
    cl.add_argument("--workers", type=int, default=1)
    args = p.parse_args(argv)
    return {
        "guarantee": guarantee,
        "clutter": clutter,
        "clutter-levers": clutter_levers,
        "cost": cost,
        "grazes": grazes,
        "levers": levers,
        "levers-table": levers_table,
        "table2": table2,
    }[args.cmd](args)


if __name__ == "__main__":
    sys.exit(main())
