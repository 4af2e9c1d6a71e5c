"""Why the 3-D numbers differ from the 2-D ones: tracking error, attitude, rotor saturation, lidar differences.

    python results/sim_to_sim/diagnose.py [--policies default scripted team:... sac:...] [--episodes 20]
                                          [--backends mujoco mujoco:wind_speed=3,wind_gust=1] [--out FILE.csv]

Flies each policy closed-loop on the 3-D backend over the protocol's first ``--episodes`` episodes of the
8 m x 4 pursuers cell (protocol seed 0, the Table 2 protocol otherwise) and records, on every step of every
flying UAV: the horizontal distance between the body and the 2-D setpoint its actions drive (tracking error,
m), the heading error to the setpoint (rad), the tilt (rad) and the share of steps at the controller's tilt limit
(within 0.01 rad of ``max_tilt_rad``), the share of steps that end with a rotor at 0 or at full thrust
(saturation), and the largest difference between the 3-D lidar (mj_multiRay) and the 2-D lidar at the same pose
(m) with the share of beams off by more than 0.1 m; and, of the policy, the share of steps whose yaw action is at
95 % of its limit or more (bang-bang turning). Prints medians and 95th percentiles and writes them as CSV.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from mmots.envs import backends
from mmots.envs.mujoco.arena import MujocoArena
from mmots.eval.protocol import Protocol
from mmots.registry import load_policy
from mmots.rollout import run_episodes


class RecordingArena(MujocoArena):
    """A :class:`MujocoArena` that keeps the per-step diagnostics of its flying bodies."""

    def __init__(self, *args: Any, **kw: Any) -> None:
        super().__init__(*args, **kw)
        self.log: dict[str, list[float]] = {
            "track": [],
            "heading": [],
            "tilt": [],
            "saturated": [],
            "tilt_limited": [],
            "yaw_full": [],
            "lidar": [],
            "lidar_off": [],
        }

    def _advance(self, es: np.ndarray, act: np.ndarray, stack: Any, sids: np.ndarray) -> None:
        super()._advance(es, act, stack, sids)
        flying = np.zeros((self.n, self.m), dtype=bool)
        flying[es] = self.alive[es]
        d = np.linalg.norm(self.pos - self.ref_pos, axis=2)[flying]
        dpsi = np.abs((self.heading - self.ref_heading + math.pi) % (2 * math.pi) - math.pi)[flying]
        q = self._qpos.reshape(self.n, self.m, 7)[flying]
        tilt = np.arccos(np.clip(1.0 - 2.0 * (q[:, 4] ** 2 + q[:, 5] ** 2), -1.0, 1.0))
        thrust = self.rotor_thrust.reshape(self.n, self.m, 4)[flying]
        sat = ((thrust <= 1e-9) | (thrust >= self.quad.max_thrust_n - 1e-9)).any(axis=1)
        self.log["track"] += d.tolist()
        self.log["heading"] += dpsi.tolist()
        self.log["tilt"] += tilt.tolist()
        self.log["saturated"] += sat.astype(float).tolist()
        yaw = np.zeros((self.n, self.m))
        yaw[es] = act[..., 1]
        self.log["yaw_full"] += (np.abs(yaw[flying]) >= 0.95).astype(float).tolist()
        self.log["tilt_limited"] += (tilt >= self.settings.max_tilt_rad - 0.01).astype(float).tolist()

    def _sense(self, es: np.ndarray, rows: np.ndarray, mat: np.ndarray) -> None:
        flat = mat[:, :24].copy()  # the 2-D lidar at the same poses (the shared code cast it)
        super()._sense(es, rows, mat)
        if self.num_steps[es].min() > 0:
            diff = np.abs(mat[:, :24] - flat)
            self.log["lidar"] += diff.max(axis=1).tolist()
            self.log["lidar_off"] += (diff > 0.1).mean(axis=1).tolist()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--policies",
        nargs="+",
        default=[
            "default",
            "scripted",
            "team:results/models/maidt-team-seed0",
            "sac:results/models/sac-experts-seed0/best",
        ],
    )
    ap.add_argument("--backends", nargs="+", default=["mujoco", "mujoco:wind_speed=3,wind_gust=1"])
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)

    protocol = Protocol(episodes=args.episodes)
    cfg = protocol.arena_config(8.0, 4)
    specs = protocol.episode_specs(4)
    rows = []
    for spec in args.backends:
        name, settings = backends.parse_backend(spec)
        from mmots.envs.mujoco import MujocoConfig

        made: list[RecordingArena] = []

        def make(
            config: Any, n: int, backend: str | None = None, settings: Any = settings, made: list[Any] = made
        ) -> RecordingArena:
            arena = RecordingArena(config, n, MujocoConfig.from_settings(settings))
            made.append(arena)
            return arena

        for pol in args.policies:
            made.clear()
            import mmots.rollout as rollout

            saved, rollout.make_arena = rollout.make_arena, make  # type: ignore[assignment]
            try:
                recs = run_episodes(
                    cfg,
                    load_policy(pol),
                    [s.seed for s in specs],
                    options=[s.options for s in specs],
                    record=False,
                )
            finally:
                rollout.make_arena = saved  # type: ignore[assignment]
            log = made[0].log
            row: dict[str, Any] = {"backend": spec, "policy": pol, "episodes": len(recs)}
            row["success_rate"] = float(np.mean([r.success for r in recs]))
            for key in ("track", "heading", "tilt", "lidar"):
                v = np.asarray(log[key])
                row[f"{key}_median"] = float(np.median(v)) if len(v) else math.nan
                row[f"{key}_p95"] = float(np.percentile(v, 95)) if len(v) else math.nan
                row[f"{key}_max"] = float(v.max()) if len(v) else math.nan
            row["saturated_share"] = float(np.mean(log["saturated"]))
            row["yaw_action_full_share"] = float(np.mean(log["yaw_full"]))
            row["tilt_limited_share"] = float(np.mean(log["tilt_limited"]))
            row["lidar_beams_off_share"] = float(np.mean(log["lidar_off"])) if log["lidar_off"] else math.nan
            rows.append(row)
            print(
                f"{spec:36s} {pol:45s} success {row['success_rate']:.2f} | tracking median {row['track_median']:.3f} "
                f"p95 {row['track_p95']:.3f} m | heading p95 {row['heading_p95']:.3f} rad | tilt p95 "
                f"{row['tilt_p95']:.3f} rad (at the limit {row['tilt_limited_share']:.3f}) | saturated "
                f"{row['saturated_share']:.3f} | full yaw action {row['yaw_action_full_share']:.3f} | lidar diff p95 "
                f"{row['lidar_p95']:.2e} max {row['lidar_max']:.2e} m (beams off by > 0.1 m "
                f"{row['lidar_beams_off_share']:.4f})",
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
