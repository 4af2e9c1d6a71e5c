"""Collect the offline dataset: roll policies out over seeded episodes and keep every UAV's trajectory.

The paper (Sec. 3.1, Algorithm 1 line 16) rolls the stage-1 optimal policy pi* out in the training
environment and saves every trajectory tau_i (eq. 19). :func:`collect` does that with the one episode
loop of the project, :func:`mmots.rollout.run_episodes`, and writes one row per (episode, agent)
(pursuers *and* evaders; stage 2 selects ``role == "pursuer"``).

**Tiers** (the quality labels of D4RL/Minari datasets), chosen with ``tiers``; several in one call give one
mixed table, tier after tier, every tier on the *same* seeded episodes (so tiers are directly comparable):

- ``expert``: the stage-1 best policies, ``POLICIES/best/`` (pi*, the highest total training reward);
- ``medium``: an earlier snapshot of the same run. Rule: among the complete snapshots of the run
  (``POLICIES/checkpoints/epNNNNNN/`` and ``POLICIES/final/``, excluding the best episode itself), the one
  whose training total reward, averaged over the :data:`MEDIUM_WINDOW` episodes that end at it
  (``episodes.csv``), is nearest **half the best total reward**; ties go to the earlier snapshot. Without
  ``episodes.csv`` the middle snapshot (by episode) is taken. The chosen snapshot is in the manifest;
- ``random``: uniform random actions (:class:`mmots.policy.RandomPolicy`).

A tier can name its policy explicitly as ``TIER=SPEC`` (any :func:`mmots.registry.load_policy` spec, e.g.
``expert=scripted`` or ``medium=sac:runs/s0/checkpoints/ep000050``).

**Episodes**: ``mode="train"`` is the paper's collection setting (the stage-1 arena: 2 pursuers, 2 static
evaders, respawn on capture, a collision resets, 3000 steps); ``mode="game"`` is the evaluation game
(one evader, flown by its behaviour, the first capture ends the episode). The arena is the stage-1 run's
own (``POLICIES/config.json``) with ``arena`` overrides on top. Episode ``k`` resets with seed
:func:`collection_seed` ``(seed, k)``, a stream disjoint from stage 1's training seeds. The manifest's
recipe records each episode's obstacle layout (``layouts``: every distinct one; ``episode_layouts[k]``: the
index of the layout of the episodes reset with ``episode_seeds[k]``, every tier's), which a random layout
(``cluttered_random``) draws anew from every seed.

Reproducibility: the same :class:`CollectConfig` and policy files give a bit-identical table (same content
SHA-256). Stochastic policies draw from a generator seeded by ``(seed, tier, batch)``, so ``batch_episodes``
is part of the recipe; so it is for a deterministic SAC tier too, whose batched forward pass rounds differently
for another batch size (on the committed experts, 24 observations flown one by one or at once: actions up
to 6e-7 apart; the episodes then drift apart): the manifest records it.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import datasets
import numpy as np

from mmots._fs import releases_locks, tree_sha256
from mmots._util import progress_bar, torch_threads
from mmots.data.config import CollectConfig, parse_tier
from mmots.data.io import check_out_path, save_dataset
from mmots.data.schema import make_row, rows_to_dataset
from mmots.envs.config import STAGE1_ARENA
from mmots.marl import outputs  # the train-sac directory, read through its functions

#: training episodes averaged (ending at a snapshot) to score it for the medium tier
MEDIUM_WINDOW = 5
_DATA_STREAM = (
    0x6D6D6F7473  # "mmots": keeps collection seeds apart from stage 1's SeedSequence([seed, episode])
)


def collection_seed(seed: int, episode: int) -> int:
    """Reset seed (uint32) of collection episode ``episode`` for base seed ``seed``."""
    ss = np.random.SeedSequence([int(seed), int(episode), _DATA_STREAM])
    return int(ss.generate_state(1, dtype=np.uint32)[0])


# -- the stage-1 run directory (read through mmots.marl.outputs) -------------------------------------------


def expert_dir(policies: str | Path) -> Path:
    """``POLICIES/best`` (or ``POLICIES`` itself when it is already a saved policy set)."""
    return outputs.best_policy_dir(policies)


def medium_snapshot(policies: str | Path) -> tuple[Path, dict[str, Any]]:
    """The snapshot of the ``medium`` tier (rule in the module docstring) and why it was chosen."""
    run = Path(policies)
    best = outputs.policy_manifest(expert_dir(run))
    best_ep = best.get("episode")
    best_total = best.get("total_reward")
    snaps = [(ep, p) for ep, p in outputs.policy_snapshots(run) if ep != best_ep]
    if not snaps:
        raise ValueError(
            f"policies: {str(run)!r} has no snapshot other than best/ for the medium tier "
            "(no checkpoints/epNNNNNN or final/); name one with 'medium=sac:DIR'"
        )
    totals = outputs.episode_totals(run)
    if totals and best_total is not None:
        target = 0.5 * float(best_total)
        scored = []
        for ep, p in snaps:
            window = [totals[e] for e in range(ep - MEDIUM_WINDOW + 1, ep + 1) if e in totals]
            if window:
                scored.append((abs(float(np.mean(window)) - target), ep, p, float(np.mean(window))))
        if scored:
            _, ep, p, score = min(scored, key=lambda s: (s[0], s[1]))
            return p, {
                "rule": f"nearest half the best total reward ({target:g}), mean of {MEDIUM_WINDOW} episodes",
                "episode": ep,
                "window_mean_total_reward": score,
                "best_total_reward": float(best_total),
            }
    ep, p = snaps[(len(snaps) - 1) // 2]
    return p, {"rule": "middle snapshot (no episodes.csv)", "episode": ep}


def resolve_tiers(config: CollectConfig) -> list[dict[str, Any]]:
    """``[{"tier", "spec", "dir", "info"}]``: the policy each tier flies (``dir`` is hashed into the manifest)."""
    out = []
    for t in config.tiers:
        tier, spec = parse_tier(t)
        if spec is None and tier in ("expert", "medium"):
            if config.policies is None:
                raise ValueError(
                    f"policies: tier {tier!r} needs the stage-1 run directory (--policies DIR), "
                    f"or an explicit policy as '{tier}=SPEC'"
                )
            if not Path(config.policies).is_dir():
                raise ValueError(f"policies: {config.policies!r} is not a directory")
        info: dict[str, Any] = {}
        if spec is None:
            if tier == "expert":
                assert config.policies is not None  # checked above
                d = expert_dir(config.policies)
                spec = f"sac:{d}"
                info = {
                    k: v for k, v in outputs.policy_manifest(d).items() if k in ("episode", "total_reward")
                }
            elif tier == "medium":
                assert config.policies is not None  # checked above
                d, info = medium_snapshot(config.policies)
                spec = f"sac:{d}"
            else:
                spec = "random"
        kind, _, path = spec.partition(":")
        out.append({"tier": tier, "spec": spec, "dir": path or None, "info": info})
    return out


def arena_for(config: CollectConfig, evader: str | None = None) -> Any:
    """The ``ArenaConfig`` episodes are collected in (stage-1 arena, then the mode, then ``config.arena``,
    then ``evader``: one of ``config.evaders``)."""
    from mmots.envs import make_config

    base = dict(STAGE1_ARENA)  # when no stage-1 run directory gives its arena
    if config.policies is not None:
        base.update(outputs.run_arena(config.policies))
    if config.mode == "game":
        base.update({"mode": "game", "n_evaders": 1, "evader": None, "paired_targets": None})
    else:
        base["mode"] = "train"
    base.update(config.arena)
    if evader is not None:
        base["evader"] = evader
    try:
        return make_config(base)
    except ValueError as e:
        raise ValueError(f"arena.{e}") from e


# -- rows ----------------------------------------------------------------------------------------------------


def episode_rows(record: Any, episode_id: int, tier: str) -> list[dict[str, Any]]:
    """One row per agent of a :class:`mmots.rollout.EpisodeRecord` (recorded with ``record=True``)."""
    rows = []
    for a in record.agent_ids:
        terminated = bool(record.terminated[a])
        rows.append(
            make_row(
                observations=record.observations[a],
                actions=record.actions[a],
                rewards=record.rewards[a],
                terminated=terminated,
                truncated=bool(record.truncated[a])
                and not terminated,  # a terminal state wins over the time limit
                episode_id=episode_id,
                agent_id=a,
                role="pursuer" if a.startswith("pursuer") else "evader",
                tier=tier,
                seed=record.seed,
                captures=int(record.captures[a]),
                collided=bool(record.collided[a]),
            )
        )
    return rows


@dataclass
class Collected:
    """The result of :func:`collect`: the table and everything the manifest records about how it was made."""

    dataset: datasets.Dataset
    config: dict[str, Any]
    policies: dict[str, Any]
    obs_space: tuple[np.ndarray, np.ndarray]
    collection: dict[str, Any]


def collect(config: CollectConfig, *, progress: bool = True) -> Collected:
    """Roll out every tier of ``config`` and build the table (in memory; see :func:`collect_to_disk`)."""
    with torch_threads(config.torch_threads if any(_uses_torch(t) for t in config.tiers) else None):
        return _collect(config, progress)


def _uses_torch(text: str) -> bool:
    """Whether a tier flies saved models (whose torch threads ``config.torch_threads`` sets): the expert and
    medium tiers (stage 1's SAC models), and a ``NAME=SPEC`` tier whose kind loads saved weights (a
    :data:`mmots.registry.POLICY_KINDS` kind that ``needs_path``)."""
    from mmots.registry import POLICY_KINDS

    tier, spec = parse_tier(text)
    if spec is None:
        return tier != "random"  # expert / medium fly SAC models
    kind = spec.partition(":")[0].strip().lower()
    return kind in POLICY_KINDS and POLICY_KINDS.get(kind).needs_path


def _collect(config: CollectConfig, progress: bool) -> Collected:
    from mmots.envs import pursuit_evasion_v0
    from mmots.registry import load_policy
    from mmots.rollout import run_episodes

    arena = arena_for(config)
    tiers = resolve_tiers(config)
    evader = load_policy(config.evader) if config.evader else None
    env = pursuit_evasion_v0.parallel_env(arena)
    space = env.observation_space(arena.agents[0])
    obs_space = (np.asarray(space.low, dtype=np.float64), np.asarray(space.high, dtype=np.float64))
    env.close()
    # One block of episodes per evader behaviour (one block of the arena's own evader without ``evaders``);
    # block j flies episodes j * episodes .. (j + 1) * episodes - 1 of the seed stream, so blocks never
    # share an episode and block 0 is exactly the table collected without ``evaders``.
    blocks: list[tuple[int, str | None, Any]] = [
        (j, ev, arena_for(config, evader=ev)) for j, ev in enumerate(config.evaders)
    ] or [(0, None, arena)]
    n_blocks = len(blocks)
    seeds = [collection_seed(config.seed, k) for k in range(config.episodes * n_blocks)]

    bar = None
    if progress:  # a bar on a terminal, at most 20 plain lines in a log file; a game's team size in its name
        desc = "collect" if arena.mode == "train" else f"collect n{arena.n_pursuers}"
        bar = progress_bar(config.episodes * len(tiers) * n_blocks, desc, unit="episode", leave=True)
    rows: list[dict[str, Any]] = []
    policies: dict[str, Any] = {}
    layouts: dict[int, list[dict[str, Any]]] = {}  # seed k -> its obstacles (the seed draws them at reset)
    joint_steps = 0
    t0 = time.perf_counter()
    for ti, t in enumerate(tiers):
        kind = t["spec"].partition(":")[0].strip().lower()
        policy = load_policy(t["spec"], **({"deterministic": not config.stochastic} if kind == "sac" else {}))
        policies[t["tier"]] = {
            "spec": t["spec"],
            "name": getattr(policy, "name", type(policy).__name__),
            **({"selected": t["info"]} if t["info"] else {}),
            "files": tree_sha256(t["dir"]) if t["dir"] else {},
        }
        for j, ev, block_arena in blocks:
            first = j * config.episodes
            for b, start in enumerate(range(0, config.episodes, config.batch_episodes)):
                batch = seeds[first + start : first + min(start + config.batch_episodes, config.episodes)]
                key = [config.seed, ti, b, _DATA_STREAM] if j == 0 else [config.seed, ti, b, j, _DATA_STREAM]
                rng = np.random.default_rng(key)
                records = run_episodes(
                    block_arena, policy, batch, evader_policy=evader, record=True, policy_rng=rng
                )
                for k, rec in enumerate(records):
                    episode_id = (ti * n_blocks + j) * config.episodes + start + k
                    rows.extend(episode_rows(rec, episode_id, t["tier"]))
                    layouts.setdefault(first + start + k, [dict(o) for o in rec.obstacles])
                    joint_steps += rec.length
                if bar is not None:
                    bar.update(len(batch))
                    bar.set_postfix(
                        tier=t["tier"] if ev is None else f"{t['tier']} vs {ev}",
                        steps_per_s=round(joint_steps / (time.perf_counter() - t0)),
                    )
    rollout_s = time.perf_counter() - t0
    if bar is not None:
        bar.close()
    ds = rows_to_dataset(rows)
    wall_s = time.perf_counter() - t0
    collection = {
        "joint_steps": joint_steps,
        "rollout_s": round(rollout_s, 3),
        "wall_s": round(wall_s, 3),
        "joint_steps_per_s": round(joint_steps / max(rollout_s, 1e-9), 1),
        "note": "rollout_s: episodes only; wall_s adds building the table (timings vary, the content does not)",
    }
    distinct = list({json.dumps(v, sort_keys=True): v for v in layouts.values()}.values())
    cfg = {
        **config.to_dict(),
        "env": arena.to_dict(),
        "episode_seeds": seeds,
        "layouts": distinct,  # every obstacle layout flown, once each; "episode_layouts": seed k's index
        "episode_layouts": [distinct.index(layouts[k]) for k in range(len(seeds))],
    }
    return Collected(ds, cfg, policies, obs_space, collection)


@releases_locks
def collect_to_disk(
    config: CollectConfig,
    out: str | Path,
    *,
    overwrite: bool = False,
    command: str | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """:func:`collect` and save to ``out`` atomically (manifest, card); returns the manifest."""
    check_out_path(out, overwrite)  # before minutes of rollouts, not after
    c = collect(config, progress=progress)
    manifest = save_dataset(
        c.dataset,
        out,
        config=c.config,
        policies=c.policies,
        obs_space=c.obs_space,
        command=command,
        collection=c.collection,
        overwrite=overwrite,
    )
    return manifest
