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

Both sides use the stage-1 settings (``DEFAULT_SAC_KWARGS``: [64, 64], batch 256, one update per step)
after the same warm-up. ``stage1_s_per_10k_joint_steps`` is the manager's wall-clock per 10,000 joint steps.
"""

from __future__ import annotations

import statistics
import time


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


if __name__ == "__main__":
    import argparse
    import json

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer steps and rounds (a smoke check)")
    args = p.parse_args()
    print(json.dumps(run(quick=args.quick), indent=1))
