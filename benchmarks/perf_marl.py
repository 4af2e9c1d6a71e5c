"""Manager overhead: SAC learners inside ``MultiAgentSAC`` against the same SB3 ``SAC`` learning alone.

    python benchmarks/perf_marl.py [--quick]

Peer: one SB3 ``SAC`` with the same settings learning with its own ``learn()`` on the per-agent view
``mmots.envs.SingleAgentView`` (pursuer_0 learns, pursuer_1 flown by a constant policy, static evaders),
measured in the same process, interleaved with the manager in alternating rounds so that a changing
load on the shared machine hits both alike. The manager runs 2 learners on one joint env, so each
joint step costs two learners' work; the compared figure is **env steps per second per learner**::

    manager: n_learners * joint_steps / time        alone: steps / time
    manager_overhead_ratio = manager / alone        (target >= 0.95)

``time`` is this process's CPU time (everything runs single-threaded in one process), which other jobs on
a shared machine barely disturb; the wall-clock ratio is reported beside it (``..._wall``).

Old loop against new (``--against SRC``): the stage-1 loop of another source tree (e.g. ``git worktree add
/tmp/base main``; ``SRC`` is its root, put first on ``PYTHONPATH``) against this one's, both sharing
modes, in fresh single-threaded processes that alternate tree by tree (the order flips every repeat),
each timing ``steps`` joint steps after the same warm-up by its CPU time. Medians over ``--repeats``
processes per tree and mode, and ``new / old`` ratios (target >= 0.95), go to ``--out``::

    python benchmarks/perf_marl.py --against /tmp/base --repeats 5 --out results/perf_marl.json

Both sides use the stage-1 settings (``DEFAULT_SAC_KWARGS``: [64, 64], batch 256, one update per step)
after the same warm-up. ``stage1_s_per_10k_joint_steps`` is the manager's wall-clock per 10,000 joint steps.
"""

from __future__ import annotations

import statistics
import time
from typing import Any


def _settings(quick: bool) -> tuple[dict, int, int]:
    from mmots.marl import DEFAULT_SAC_KWARGS

    kw = {**DEFAULT_SAC_KWARGS, "learning_starts": 300, "buffer_size": 50_000}
    steps = 300 if quick else 1500
    rounds = 2 if quick else 3
    return kw, steps, rounds


def run(quick: bool = False) -> dict[str, float]:
    """Measure and return ``{metric: value}`` (see the module docstring)."""
    from stable_baselines3 import SAC

    from mmots.envs import SingleAgentView, pursuit_evasion_v0
    from mmots.marl import MultiAgentSAC
    from mmots.marl.normalize import normalizer_policy_kwargs, scaling_from_space
    from mmots.policy import ConstantPolicy
    from mmots.util import set_torch_threads

    set_torch_threads(1)
    kw, steps, rounds = _settings(quick)
    arena = {"mode": "train", "n_pursuers": 2, "n_evaders": 2}

    team = MultiAgentSAC(pursuit_evasion_v0.parallel_env(**arena), sac_kwargs=kw, seed=0)
    team.learn(total_timesteps=kw["learning_starts"] + 50)  # warm-up: buffers filled, training begun

    view = SingleAgentView(agent="pursuer_0", others={"pursuer": ConstantPolicy((0.0, 0.0))}, **arena)
    kw_alone = dict(kw)
    pk = dict(kw_alone.pop("policy_kwargs"))
    offset, scale = scaling_from_space(view.observation_space)
    pk.update(normalizer_policy_kwargs(offset, scale))
    alone = SAC("MlpPolicy", view, policy_kwargs=pk, device="cpu", seed=0, **kw_alone)
    alone.learn(total_timesteps=kw["learning_starts"] + 50)

    n = len(team.learner_ids)
    rates: dict[str, list[float]] = {k: [] for k in ("mgr_cpu", "mgr_wall", "alone_cpu", "alone_wall")}
    for _ in range(rounds):
        c, t = time.process_time(), time.perf_counter()
        team.learn(total_timesteps=team.num_timesteps + steps, reset_num_timesteps=False)
        rates["mgr_cpu"].append(n * steps / (time.process_time() - c))
        rates["mgr_wall"].append(n * steps / (time.perf_counter() - t))
        c, t = time.process_time(), time.perf_counter()
        alone.learn(total_timesteps=steps, reset_num_timesteps=False)
        rates["alone_cpu"].append(steps / (time.process_time() - c))
        rates["alone_wall"].append(steps / (time.perf_counter() - t))
    med = {k: statistics.median(v) for k, v in rates.items()}
    return {
        # CPU time of this (single-threaded) process: robust to other jobs on the shared machine
        "manager_steps_per_s_per_learner": med["mgr_cpu"],
        "alone_sac_steps_per_s": med["alone_cpu"],
        "manager_overhead_ratio": med["mgr_cpu"] / med["alone_cpu"],
        "manager_overhead_ratio_wall": med["mgr_wall"] / med["alone_wall"],
        "stage1_joint_steps_per_s": med["mgr_cpu"] / n,
        "stage1_s_per_10k_joint_steps": 10_000 * n / med["mgr_cpu"],
        "stage1_s_per_10k_joint_steps_wall": 10_000 * n / med["mgr_wall"],
    }


