"""Train MAIDT on an offline dataset and fly a team of four pursuers with it.

    python examples/train_dt.py --dataset runs/data --out runs/maidt [--steps 500]
    python examples/train_dt.py --demo --out /tmp/maidt      # no dataset: collect a small scripted one first

With ``--demo`` the two-pursuer dataset comes from the scripted pursuer (pursuit with lidar avoidance)
flying a few short game-mode episodes, so the whole example runs in about a minute on the 2-core CPU.
The model is then flown by 2, 3 and 4 pursuers (decentralised: one context per pursuer, one batched
forward pass per step) and the success rate of each team is printed.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mmots.dt import DecisionTransformerPolicy, DTConfig, train_dt
from mmots.rollout import run_episodes


def demo_dataset(episodes: int = 8, max_steps: int = 200):
    """A small two-pursuer dataset flown by the scripted pursuer; returns ``(table, stats, arena)``."""
    from mmots.data import rows_to_dataset
    from mmots.data.collect import episode_rows
    from mmots.registry import load_policy

    arena = {"n_pursuers": 2, "mode": "game", "max_steps": max_steps}
    records = run_episodes(arena, load_policy("scripted"), seeds=list(range(episodes)))
    rows = [
        row for e, r in enumerate(records) for row in episode_rows(r, e, "expert") if row["role"] == "pursuer"
    ]
    obs = np.concatenate([row["observations"] for row in rows]).astype(np.float64)
    stats = {
        "obs_mean": obs.mean(0),
        "obs_std": obs.std(0),
        "max_return": max(row["episode_return"] for row in rows),
    }
    return rows_to_dataset(rows), stats, arena


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", help="dataset directory (mmots collection output)")
    parser.add_argument("--demo", action="store_true", help="collect a small scripted dataset instead")
    parser.add_argument("--out", required=True, help="model directory to write")
    parser.add_argument("--steps", type=int, default=500, help="gradient steps (the paper: 5000)")
    parser.add_argument("--episodes", type=int, default=10, help="evaluation episodes per team size")
    parser.add_argument("--max-steps", type=int, default=300, help="evaluation episode length limit")
    args = parser.parse_args()
    if not args.dataset and not args.demo:
        parser.error("give --dataset DIR or --demo")

    config = DTConfig(max_steps=args.steps, eval_steps=max(1, args.steps // 5))
    if args.demo:
        table, stats, arena = demo_dataset()
        result = train_dt(table, args.out, config, arena=arena, **stats)
    else:
        result = train_dt(args.dataset, args.out, config)
    print(f"trained {result.steps} steps in {result.wall_s:.0f} s: eval_loss {result.eval_loss:.4f}")
    print(
        f"loss curve: {Path(result.path) / 'loss_curve.png'}; TensorBoard: {Path(result.path) / 'tensorboard'}"
    )

    policy = DecisionTransformerPolicy.from_pretrained(result.path)
    arena = dict(policy.meta.arena) or {"mode": "game"}
    for n in (2, 3, 4):
        cfg = {**arena, "mode": "game", "n_pursuers": n, "n_evaders": 1, "max_steps": args.max_steps}
        records = run_episodes(cfg, policy, seeds=list(range(1000, 1000 + args.episodes)))
        rate = np.mean([r.success for r in records])
        print(f"{n} pursuers: success {rate:.0%} over {len(records)} episodes")


if __name__ == "__main__":
    main()
