"""How long a ``reproduce`` run would take on ``W`` workers, from the stage seconds it recorded.

``mmots reproduce`` runs the training stages of every seed as one graph: a stage starts as soon as its own
inputs are done (``mmots.pipeline.scheduler.run_phase``). Before, it ran them level by level (stage 1 of every
seed, then every collection, then every stage-2 model), so with 3 seeds on 2 workers one worker idled
through the third seed's stage 1. This replays a run's recorded stages (``run.json``: each stage's seconds,
from the run that computed it; the graph from each stage's ``stage.json`` in the stage cache) on ``W``
workers under both schedules, jobs taken in the pipeline's order, and prints the estimated wall-clock
of each. The evaluation grids run one after another either way (each grid's cells fill the workers), so
they add the same seconds to both; ``--no-layouts`` leaves out the grids of ``--extra-layouts`` rows,
which ``--profile full`` alone does not fly.

An estimate, not a measurement: stage seconds were measured at whatever load the run had, and the replay
assumes a stage takes as long beside any other stage.

    python benchmarks/schedule_estimate.py --run results/run.json --cache runs/full/stages --workers 2
"""

from __future__ import annotations

import argparse
import heapq
import json
from pathlib import Path


def _stages(run: Path, cache: Path) -> list[dict]:
    out = []
    for s in json.loads(run.read_text())["stages"]:
        meta = json.loads((cache / s["dir"] / "stage.json").read_text())
        cfg = meta["config"]
        out.append(
            {
                "name": s["stage"],
                "key": meta["key"],
                "seconds": float(s["seconds"]),
                "seed": cfg.get("seed"),
                "inputs": sorted(cfg.get("inputs", {}).values()),
                "layout": bool(cfg.get("grid", {}).get("protocol", {}).get("arena", {}).get("obstacles")),
            }
        )
    return out


def _list_schedule(jobs: list[dict], workers: int, t0: float) -> float:
    """The pipeline's pool: whenever a worker is free, it takes the first job (in order) whose inputs are
    done (inputs outside ``jobs`` count as done at ``t0``); returns when the last job ends."""
    keys = {j["key"] for j in jobs}
    done_at: dict[str, float] = {}
    running: list[tuple[float, str]] = []  # (end, key)
    todo = list(jobs)
    t = t0
    while todo or running:
        ready = [j for j in todo if all(k in done_at or k not in keys for k in j["inputs"])]
        while ready and len(running) < workers:
            j = ready.pop(0)
            todo.remove(j)
            heapq.heappush(running, (t + j["seconds"], j["key"]))
        t, key = heapq.heappop(running)
        done_at[key] = t
    return t


def _levels(jobs: list[dict]) -> list[list[dict]]:
    level: dict[str, int] = {}
    for j in jobs:  # inputs come first in a run's order
        level[j["key"]] = 1 + max((level.get(k, -1) for k in j["inputs"]), default=-1)
    depth = max(level.values(), default=-1) + 1
    return [[j for j in jobs if level[j["key"]] == d] for d in range(depth)]


def estimate(stages: list[dict], workers: int) -> dict[str, float]:
    train = [s for s in stages if s["name"] != "eval"]
    levels = _levels(train)
    # the pipeline's job order: level by level, seed by seed within a level
    ordered = [j for lv in levels for j in sorted(lv, key=lambda j: (j["seed"], train.index(j)))]
    graph = _list_schedule(ordered, workers, 0.0)
    t = 0.0
    for lv in levels:
        t = _list_schedule(sorted(lv, key=lambda j: (j["seed"], train.index(j))), workers, t)
    evals = sum(s["seconds"] for s in stages if s["name"] == "eval")
    return {"training_levels_s": t, "training_graph_s": graph, "eval_s": evals}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, default=Path("results/run.json"))
    ap.add_argument("--cache", type=Path, required=True, help="the run's stage cache (OUT/stages)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-layouts", action="store_true", help="leave out the --extra-layouts grids")
    args = ap.parse_args(argv)
    stages = [s for s in _stages(args.run, args.cache) if not (args.no_layouts and s["layout"])]
    e = estimate(stages, args.workers)
    for name, train in (("level by level", e["training_levels_s"]), ("as one graph", e["training_graph_s"])):
        total = train + e["eval_s"]
        print(
            f"{name:15s} training {train:8.0f} s + grids {e['eval_s']:7.0f} s = {total:8.0f} s ({total / 3600:.2f} h)"
        )
    saved = e["training_levels_s"] - e["training_graph_s"]
    print(f"the graph saves {saved:.0f} s of training wall ({saved / max(e['training_levels_s'], 1e-9):.0%})")


if __name__ == "__main__":
    main()
