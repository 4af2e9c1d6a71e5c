"""Train MAIDT on an offline dataset and fly teams of two, three and four pursuers with it.

    python examples/train_dt.py --dataset runs/data --out runs/maidt [--steps 500]
    python examples/train_dt.py --demo [--out runs/example_maidt]   # no dataset: a small scripted one first

With ``--demo`` the two-pursuer dataset comes from the scripted pursuer (pursuit with lidar avoidance)
flying 16 game-mode episodes from the paper's jittered Fig. 6 starts; MAIDT learns 500 gradient steps on
it and then flies 2, 3 and 4 pursuers (decentralised: one context per pursuer, one batched forward pass
per step) from the same kind of starts on 20 other seeds, beside the random policy (a floor) and the
scripted teacher on the same episodes.

What to expect: it prints the dataset, the training progress (loss, steps/s, ETA; 20 lines), where it wrote
the model, and per team size the captures of each policy out of 20 with their Wilson 95 % intervals and how
MAIDT's other episodes ended, in this form:

    pursuers   MAIDT              random (a floor)   scripted (the teacher)
           2    7/20 [ 18%,  57%]  1/20 [  1%,  24%] 20/20 [ 84%, 100%] (MAIDT: 7 captured, 9 pursuers_crashed, 4 timeout)

The episodes are seeded, but the learned column may differ by an episode or two from one machine to another
(training rounds differently); what holds on any machine: MAIDT captures more often than random and less
often than its teacher, its other games ending in pursuer crashes or at the 300-step limit. It shows the machinery on a small dataset; it is not the paper's
experiment (``mmots reproduce --profile full``; Table 2 in the README).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

#: the demo's game: the paper's Fig. 6 starts, jittered by up to 5 m per coordinate
DEMO_ARENA = {"n_pursuers": 2, "mode": "game", "start": "fig6", "start_jitter": 5.0, "max_steps": 200}


def demo_dataset(episodes: int = 16):
    """A small two-pursuer dataset flown by the scripted pursuer; returns ``(table, stats, arena)``."""
    import numpy as np

    from mmots.data import rows_to_dataset
    from mmots.data.collect import episode_rows
    from mmots.registry import load_policy
    from mmots.rollout import run_episodes

    records = run_episodes(DEMO_ARENA, load_policy("scripted"), seeds=list(range(episodes)))
    rows = [
        row for e, r in enumerate(records) for row in episode_rows(r, e, "expert") if row["role"] == "pursuer"
    ]
    obs = np.concatenate([row["observations"] for row in rows]).astype(np.float64)
    stats = {
        "obs_mean": obs.mean(0),
        "obs_std": obs.std(0),
        "max_return": max(row["episode_return"] for row in rows),
    }
    caught = sum(r.success for r in records)
    print(f"dataset: {episodes} scripted episodes ({caught} captures), {len(rows)} pursuer rows")
    return rows_to_dataset(rows), stats, dict(DEMO_ARENA)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", help="dataset directory (mmots collection output)")
    parser.add_argument("--demo", action="store_true", help="collect a small scripted dataset instead")
    parser.add_argument("--out", default="runs/example_maidt", help="model directory to write")
    parser.add_argument("--steps", type=int, default=500, help="gradient steps (the paper: 5000)")
    parser.add_argument("--episodes", type=int, default=20, help="evaluation episodes per team size")
    parser.add_argument("--max-steps", type=int, default=300, help="evaluation episode length limit")
    args = parser.parse_args()
    if not args.dataset and not args.demo:
        parser.error("give --dataset DIR or --demo")
    if args.steps < 1 or args.episodes < 1 or args.max_steps < 1:
        parser.error("--steps, --episodes and --max-steps must be >= 1")
    # imported after the arguments are read: --help answers without loading torch
    from mmots._util import torch_threads
    from mmots.dt import DecisionTransformerPolicy, DTConfig, train_dt
    from mmots.eval.metrics import wilson_interval
    from mmots.registry import load_policy
    from mmots.rollout import run_episodes

    t0 = time.perf_counter()
    config = DTConfig(max_steps=args.steps, eval_steps=max(1, args.steps // 5))
    with torch_threads(1):  # one thread: several times faster than torch's default on a 2-core machine
        if args.demo:
            table, stats, arena = demo_dataset()
            result = train_dt(table, args.out, config, arena=arena, **stats)
        else:
            result = train_dt(args.dataset, args.out, config)
        print(
            f"trained {result.steps} steps in {result.wall_s:.0f} s ({result.steps_per_s:.1f} steps/s); "
            f"held-out loss {result.eval_loss:.4f}"
        )
        print(f"wrote the model to {result.path} (loss curve: {Path(result.path) / 'loss_curve.png'})")

        policy = DecisionTransformerPolicy.from_pretrained(result.path)
        arena = dict(policy.meta.arena) or {"mode": "game"}
        seeds = list(range(1000, 1000 + args.episodes))  # never the training episodes' seeds
        print(
            f"captures in {args.episodes} episodes of at most {args.max_steps} steps per team size "
            "(the same episodes for each; Wilson 95 % interval):"
        )
        print(f"  {'pursuers':>8}   {'MAIDT':<18} {'random (a floor)':<18} {'scripted (the teacher)':<18}")
        flyers = {"MAIDT": policy, "random": load_policy("random"), "scripted": load_policy("scripted")}
        for n in (2, 3, 4):
            cfg = {**arena, "mode": "game", "n_pursuers": n, "n_evaders": 1, "max_steps": args.max_steps}
            said, ends = [], {}
            for name, flyer in flyers.items():
                records = run_episodes(cfg, flyer, seeds=seeds, record=False)
                k = sum(r.success for r in records)
                low, high = wilson_interval(k, len(records))
                said.append(f"{k:2d}/{len(records)} [{low:4.0%}, {high:4.0%}]")
                if name == "MAIDT":
                    for r in records:
                        ends[r.outcome] = ends.get(r.outcome, 0) + 1
            why = ", ".join(f"{v} {k}" for k, v in sorted(ends.items()))
            print(f"  {n:8d}   {said[0]:<18} {said[1]:<18} {said[2]:<18} (MAIDT: {why})")
    print(f"done in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
