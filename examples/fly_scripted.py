"""Fly the scripted pursuers against each evader behaviour and save a Fig. 6-style trajectory plot.

    python examples/fly_scripted.py [--out runs/example_scripted]

Uses mmots as a library: an ArenaConfig, the shared batched episode loop and a scripted policy.
"""

import argparse
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/example_scripted", help="output folder for the PNG files")
    parser.add_argument("--episodes", type=int, default=20, help="seeded episodes per evader behaviour")
    args = parser.parse_args()
    # imported after the arguments are read: --help answers at once
    from mmots.envs import ArenaConfig, plot_trajectories
    from mmots.registry import load_policy
    from mmots.rollout import run_episodes

    out = Path(args.out)
    for evader in ("static", "avoid", "flee"):
        cfg = ArenaConfig(n_pursuers=3, mode="game", evader=evader, start="fig6", start_jitter=5.0)
        records = run_episodes(cfg, load_policy("scripted"), seeds=range(args.episodes), record=False)
        wins = sum(r.success for r in records)
        steps = [r.time_to_capture for r in records if r.success]
        mean = sum(steps) / len(steps) if steps else float("nan")
        print(f"{evader:6s}: captured {wins}/{len(records)}, mean time to capture {mean:.0f} steps")
        first = records[0]
        png = plot_trajectories(
            cfg,
            first.obstacles,
            first.positions,
            out / f"scripted_vs_{evader}.png",
            title=f"scripted pursuers vs '{evader}' evader: {first.outcome}",
            zoom_margin_m=25.0,
        )
        print(f"        wrote {png.resolve()}")


if __name__ == "__main__":
    main()
