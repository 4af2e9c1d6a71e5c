"""The one batched episode loop of mmots, used by data collection and evaluation alike.

:func:`run_episodes` flies one :class:`~mmots.policy.Policy` for every pursuer of ``len(seeds)``
environments at once, in lock-step: on every step the observations of all pursuer slots (episode-major:
slot ``e * n_pursuers + i`` is ``pursuer_i`` of episode ``e``) go through **one** ``act`` call, so a
batched policy (the Decision Transformer) makes one forward pass per step for all of them. Evaders are
flown by the arena's ``evader`` behaviour unless ``evader_policy`` is given.

Each episode gives an :class:`EpisodeRecord`: per-agent observations, applied actions and rewards (when
``record=True``), positions, and the outcome (captures, collisions, success, time to capture, minimum
separation). Episode ``e`` depends only on ``seeds[e]``, its options and the policy, so every policy
evaluated on the same seeds meets the same start states, layouts and evader randomness.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mmots.envs.config import ArenaConfig, make_config
from mmots.envs.pursuit_evasion_v0 import PursuitEvasionEnv
from mmots.policy import Policy, as_policy


@dataclass
class EpisodeRecord:
    """One finished episode (units: m, s, rad; ``T_a`` is the number of steps agent ``a`` acted)."""

    seed: int
    agent_ids: list[str]
    length: int
    """environment steps until the episode ended"""
    returns: dict[str, float]
    captures: dict[str, int]
    """captures made (pursuers) or suffered (evaders)"""
    collided: dict[str, bool]
    terminated: dict[str, bool]
    truncated: dict[str, bool]
    outcome: str
    """game mode: ``captured``, ``timeout``, ``pursuers_crashed`` or ``evader_crashed``;
    train mode: ``collision`` or ``timeout``"""
    success: bool
    """game mode: the evader was captured"""
    time_to_capture: int | None
    """step of the first capture (1-based), if any"""
    min_separation: float
    """smallest pursuer-evader centroid distance seen (m)"""
    obstacles: tuple[dict[str, Any], ...]
    positions: dict[str, np.ndarray] = field(default_factory=dict)
    """``[T_a + 1, 2]`` per agent (when recorded)"""
    observations: dict[str, np.ndarray] = field(default_factory=dict)
    """``float32 [T_a, 28]``: the observation each action was chosen from"""
    actions: dict[str, np.ndarray] = field(default_factory=dict)
    """``float32 [T_a, 2]``: the action applied (clipped), for pursuers and evaders alike"""
    rewards: dict[str, np.ndarray] = field(default_factory=dict)
    """``float32 [T_a]``"""
    collided_with: dict[str, str] = field(default_factory=dict)
    """what each agent's first collision was with (``"uav"``, ``"wall"``, ``"obstacle"``; ``""``: none)"""

    @property
    def pursuers(self) -> list[str]:
        return [a for a in self.agent_ids if a.startswith("pursuer")]

    @property
    def team_return(self) -> float:
        """Sum of the pursuers' returns (the paper's total reward)."""
        return float(sum(self.returns[a] for a in self.pursuers))


def _per_episode(options: Any, n: int) -> list[Mapping[str, Any] | None]:
    if options is None or isinstance(options, Mapping):
        return [options] * n
    opts = list(options)
    if len(opts) != n:
        raise ValueError(f"options: expected one dict per seed ({n}), got {len(opts)}")
    return opts


