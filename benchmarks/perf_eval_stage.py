"""The full profile's evaluation stage, timed as a whole: this tree against the commit before the
batched arena.

The full profile evaluates, for every pipeline seed, 16 grids: the Table 2 grid (9 cells, 6/7/8 m x 2/3/4
pursuers, Fig. 6 starts, 100 episodes per cell, protocol seed = pipeline seed) for each policy column and
evader row it flies — MAIDT (one model per team size), BC and 10 % BC on the team data, the paper-literal
MAIDT, the SAC experts and the scripted pursuer against ``avoid``; MAIDT, BC, the paper-literal MAIDT, the
SAC experts and the scripted pursuer against ``flee`` and ``static`` (:data:`STAGE`). This script flies the
same 16 grids of one pipeline seed with the models committed under ``results/models`` (the artefacts of the
full profile's stages of that seed) in this tree and in the commit ``before`` (default ``afc736e``, the last
one flying one episode at a time; checked out into a temporary ``git worktree`` that is removed afterwards),
each grid in a fresh process with one torch thread, after a one-episode warm-up of the same policy (numba
compiles, torch loads). ``before`` has no ``team:`` policy kind, so there a team column is flown as three
one-row grids of its per-size models (``dt:DIR/n2`` for 2 pursuers, ...), which is what ``team:`` flies.

The two trees run side by side (``--parallel``, the default: one process each, so a burst of load elsewhere
hits both) or one after the other. Reported: the sum over the 16 grids of process CPU seconds (the number
the target uses: on a shared machine wall time mostly measures the neighbours) and of wall seconds, per tree,
their ratio, and per grid. Every cell's success rate must agree between the trees, or the script fails.

    python benchmarks/perf_eval_stage.py [--seed 0] [--episodes 100] [--serial] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

BEFORE = "afc736e"
ROOT = Path(__file__).resolve().parents[1]

#: the full profile's evaluation stage of one seed: (column, policy spec with {s} the pipeline seed, evaders)
STAGE = (
    ("dt-team", "team:results/models/maidt-team-seed{s}", ("avoid", "flee", "static")),
    ("bc-team", "team:results/models/bc-team-seed{s}", ("avoid", "flee", "static")),
    ("bc10-team", "team:results/models/bc10-team-seed{s}", ("avoid",)),
    ("dt", "dt:results/models/maidt-seed{s}", ("avoid", "flee", "static")),
    ("sac", "sac:results/models/sac-experts-seed{s}", ("avoid", "flee", "static")),
    ("scripted", "scripted", ("avoid", "flee", "static")),
)

# one grid in a fresh process (the tree to time on PYTHONPATH and as the working directory); argv: spec,
# evader, protocol seed, episodes, team ("1": fly a team:DIR spec as one dt grid per team size)
_CHILD = r"""
import json, sys, time
from mmots.eval.grid import Grid, evaluate_grid
from mmots.eval.protocol import Protocol
spec, evader, seed, episodes, split = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5] == "1"
if split and spec.startswith("team:"):
    root = spec.split(":", 1)[1]
    kind = json.load(open(root + "/team.json"))["policy"]
    rows = [(f"{kind}:{root}/n{n}", (n,)) for n in (2, 3, 4)]
else:
    rows = [(spec, (2, 3, 4))]
evaluate_grid(rows[0][0], Grid((6.0,), rows[0][1][:1], Protocol(episodes=1, evader=evader, seed=seed)), progress=False)
t0, c0 = time.perf_counter(), time.process_time()
success = {}
for s, ns in rows:
    res = evaluate_grid(s, Grid((6.0, 7.0, 8.0), ns, Protocol(episodes=episodes, evader=evader, seed=seed)), progress=False)
    for c in res.cells:
        success[f"{c.capture_distance_m:g}m/{c.n_pursuers}p"] = c.metrics.success_rate
