"""The evaluation grid's time: this tree against the commit before the batched arena, and the MAIDT
grid flown through the lean forward against the transformers forward of the same tree.

Run alone (``python benchmarks/perf_grid.py [--quick] [--episodes N] [--rounds R]``, prints JSON) or through
``benchmarks/perf.py`` (section ``grid``).

The Table 2 grid (9 cells: 6/7/8 m x 2/3/4 pursuers, ``avoid`` evader, Fig. 6 starts, ``episodes`` per
cell) is flown by each variant of :data:`VARIANTS` in a fresh process, after a one-episode warm-up (numba
compiles, torch loads), with one torch thread:

- ``scripted`` and ``dt`` (``dt:results/models/maidt-seed0``, a committed model) in this tree and in the
  commit ``before`` (default ``afc736e``, the last one flying one episode at a time; checked out into a
  temporary ``git worktree`` that is removed afterwards). Their success rates must agree, cell for cell;
- ``dt-hf``: the same MAIDT in this tree with ``hf_forward=True`` (``DecisionTransformerModel.forward``,
  the pass the lean one replaces). Its episodes must equal the lean ``dt`` run's to the bit (every outcome
  field, floats exact: a SHA-256 of them is compared).

Every variant runs ``rounds`` times, the variants interleaved within each round (so that a burst of load
elsewhere hits all of them); reported are the medians of the process CPU time (``time.process_time``,
the number the targets use: on a shared machine wall time mostly measures the neighbours) and of wall time.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

BEFORE = "afc736e"
MAIDT = "results/models/maidt-seed0"
#: (name, policy spec, flown in the ``before`` tree too): the arena-bound scripted pursuer, the stage-2
#: MAIDT, and the same MAIDT through the transformers forward (this tree only)
VARIANTS = (("scripted", "scripted", True), ("dt", f"dt:{MAIDT}", True), ("dt-hf", f"dt-hf:{MAIDT}", False))
ROOT = Path(__file__).resolve().parents[1]

# run in a fresh process with the tree to time on PYTHONPATH and as the working directory
_GRID_CHILD = r"""
import dataclasses, hashlib, json, sys, time
from mmots.eval.grid import Grid, evaluate_grid
from mmots.eval.protocol import Protocol
spec, episodes = sys.argv[1], int(sys.argv[2])
if spec.startswith("dt-hf:"):  # this tree only: the transformers forward
    from mmots.dt.policy import DecisionTransformerPolicy
    policy = DecisionTransformerPolicy.from_pretrained(spec.split(":", 1)[1], hf_forward=True)
else:
    policy = spec
evaluate_grid(policy, Grid((6.0,), (2,), Protocol(episodes=1)), progress=False)  # warm-up
t0, c0 = time.perf_counter(), time.process_time()
res = evaluate_grid(policy, Grid(protocol=Protocol(episodes=episodes)), progress=False)
wall, cpu = time.perf_counter() - t0, time.process_time() - c0
outcomes = [[repr(dataclasses.astuple(o)) for o in c.outcomes] for c in res.cells]
digest = hashlib.sha256(json.dumps(outcomes).encode()).hexdigest()
print(json.dumps({"wall_s": wall, "cpu_s": cpu, "success": [c.metrics.success_rate for c in res.cells],
                  "outcomes_sha256": digest}))
"""


def _grid_in(tree: Path, spec: str, episodes: int) -> dict[str, object]:
    env = dict(os.environ, PYTHONPATH=str(tree), HF_HUB_OFFLINE="1", OMP_NUM_THREADS="1")
    done = subprocess.run(
        [sys.executable, "-c", _GRID_CHILD, spec, str(episodes)],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode:
        raise RuntimeError(f"evaluation grid in {tree} ({spec}) failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def grid_section(episodes: int, rounds: int = 3, before: str = BEFORE) -> dict[str, float | str | bool]:
    """Median CPU and wall seconds of the evaluation grid, ``episodes`` per cell, over ``rounds`` rounds of
    every variant of :data:`VARIANTS` (see the module docstring), and their ratios."""
    out: dict[str, float | str | bool] = {
        "grid_episodes_per_cell": float(episodes),
        "grid_before_commit": before,
        "grid_rounds": float(rounds),
    }
    runs: dict[str, list[dict[str, object]]] = {}
    with tempfile.TemporaryDirectory(prefix="perf-before-") as tmp:
        old = Path(tmp) / "tree"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(old), before], check=True
        )
        try:
            for _ in range(rounds):
                for name, spec, also_before in VARIANTS:
                    runs.setdefault(name, []).append(_grid_in(ROOT, spec, episodes))
                    if also_before:
                        runs.setdefault(f"{name}_before", []).append(_grid_in(old, spec, episodes))
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], check=False)
    success = {k: {json.dumps(r["success"]) for r in v} for k, v in runs.items()}
    for name, _, also_before in VARIANTS:
        if len(success[name]) != 1:
            raise RuntimeError(f"{name}: success rates differ between rounds: {success[name]}")
        if also_before and success[name] != success[f"{name}_before"]:
            raise RuntimeError(f"{name}: success rates differ from {before}: {success}")
    digests = {r["outcomes_sha256"] for k in ("dt", "dt-hf") for r in runs[k]}
    if len(digests) != 1:
        raise RuntimeError(f"dt and dt-hf: the episodes' outcomes differ ({sorted(digests)})")
    out["grid_dt_outcomes_identical_to_hf"] = True

    def med(key: str, clock: str) -> float:
        return statistics.median(float(r[clock]) for r in runs[key])  # type: ignore[arg-type]

    for name, _, also_before in VARIANTS:
        key = name.replace("-", "_")
        for clock in ("wall_s", "cpu_s"):
            out[f"grid_{key}_{clock}"] = med(name, clock)
            if also_before:
                out[f"grid_{key}_{clock}_before"] = med(f"{name}_before", clock)
        if also_before:
            out[f"grid_{key}_speedup_wall"] = med(f"{name}_before", "wall_s") / med(name, "wall_s")
            out[f"grid_{key}_speedup_cpu"] = med(f"{name}_before", "cpu_s") / med(name, "cpu_s")
    out["grid_dt_lean_vs_hf_cpu"] = med("dt-hf", "cpu_s") / med("dt", "cpu_s")
    out["grid_dt_hf_speedup_cpu"] = med("dt_before", "cpu_s") / med("dt-hf", "cpu_s")
    return out


def run(quick: bool = False) -> dict[str, float | str | bool]:
    return grid_section(2 if quick else 10, rounds=1 if quick else 3)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 episodes per cell, one round")
    parser.add_argument("--episodes", type=int, default=None, help="episodes per cell (default 10)")
    parser.add_argument("--rounds", type=int, default=None, help="rounds of every variant (default 3)")
    a = parser.parse_args()
    episodes = a.episodes if a.episodes is not None else (2 if a.quick else 10)
    rounds = a.rounds if a.rounds is not None else (1 if a.quick else 3)
    print(json.dumps(grid_section(episodes, rounds), indent=2))