def run_episodes(
    config: ArenaConfig | Mapping[str, Any],
    policy: Policy | Any,
    seeds: Sequence[int],
    *,
    evader_policy: Policy | Any | None = None,
    options: Mapping[str, Any] | Sequence[Mapping[str, Any] | None] | None = None,
    record: bool = True,
    progress: bool = False,
    policy_rng: np.random.Generator | None = None,
) -> list[EpisodeRecord]:
    """Fly ``policy`` for the pursuers of one episode per seed, batched; returns one record per seed.

    ``options`` is passed to ``reset`` (one dict for all episodes, or one per seed). ``policy_rng`` is
    given to the policies' ``reset`` (default: a generator seeded with ``seeds``), so a stochastic policy
    is reproducible for the same batch of seeds. ``record=False`` keeps only outcomes, returns and
    positions (less memory for large evaluations).
    """
    cfg = make_config(config)
    seeds = [int(s) for s in seeds]
    if not seeds:
        return []
    policy = as_policy(policy)
    ev_policy = as_policy(evader_policy) if evader_policy is not None else None
    opts = _per_episode(options, len(seeds))
    envs = [PursuitEvasionEnv(cfg) for _ in seeds]
    E, n_p, n_e = len(envs), cfg.n_pursuers, cfg.n_evaders
    names = cfg.agents
    p_names, e_names = names[:n_p], names[n_p:]
    obs: list[dict[str, np.ndarray]] = []
    infos: list[dict[str, dict[str, Any]]] = []
    for env, s, o in zip(envs, seeds, opts):
        ob, inf = env.reset(seed=s, options=o)
        obs.append(ob)
        infos.append(inf)
    rng = policy_rng if policy_rng is not None else np.random.default_rng(seeds)
    policy.reset([a for _ in range(E) for a in p_names], rng)
    if ev_policy is not None:
        ev_policy.reset([a for _ in range(E) for a in e_names], rng)

    last_obs = {(e, a): obs[e][a] for e in range(E) for a in names}
    last_info = {(e, a): infos[e][a] for e in range(E) for a in names}
    traj: list[dict[str, dict[str, list[Any]]]] = [
        {a: {"obs": [], "act": [], "rew": [], "pos": [infos[e][a]["position"]]} for a in names}
        for e in range(E)
    ]
    returns = [dict.fromkeys(names, 0.0) for _ in range(E)]
    collided = [dict.fromkeys(names, False) for _ in range(E)]
    collided_with = [dict.fromkeys(names, "") for _ in range(E)]
    terminated = [dict.fromkeys(names, False) for _ in range(E)]
    truncated = [dict.fromkeys(names, False) for _ in range(E)]
    first_capture: list[int | None] = [None] * E
    min_sep = [np.inf] * E
    length = [0] * E
    for e in range(E):
        min_sep[e] = _separation(infos[e], p_names, e_names)
    live = [True] * E

    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=cfg.max_steps, desc=f"{policy.name} x {E} episodes", unit="step", leave=False)
    while any(live):
        p_obs = np.stack([last_obs[(e, a)] for e in range(E) for a in p_names])
        p_inf = [last_info[(e, a)] for e in range(E) for a in p_names]
        p_act = np.asarray(policy.act(p_obs, p_inf), dtype=np.float32).reshape(E * n_p, 2)
        e_act = None
        if ev_policy is not None:
            e_obs = np.stack([last_obs[(e, a)] for e in range(E) for a in e_names])
            e_inf = [last_info[(e, a)] for e in range(E) for a in e_names]
            e_act = np.asarray(ev_policy.act(e_obs, e_inf), dtype=np.float32).reshape(E * n_e, 2)
        p_rew = np.zeros(E * n_p, dtype=np.float32)
        p_done = np.ones(E * n_p, dtype=bool)
        e_rew = np.zeros(E * n_e, dtype=np.float32)
        e_done = np.ones(E * n_e, dtype=bool)
        for e, env in enumerate(envs):
            if not live[e]:
                continue
            acting = list(env.agents)
            actions = {a: p_act[e * n_p + i] for i, a in enumerate(p_names) if a in acting}
            if e_act is not None:
                actions.update({a: e_act[e * n_e + j] for j, a in enumerate(e_names) if a in acting})
            ob, rw, te, tr, inf = env.step(actions)
            length[e] += 1
            for a in acting:
                t = traj[e][a]
                if record:
                    t["obs"].append(last_obs[(e, a)])
                    t["act"].append(inf[a]["action"])
                    t["rew"].append(rw[a])
                t["pos"].append(inf[a]["position"])
                returns[e][a] += rw[a]
                if inf[a]["collided"] and not collided[e][a]:
                    collided[e][a] = True
                    collided_with[e][a] = inf[a].get("collided_with", "")
                terminated[e][a] = te[a]
                truncated[e][a] = tr[a]
                last_obs[(e, a)] = ob[a]
                last_info[(e, a)] = inf[a]
                if a in p_names:
                    k = e * n_p + p_names.index(a)
                    p_rew[k], p_done[k] = rw[a], te[a] or tr[a]
                    if inf[a]["captured"] and first_capture[e] is None:
                        first_capture[e] = length[e]
                else:
                    k = e * n_e + e_names.index(a)
                    e_rew[k], e_done[k] = rw[a], te[a] or tr[a]
            min_sep[e] = min(min_sep[e], _separation(inf, p_names, e_names))
            live[e] = bool(env.agents)
        policy.observe(p_rew, p_done)
        if ev_policy is not None:
            ev_policy.observe(e_rew, e_done)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()

    out = []
    for e, env in enumerate(envs):
        caps = {a: int(last_info[(e, a)]["captures"]) for a in names}
        success = cfg.mode == "game" and first_capture[e] is not None
        if cfg.mode == "game":
            if success:
                outcome = "captured"
            elif any(collided[e][a] for a in e_names):
                outcome = "evader_crashed"
            elif all(collided[e][a] for a in p_names):
                outcome = "pursuers_crashed"
            else:
                outcome = "timeout"
        else:
            outcome = "collision" if any(collided[e].values()) else "timeout"
        rec = EpisodeRecord(
            seed=seeds[e],
            agent_ids=list(names),
            length=length[e],
            returns=returns[e],
            captures=caps,
            collided=collided[e],
            terminated=terminated[e],
            truncated=truncated[e],
            outcome=outcome,
            success=success,
            time_to_capture=first_capture[e],
            min_separation=float(min_sep[e]),
            obstacles=env.obstacles,
            positions={a: np.asarray(traj[e][a]["pos"], dtype=np.float64) for a in names},
            collided_with=collided_with[e],
        )
        if record:
            for a in names:
                t = traj[e][a]
                rec.observations[a] = np.asarray(t["obs"], dtype=np.float32).reshape(-1, 28)
                rec.actions[a] = np.asarray(t["act"], dtype=np.float32).reshape(-1, 2)
                rec.rewards[a] = np.asarray(t["rew"], dtype=np.float32)
        out.append(rec)
        env.close()
    return out


def _separation(
    infos: Mapping[str, Mapping[str, Any]], p_names: Sequence[str], e_names: Sequence[str]
) -> float:
    best = np.inf
    for p in p_names:
        if p not in infos:
            continue
        for ev in e_names:
            if ev in infos:
                best = min(best, float(np.linalg.norm(infos[p]["position"] - infos[ev]["position"])))
    return best
