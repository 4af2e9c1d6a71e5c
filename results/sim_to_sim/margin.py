"""Does the default flight lose pursuers on the 3-D backend because its radar filter assumes exact kinematics?

    python results/sim_to_sim/margin.py [--margins 0.01 1 2 3] [--episodes 20] [--backend mujoco]
                                        [--out results/sim_to_sim/margin.csv]

The radar filter of the default flight (``mmots.safety.RadarFiltered``) keeps the teammates' predicted unicycle
states ``safe_distance + uav_radius + margin_m`` apart, with ``margin_m = 0.01`` m: enough for the 2-D
arena, whose bodies move exactly as predicted. On the 3-D backend the bodies lag the unicycle setpoint by the
tracking error (``diagnose.py``). This flies the default flight's models (team MAIDT of pipeline seed 0) behind
the filter with larger ``margin_m`` on the 4-pursuer cells of Table 2 (protocol seed 0, the protocol's first
``--episodes`` episodes of each cell) and writes success, clean capture and pursuers lost to a teammate per
episode for each margin and cell. ``--margins``' first value is the shipped one.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import sys
from pathlib import Path

from mmots.eval.default_flight import models_dir
from mmots.eval.grid import evaluate_cell
from mmots.eval.protocol import Protocol
from mmots.registry import load_policy
from mmots.safety.radar import RadarFilterConfig, RadarFiltered


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--margins", type=float, nargs="+", default=[0.01, 1.0, 2.0, 3.0])
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--backend", default="mujoco")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)

    protocol = Protocol(episodes=args.episodes)
    inner = load_policy(f"team:{models_dir() / 'maidt-team-seed0'}")
    rows = []
    for margin in args.margins:
        policy = RadarFiltered(inner, dataclasses.replace(RadarFilterConfig(), margin_m=margin))
        for cd in (6.0, 7.0, 8.0):
            cell = evaluate_cell(policy, protocol, cd, 4, backend=args.backend)
            n = len(cell.outcomes)
            row = {
                "backend": args.backend,
                "margin_m": margin,
                "capture_distance_m": cd,
                "n_pursuers": 4,
                "episodes": n,
                "success_rate": sum(o.success for o in cell.outcomes) / n,
                "clean_capture_rate": sum(o.success and o.pursuers_crashed == 0 for o in cell.outcomes) / n,
                "lost_uav_per_episode": sum((o.crash_causes or {}).get("uav", 0) for o in cell.outcomes) / n,
                "lost_per_episode": sum(o.pursuers_crashed for o in cell.outcomes) / n,
            }
            rows.append(row)
            print(
                f"margin {margin:5.2f} m  {cd:g} m x 4: success {row['success_rate']:.2f}  clean "
                f"{row['clean_capture_rate']:.2f}  lost to a teammate {row['lost_uav_per_episode']:.2f}/episode",
                flush=True,
            )
    if args.out:
        with open(args.out, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