def _loop_rate(sharing: str, steps: int) -> dict[str, float]:
    """Joint steps/s (CPU and wall) of the stage-1 loop of whichever ``mmots`` is on the path."""
    import importlib

    import torch

    from mmots.envs import pursuit_evasion_v0
    from mmots.marl import DEFAULT_SAC_KWARGS, MultiAgentSAC

    torch.set_num_threads(1)  # as mmots.util.set_torch_threads(1), which an older tree may not have
    kw = {**DEFAULT_SAC_KWARGS, "learning_starts": 300, "buffer_size": 50_000}
    env = pursuit_evasion_v0.parallel_env(mode="train", n_pursuers=2, n_evaders=2)
    try:  # an older tree, whose shared learner is a class of its own (mmots.marl.shared.SharedSAC)
        old_shared: Any = importlib.import_module("mmots.marl.shared").SharedSAC
    except ImportError:
        old_shared = None
    if sharing == "shared" and old_shared is not None:
        run: Any = old_shared(env, sac_kwargs=kw, seed=0)
    else:
        extra = {"sharing": sharing} if sharing == "shared" else {}
        run = MultiAgentSAC(env, sac_kwargs=kw, seed=0, **extra)
    run.learn(total_timesteps=kw["learning_starts"] + 50)  # warm-up: buffers filled, training begun
    c, t = time.process_time(), time.perf_counter()
    run.learn(total_timesteps=run.num_timesteps + steps)
    return {"cpu": steps / (time.process_time() - c), "wall": steps / (time.perf_counter() - t)}


def compare(against: str, repeats: int = 5, steps: int = 1000) -> dict[str, Any]:
    """The old-against-new measurement (see the module docstring); returns ``{metric: value}``."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    here = Path(__file__).resolve()
    trees = {"old": str(Path(against).resolve()), "new": str(here.parents[1])}
    rates: dict[str, list[float]] = {}
    for r in range(repeats):
        for sharing in ("independent", "shared"):
            for name in ("old", "new") if r % 2 == 0 else ("new", "old"):
                env = {**os.environ, "PYTHONPATH": trees[name], "OMP_NUM_THREADS": "1"}
                cmd = [sys.executable, str(here), "--child", sharing, "--steps", str(steps)]
                out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout
                got = json.loads(out.strip().splitlines()[-1])
                for clock in ("cpu", "wall"):
                    rates.setdefault(f"{name}_{sharing}_{clock}", []).append(got[clock])
    med = {k: statistics.median(v) for k, v in rates.items()}
    res: dict[str, Any] = {}
    for sharing in ("independent", "shared"):
        res[f"old_{sharing}_joint_steps_per_s"] = med[f"old_{sharing}_cpu"]
        res[f"new_{sharing}_joint_steps_per_s"] = med[f"new_{sharing}_cpu"]
        res[f"new_vs_old_{sharing}_ratio"] = med[f"new_{sharing}_cpu"] / med[f"old_{sharing}_cpu"]
        res[f"new_vs_old_{sharing}_ratio_wall"] = med[f"new_{sharing}_wall"] / med[f"old_{sharing}_wall"]
    res["per_process"] = {k: [round(x, 2) for x in v] for k, v in rates.items()}
    res["repeats"] = repeats
    res["steps"] = steps
    return res


if __name__ == "__main__":
    import argparse
    import json
    import os
    import platform
    import sys

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer steps and rounds (a smoke check)")
    p.add_argument("--against", metavar="SRC", help="time this tree's stage-1 loop against SRC's")
    p.add_argument("--repeats", type=int, default=5, help="processes per tree and sharing mode (--against)")
    p.add_argument("--steps", type=int, default=1000, help="timed joint steps per process (--against)")
    p.add_argument("--out", help="JSON output path (--against)")
    p.add_argument("--child", choices=("independent", "shared"), help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        print(json.dumps(_loop_rate(args.child, args.steps)))
    elif args.against:
        started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        load_before = os.getloadavg()
        results = compare(args.against, args.repeats, args.steps)
        meta = {
            "command": " ".join(["python", "benchmarks/perf_marl.py", *sys.argv[1:]]),
            "started_utc": started,
            "machine": platform.platform(),
            "cpus": os.cpu_count(),
            "load_average_before": load_before,
            "load_average_after": os.getloadavg(),
            "clock": "joint steps per second of process CPU time (single-threaded), medians over processes",
            "old": "the --against tree",
            "new": "this tree",
        }
        text = json.dumps(
            {
                "results": results,
                "targets": {"new_vs_old_independent_ratio": 0.95, "new_vs_old_shared_ratio": 0.95},
                "meta": meta,
            },
            indent=2,
        )
        if args.out:
            from pathlib import Path

            Path(args.out).write_text(text + "\n")
        print(text)
    else:
        print(json.dumps(run(quick=args.quick), indent=1))
