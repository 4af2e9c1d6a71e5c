"""Parameter sharing against independent learners: joint env steps/s of one shared SAC vs MAISAC.

    python benchmarks/perf_shared.py [--quick]        # or: python benchmarks/perf.py --sections shared

Both learn on the stage-1 arena (train mode, 2 v 2) with the stage-1 settings (``DEFAULT_SAC_KWARGS``:
[64, 64], batch 256, one gradient step per transition, so the same number of gradient steps per joint
step), in the same process, after the same warm-up, in alternating rounds so that a changing load on the
shared machine hits both alike. The figure is **joint environment steps per second** (what a budget in
environment steps costs); ``time`` is this process's CPU time (single-threaded), the wall-clock ratio is
reported beside it. The ratio is the median over rounds of ``shared / maisac``.

What differs per joint step: MAISAC samples the 2 actions with 2 actor calls of batch 1 and stores and
trains each learner separately; the shared learner (the same lock-step loop, ``sharing="shared"``) samples
both with one call of batch 2 and stores both transitions in one replay buffer of 2 columns.
"""

from __future__ import annotations

import statistics
import time


def run(quick: bool = False) -> dict[str, float]:
    """Measure and return ``{metric: value}`` (see the module docstring)."""
    from mmots.envs import pursuit_evasion_v0
    from mmots.marl import DEFAULT_SAC_KWARGS, MultiAgentSAC
    from mmots.util import set_torch_threads

    set_torch_threads(1)
    kw = {**DEFAULT_SAC_KWARGS, "learning_starts": 300, "buffer_size": 50_000}
    steps = 200 if quick else 1000
    rounds = 2 if quick else 5
    arena = {"mode": "train", "n_pursuers": 2, "n_evaders": 2}
    warm = kw["learning_starts"] + 50

    maisac = MultiAgentSAC(pursuit_evasion_v0.parallel_env(**arena), sac_kwargs=kw, seed=0)
    maisac.learn(total_timesteps=warm)  # warm-up: buffers filled, training begun
    shared = MultiAgentSAC(pursuit_evasion_v0.parallel_env(**arena), sac_kwargs=kw, seed=0, sharing="shared")
    shared.learn(total_timesteps=warm)

    rates: dict[str, list[float]] = {k: [] for k in ("m_cpu", "m_wall", "s_cpu", "s_wall")}
    for _ in range(rounds):
        c, t = time.process_time(), time.perf_counter()
        maisac.learn(total_timesteps=maisac.num_timesteps + steps, reset_num_timesteps=False)
        rates["m_cpu"].append(steps / (time.process_time() - c))
        rates["m_wall"].append(steps / (time.perf_counter() - t))
        c, t = time.process_time(), time.perf_counter()
        shared.learn(total_timesteps=shared.num_timesteps + steps)
        rates["s_cpu"].append(steps / (time.process_time() - c))
        rates["s_wall"].append(steps / (time.perf_counter() - t))
    med = {k: statistics.median(v) for k, v in rates.items()}
    ratio = statistics.median(s / m for s, m in zip(rates["s_cpu"], rates["m_cpu"], strict=True))
    ratio_wall = statistics.median(s / m for s, m in zip(rates["s_wall"], rates["m_wall"], strict=True))
    return {
        "shared_joint_steps_per_s": med["s_cpu"],
        "maisac_joint_steps_per_s": med["m_cpu"],
        "shared_vs_maisac_ratio": ratio,
        "shared_vs_maisac_ratio_wall": ratio_wall,
        "shared_s_per_10k_joint_steps": 10_000 / med["s_cpu"],
        "maisac_s_per_10k_joint_steps": 10_000 / med["m_cpu"],
        "shared_vs_maisac_rounds": float(rounds),
    }


if __name__ == "__main__":
    import argparse
    import json

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer steps and rounds (a smoke check)")
    args = p.parse_args()
    print(json.dumps(run(quick=args.quick), indent=1))
