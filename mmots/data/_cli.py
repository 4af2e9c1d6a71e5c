"""``mmots collect``: roll policies out into an offline dataset directory; ``mmots dataset-info``: check one."""

from __future__ import annotations

import argparse
import json
import shlex
from typing import Any


def _value(text: str) -> Any:
    """``KEY=VALUE`` values are JSON when they parse (numbers, true/false, lists), else strings."""
    try:
        return json.loads(text)
    except ValueError:
        return text


def _arena(pairs: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise ValueError(f"arena: expected KEY=VALUE, got {pair!r}")
        out[key.strip()] = _value(value)
    return out


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "collect",
        help="roll policies out over seeded episodes into a datasets table (the offline dataset)",
        description="Roll the stage-1 policies (or scripted/random ones) out over seeded episodes and save one "
        "row per (episode, UAV) with returns-to-go, a manifest and a dataset card.",
    )
    p.add_argument("--policies", default=None, help="stage-1 run directory (train-sac output with best/)")
    p.add_argument("--out", required=True, help="dataset directory to write")
    p.add_argument("--episodes", type=int, default=100, help="seeded episodes per tier (default 100)")
    p.add_argument("--mode", default="train", choices=["train", "game"], help="episode mode (default train)")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    p.add_argument(
        "--tier",
        nargs="+",
        default=["expert"],
        metavar="TIER[=SPEC]",
        help="expert (POLICIES/best), medium (an earlier snapshot), random; or TIER=POLICY_SPEC, e.g. "
        "expert=scripted. Several give one mixed table (default: expert)",
    )
    p.add_argument(
        "--arena",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="ArenaConfig overrides, e.g. max_steps=500",
    )
    p.add_argument(
        "--evader", default=None, help="policy spec flying the evaders (default: the arena's behaviour)"
    )
    p.add_argument("--batch-episodes", type=int, default=8, help="episodes flown at once (default 8)")
    p.add_argument("--stochastic", action="store_true", help="sample SAC actions instead of tanh(mean)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset at --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run_collect)

    q = sub.add_parser("dataset-info", help="verify a dataset directory and print its manifest summary")
    q.add_argument("path", help="dataset directory")
    q.add_argument("--fast", action="store_true", help="skip the full checks (file sizes only)")
    q.set_defaults(func=run_info)


def command_line(args: argparse.Namespace) -> str:
    """The canonical ``mmots collect ...`` command that reproduces ``args`` (stored in the manifest)."""
    parts = ["mmots", "collect"]
    if args.policies is not None:
        parts += ["--policies", args.policies]
    parts += [
        "--out",
        args.out,
        "--episodes",
        str(args.episodes),
        "--mode",
        args.mode,
        "--seed",
        str(args.seed),
    ]
    parts += ["--tier", *args.tier]
    if args.arena:
        parts += ["--arena", *args.arena]
    if args.evader:
        parts += ["--evader", args.evader]
    parts += ["--batch-episodes", str(args.batch_episodes)]
    if args.stochastic:
        parts.append("--stochastic")
    return shlex.join(parts)


def run_collect(args: argparse.Namespace) -> int:
    from mmots.data.collect import CollectConfig, collect_to_disk

    config = CollectConfig(
        policies=args.policies,
        episodes=args.episodes,
        mode=args.mode,
        seed=args.seed,
        tiers=tuple(args.tier),
        arena=_arena(args.arena),
        evader=args.evader,
        batch_episodes=args.batch_episodes,
        stochastic=args.stochastic,
    )
    m = collect_to_disk(
        config, args.out, overwrite=args.overwrite, command=command_line(args), progress=not args.no_progress
    )
    print(_summary(m, args.out))
    return 0


def run_info(args: argparse.Namespace) -> int:
    from mmots.data.io import load_dataset, read_manifest

    load_dataset(args.path, verify=not args.fast)
    print(_summary(read_manifest(args.path), args.path))
    return 0


def _summary(m: dict[str, Any], path: str) -> str:
    c = m.get("collection", {})
    lines = [
        f"{path}: {m['episodes']} episodes, {m['rows']} rows, {m['steps']} steps ({m['joint_steps']} joint), "
        f"{m['bytes']} bytes",
        f"  content sha256 {m['content_sha256']}",
        f"  max pursuer return {m['max_return']}",
    ]
    if c.get("joint_steps_per_s"):
        lines.append(
            f"  collected at {c['joint_steps_per_s']} joint steps/s ({c.get('rollout_s')} s of rollouts)"
        )
    for role, g in m.get("statistics", {}).get("by_role", {}).items():
        r = g["return"]
        lines.append(
            f"  {role}: return {r['mean']:.1f} ± {r['std']:.1f}, captures/row {g['captures_per_row']:.2f}, "
            f"collision rate {100 * g['collision_rate']:.1f} %"
        )
    return "\n".join(lines)
