"""What the collision shield costs per action: the policy alone and the policy behind the shield, same run.

Flies one Table 2 cell (Fig. 6 starts, ``avoid`` evader) twice on the same seeded episodes: the policy
alone, then ``Shielded(policy)``, timing every ``act`` call (one call = every pursuer slot of every
episode). Reports milliseconds per call and per slot action of the policy, of the shield's filter and of
both, the fraction of slot decisions the shield changed and by how much (Euclidean distance in the action
box, over the changed ones), and the cell's outcome, as JSON.

    python results/shield/shield_perf.py --policy dt:results/models/maidt-seed0 --episodes 20
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

from mmots.eval.grid import outcome_from_record
from mmots.eval.metrics import cell_metrics
from mmots.eval.protocol import Protocol
from mmots.policy import Policy
from mmots.registry import load_policy
from mmots.rollout import run_episodes
from mmots.safety import ShieldConfig, Shielded
from mmots.util import torch_threads


class _Timed(Policy):
    """Times ``act`` of the wrapped policy (seconds per call, and the slots of each call)."""

    def __init__(self, inner: Policy):
        self.inner, self.name = inner, inner.name
        self.calls: list[tuple[float, int]] = []

    def reset(self, agent_ids, rng=None):
        self.inner.reset(agent_ids, rng)

    def observe(self, rewards, dones):
        self.inner.observe(rewards, dones)

    def act(self, obs, infos=None):
        t0 = time.perf_counter()
        out = self.inner.act(obs, infos)
        self.calls.append((time.perf_counter() - t0, len(obs)))
        return out


class _TimedShield(Shielded):
    """A :class:`Shielded` that also times its filter alone."""

    def __init__(self, policy: Policy, config: ShieldConfig | None = None):
        super().__init__(policy, config)
        self.filter_calls: list[float] = []
        self.changes: list[float] = []

    def filter(self, obs, proposed, infos=None):
        t0 = time.perf_counter()
        out = super().filter(obs, proposed, infos)
        self.filter_calls.append(time.perf_counter() - t0)
        delta = np.hypot(*(out - np.clip(proposed, -1.0, 1.0)).T)
        self.changes += delta[delta > 0].tolist()
        return out


def _fly(policy: Policy, protocol: Protocol, cd: float, n: int) -> dict[str, Any]:
    cfg = protocol.arena_config(cd, n)
    specs = protocol.episode_specs(n)
    t0 = time.perf_counter()
    recs = run_episodes(
        cfg, policy, [s.seed for s in specs], options=[s.options for s in specs], record=False
    )
    wall = time.perf_counter() - t0
    m = cell_metrics([outcome_from_record(r, cfg.dt) for r in recs])
    return {
        "wall_s": round(wall, 2),
        "success_rate": m.success_rate,
        "collision_rate": m.collision_rate,
        "mean_time_to_capture_s": m.mean_time_to_capture_s,
    }


def _ms(seconds: list[float], slots: list[int]) -> dict[str, float]:
    s, k = np.asarray(seconds), np.asarray(slots)
    return {
        "ms_per_call": round(1e3 * float(s.mean()), 3),
        "ms_per_slot_action": round(1e3 * float(s.sum() / k.sum()), 4),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", required=True, help="KIND:PATH of the inner policy")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=500, help="protocol seed (default 500, a development seed)")
    ap.add_argument("--capture-distance", type=float, default=8.0)
    ap.add_argument("--pursuers", type=int, default=4)
    ap.add_argument("--mode", default="search", help="the shield's mode: search (default) or backup")
    ap.add_argument("--out", default=None, help="write the JSON report here too")
    args = ap.parse_args(argv)
    protocol = Protocol(episodes=args.episodes, seed=args.seed)
    report: dict[str, Any] = {"policy": args.policy, "episodes": args.episodes, "seed": args.seed}
    report["cell"] = [args.capture_distance, args.pursuers]
    with torch_threads(1):
        plain = _Timed(load_policy(args.policy))
        report["unshielded"] = _fly(plain, protocol, args.capture_distance, args.pursuers)
        report["unshielded"].update(_ms(*zip(*plain.calls)))
        inner = _Timed(load_policy(args.policy))
        shield = _TimedShield(inner, ShieldConfig(mode=args.mode))
        report["shielded"] = _fly(shield, protocol, args.capture_distance, args.pursuers)
        slots = [k for _, k in inner.calls]
        report["shielded"]["policy"] = _ms([t for t, _ in inner.calls], slots)
        report["shielded"]["filter"] = _ms(shield.filter_calls, slots)
        report["shielded"]["policy_plus_filter"] = _ms(
            [t + f for (t, _), f in zip(inner.calls, shield.filter_calls)], slots
        )
        report["shielded"]["intervention_rate"] = shield.interventions / max(shield.decisions, 1)
        report["shielded"]["mean_action_change"] = float(np.mean(shield.changes)) if shield.changes else 0.0
        report["shielded"]["mode"] = args.mode
    text = json.dumps(report, indent=1)
    print(text)
    if args.out:
        from mmots.util import atomic_write_text

        atomic_write_text(args.out, text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