wall, cpu = time.perf_counter() - t0, time.process_time() - c0
print(json.dumps({"wall_s": wall, "cpu_s": cpu, "success": dict(sorted(success.items()))}))
"""


def _grid(tree: Path, spec: str, evader: str, seed: int, episodes: int, split: bool) -> dict[str, object]:
    env = dict(os.environ, PYTHONPATH=str(tree), HF_HUB_OFFLINE="1", OMP_NUM_THREADS="1", MPLBACKEND="Agg")
    args = [sys.executable, "-c", _CHILD, spec, evader, str(seed), str(episodes), "1" if split else "0"]
    done = subprocess.run(args, cwd=tree, env=env, capture_output=True, text=True, check=False)
    if done.returncode:
        raise RuntimeError(f"grid {spec} vs {evader} in {tree} failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _stage(tree: Path, seed: int, episodes: int, split: bool, log) -> dict[str, dict[str, object]]:
    out: dict[str, dict[str, object]] = {}
    for column, spec, evaders in STAGE:
        for evader in evaders:
            r = _grid(tree, spec.format(s=seed), evader, seed, episodes, split)
            out[f"{column}/{evader}"] = r
            log(f"{tree.name}: {column} vs {evader}: {r['cpu_s']:.1f} s CPU, {r['wall_s']:.1f} s wall")
    return out


def eval_stage_section(
    seed: int = 0, episodes: int = 100, before: str = BEFORE, parallel: bool = True
) -> dict[str, object]:
    """CPU and wall seconds of one seed's evaluation stage in this tree and in ``before`` (module docstring)."""
    started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    t_begin = time.perf_counter()
    load0 = os.getloadavg()[0]

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    with tempfile.TemporaryDirectory(prefix="perf-before-") as tmp:
        old = Path(tmp) / "before"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(old), before], check=True
        )
        # the committed models are read from the tree that flies them: give the old tree today's results/
        subprocess.run(["rm", "-rf", str(old / "results" / "models")], check=True)
        (old / "results" / "models").symlink_to(ROOT / "results" / "models")
        try:
            with ThreadPoolExecutor(2 if parallel else 1) as pool:
                now = pool.submit(_stage, ROOT, seed, episodes, False, log)
                then = pool.submit(_stage, old, seed, episodes, True, log)
                runs = {"after": now.result(), "before": then.result()}
        finally:
            (old / "results" / "models").unlink()
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], check=False)
    for key, r in runs["after"].items():
        if r["success"] != runs["before"][key]["success"]:
            raise RuntimeError(
                f"{key}: success rates differ from {before}: {r['success']} vs {runs['before'][key]['success']}"
            )
    total = {t: {c: sum(float(r[c]) for r in runs[t].values()) for c in ("cpu_s", "wall_s")} for t in runs}
    commit = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
    ).stdout.strip()
    return {
        "eval_stage_command": " ".join(["python", "benchmarks/perf_eval_stage.py", *sys.argv[1:]])
        if Path(sys.argv[0]).name == "perf_eval_stage.py"
        else f"python benchmarks/perf.py --sections eval_stage (seed {seed}, {episodes} episodes per cell)",
        "eval_stage_seconds": time.perf_counter() - t_begin,
        "eval_stage_seed": seed,
        "eval_stage_episodes_per_cell": episodes,
        "eval_stage_grids": len(runs["after"]),
        "eval_stage_before_commit": before,
        "eval_stage_commit": commit,
        "eval_stage_parallel": parallel,
        "eval_stage_cpu_s": total["after"]["cpu_s"],
        "eval_stage_cpu_s_before": total["before"]["cpu_s"],
        "eval_stage_wall_s": total["after"]["wall_s"],
        "eval_stage_wall_s_before": total["before"]["wall_s"],
        "eval_stage_speedup_cpu": total["before"]["cpu_s"] / total["after"]["cpu_s"],
        "eval_stage_speedup_wall": total["before"]["wall_s"] / total["after"]["wall_s"],
        "eval_stage_success_identical": True,
        "eval_stage_per_grid": {
            k: {
                "cpu_s": runs["after"][k]["cpu_s"],
                "cpu_s_before": runs["before"][k]["cpu_s"],
                "wall_s": runs["after"][k]["wall_s"],
                "wall_s_before": runs["before"][k]["wall_s"],
            }
            for k in runs["after"]
        },
        "eval_stage_started": started,
        "eval_stage_load_start": load0,
        "eval_stage_load_end": os.getloadavg()[0],
    }


def run(quick: bool = False) -> dict[str, object]:
    return eval_stage_section(episodes=2 if quick else 100)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0, help="pipeline seed (its committed models; default 0)")
    parser.add_argument(
        "--episodes", type=int, default=100, help="episodes per cell (default 100, the protocol)"
    )
    parser.add_argument("--before", default=BEFORE, help=f"the commit to compare with (default {BEFORE})")
    parser.add_argument("--serial", action="store_true", help="the two trees one after the other")
    parser.add_argument("--out", default=None, help="also write the JSON here")
    a = parser.parse_args()
    res = eval_stage_section(a.seed, a.episodes, a.before, parallel=not a.serial)
    text = json.dumps(res, indent=2)
    if a.out:
        Path(a.out).write_text(text + "\n")
    print(text)
