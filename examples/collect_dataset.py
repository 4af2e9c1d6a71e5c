"""Collect a small offline dataset, load it back with its integrity checks, and look at it.

    python examples/collect_dataset.py                       # scripted pursuers as the expert tier
    python examples/collect_dataset.py --policies runs/sac   # the stage-1 best policies (runs/sac/best)

It mixes two tiers (expert + random) in one call, saves atomically with a manifest and a dataset card,
and prints what stage 2 needs: the pursuer rows, the observation mean/std and the highest return.
"""

from __future__ import annotations

import argparse


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--policies", default=None, help="stage-1 run directory (default: scripted pursuers)")
    parser.add_argument("--out", default="out/example_dataset", help="dataset directory")
    parser.add_argument("--episodes", type=int, default=4, help="episodes per tier")
    parser.add_argument("--max-steps", type=int, default=300, help="episode truncation (steps of 0.5 s)")
    args = parser.parse_args()
    # imported after the arguments are read: --help answers without loading torch
    import numpy as np

    from mmots.data import load_dataset, read_manifest, select_rows
    from mmots.data.collect import CollectConfig, collect_to_disk

    expert = "expert" if args.policies else "expert=scripted"
    config = CollectConfig(
        policies=args.policies,
        episodes=args.episodes,
        mode="train",  # the paper collects in the stage-1 training setting
        seed=0,
        tiers=(expert, "random"),
        arena={"max_steps": args.max_steps},
    )
    manifest = collect_to_disk(config, args.out, overwrite=True, command="python examples/collect_dataset.py")
    print(
        f"wrote {args.out}: {manifest['episodes']} episodes, {manifest['steps']} steps, {manifest['bytes']} bytes"
    )
    print(f"collection speed: {manifest['collection']['joint_steps_per_s']} joint steps/s")

    ds = load_dataset(args.out)  # numpy format; refuses a corrupt or incomplete directory
    pursuers = select_rows(ds, role="pursuer")
    row = pursuers[0]
    print(
        f"first pursuer row: {row['agent_id']} of episode {row['episode_id']} ({row['tier']}), T = {row['length']}"
    )
    print(f"  observations {row['observations'].shape}, actions {row['actions'].shape}")
    print(
        f"  return-to-go at t=0: {row['returns_to_go'][0]} = sum of rewards {np.sum(row['rewards'], dtype=np.float64)}"
    )
    m = read_manifest(args.out)
    print(f"max pursuer return: {m['max_return']}; obs_mean[24] (target distance): {m['obs_mean'][24]:.1f} m")
    for tier, g in m["statistics"]["by_tier"].items():
        print(f"  {tier:6s} pursuers: return {g['return']['mean']:8.1f} ± {g['return']['std']:.1f}")
    print(f"dataset card: {args.out}/README.md")


if __name__ == "__main__":
    main()
