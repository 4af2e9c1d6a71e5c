"""The one batched episode loop of mmots, used by data collection and evaluation alike.

:func:`run_episodes` flies one :class:`~mmots.policy.Policy` for every pursuer of ``len(seeds)``
episodes at once, in lock-step, on one :class:`~mmots.envs.batched.BatchedArena` (the code the PettingZoo
env is the one-episode view of): on every step the observations of all pursuer slots (episode-major:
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
from typing import Any, overload

import numpy as np

from mmots.envs.backends import make_arena
from mmots.envs.batched import CAUSES, EVADER_INFO_KEYS, INFO_KEYS, OBS_DIM, BatchedArena
from mmots.envs.config import ArenaConfig, make_config
from mmots.policy import Policy, as_policy, check_infos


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
    backend: str | None = None,
) -> list[EpisodeRecord]:
    """Fly ``policy`` for the pursuers of one episode per seed, batched; returns one record per seed.

    ``options`` is passed to ``reset`` (one dict for all episodes, or one per seed). ``policy_rng`` is
    given to the policies' ``reset`` (default: a generator seeded with ``seeds``), so a stochastic policy
    is reproducible for the same batch of seeds. ``record=False`` keeps only outcomes, returns and
    positions (less memory for large evaluations). The ``infos`` a policy gets are built when it reads
    them (a sequence valid until the next step). ``backend`` picks the physics (:mod:`mmots.envs.backends`:
    ``None`` the 2-D arena, ``"mujoco"`` quadrotors in 3-D); the loop and the rules are the same.
    """
    cfg = make_config(config)
    seeds = [int(s) for s in seeds]
    if not seeds:
        return []
    policy = as_policy(policy)
    check_infos(policy, INFO_KEYS, "a pursuer's info")
    ev_policy = as_policy(evader_policy) if evader_policy is not None else None
    if ev_policy is not None:
        check_infos(ev_policy, EVADER_INFO_KEYS, "an evader's info")
    opts = _per_episode(options, len(seeds))
    E, n_p, n_e = len(seeds), cfg.n_pursuers, cfg.n_evaders
    arena: BatchedArena = make_arena(cfg, E, backend)
    M = arena.m
    for e, (s, o) in enumerate(zip(seeds, opts)):
        arena.reset(e, seed=s, options=o)
    names = cfg.agents
    rng = policy_rng if policy_rng is not None else np.random.default_rng(seeds)
    policy.reset([a for _ in range(E) for a in names[:n_p]], rng)
    if ev_policy is not None:
        ev_policy.reset([a for _ in range(E) for a in names[n_p:]], rng)
    p_slots = [(e, i) for e in range(E) for i in range(n_p)]
    e_slots = [(e, i) for e in range(E) for i in range(n_p, M)]

    start_pos = arena.pos.copy()
    chunks: dict[str, list[np.ndarray]] = {"ep": [], "acting": [], "pos": [], "obs": [], "act": [], "rew": []}
    returns = np.zeros((E, M))
    collided = np.zeros((E, M), dtype=bool)
    collided_with = np.full((E, M), "", dtype=object)
    terminated = np.zeros((E, M), dtype=bool)
    truncated = np.zeros((E, M), dtype=bool)
    first_capture: list[int | None] = [None] * E
    length = np.zeros(E, dtype=np.int64)
    every = np.ones((E, M), dtype=bool)
    min_sep = [_separation(start_pos[e], every[e], n_p) for e in range(E)]

    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=cfg.max_steps, desc=f"{policy.name} x {E} episodes", unit="step", leave=False)
    actions = np.zeros((E, M, 2), dtype=np.float32)
    given = np.zeros((E, M), dtype=bool)
    given[:, :n_p] = True
    if ev_policy is not None:
        given[:, n_p:] = True
    while arena.live.any():
        p_obs = arena.last_obs[:, :n_p].reshape(E * n_p, OBS_DIM)
        p_act = np.asarray(policy.act(p_obs, _Infos(arena, p_slots)), dtype=np.float32).reshape(E * n_p, 2)
        actions[:, :n_p] = p_act.reshape(E, n_p, 2)
        if ev_policy is not None:
            e_obs = arena.last_obs[:, n_p:].reshape(E * n_e, OBS_DIM)
            e_act = np.asarray(ev_policy.act(e_obs, _Infos(arena, e_slots)), dtype=np.float32)
            actions[:, n_p:] = e_act.reshape(E, n_e, 2)
        use = arena.live & given
        if not np.isfinite(actions[use]).all():
            bad_e, bad_i = (int(v[0]) for v in np.nonzero(use & ~np.isfinite(actions).all(axis=2)))
            raise ValueError(
                f"actions[{names[bad_i]!r}] of the episode of seed {seeds[bad_e]}: not finite: "
                f"{actions[bad_e, bad_i].tolist()}"
            )
        clipped = np.minimum(np.maximum(actions.astype(np.float64), -1.0), 1.0).astype(np.float32)
        obs_before = arena.last_obs.copy() if record else None
        res = arena.step(clipped, given)
        es, acting = res.episodes, res.acting
        length[es] += 1
        chunks["ep"].append(es)
        chunks["acting"].append(acting)
        chunks["pos"].append(arena.pos[es])
        if record:
            assert obs_before is not None
            chunks["obs"].append(obs_before[es])
            chunks["act"].append(arena.last_action[es])
            chunks["rew"].append(res.rewards.astype(np.float32))
        returns[es] += np.where(acting, res.rewards, 0.0)
        new = res.collided & acting & ~collided[es]
        if new.any():
            nk, ni = np.nonzero(new)
            collided[es[nk], ni] = True
            collided_with[es[nk], ni] = [CAUSES[c] for c in arena._i_cause[es[nk], ni].tolist()]
        terminated[es] = np.where(acting, res.terminated, terminated[es])
        truncated[es] = np.where(acting, res.truncated, truncated[es])
        done = res.terminated | res.truncated
        p_rew = np.zeros((E, n_p), dtype=np.float32)
        p_done = np.ones((E, n_p), dtype=bool)
        p_rew[es] = np.where(acting[:, :n_p], res.rewards[:, :n_p], 0.0)
        p_done[es] = np.where(acting[:, :n_p], done[:, :n_p], True)
        for k in np.nonzero((res.captured[:, :n_p] & acting[:, :n_p]).any(axis=1))[0].tolist():
            if first_capture[es[k]] is None:
                first_capture[es[k]] = int(length[es[k]])
        _update_separation(min_sep, es, arena.pos[es], acting, n_p)
        policy.observe(p_rew.reshape(-1), p_done.reshape(-1))
        if ev_policy is not None:
            e_rew = np.zeros((E, n_e), dtype=np.float32)
            e_done = np.ones((E, n_e), dtype=bool)
            e_rew[es] = np.where(acting[:, n_p:], res.rewards[:, n_p:], 0.0)
            e_done[es] = np.where(acting[:, n_p:], done[:, n_p:], True)
            ev_policy.observe(e_rew.reshape(-1), e_done.reshape(-1))
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()

    ep = np.concatenate(chunks["ep"]) if chunks["ep"] else np.zeros(0, dtype=np.int64)
    order = np.argsort(ep, kind="stable")  # each episode's steps, in time order
    bounds = np.searchsorted(ep[order], np.arange(E + 1))
    stacked = {k: np.concatenate(v)[order] for k, v in chunks.items() if v}
    out = []
    for e in range(E):
        sl = slice(bounds[e], bounds[e + 1])
        acted = stacked["acting"][sl] if "acting" in stacked else np.zeros((0, M), dtype=bool)
        caps = {a: int(arena._i_captures[e, i]) for i, a in enumerate(names)}
        col = dict(zip(names, collided[e].tolist()))
        success = cfg.mode == "game" and first_capture[e] is not None
        if cfg.mode == "game":
            if success:
                outcome = "captured"
            elif any(col[a] for a in names[n_p:]):
                outcome = "evader_crashed"
            elif all(col[a] for a in names[:n_p]):
                outcome = "pursuers_crashed"
            else:
                outcome = "timeout"
        else:
            outcome = "collision" if any(col.values()) else "timeout"
        positions = {}
        for i, a in enumerate(names):
            steps = stacked["pos"][sl][acted[:, i], i] if "pos" in stacked else np.zeros((0, 2))
            positions[a] = np.concatenate([start_pos[e, i][None], steps]).astype(np.float64)
        rec = EpisodeRecord(
            seed=seeds[e],
            agent_ids=list(names),
            length=int(length[e]),
            returns={a: float(r) for a, r in zip(names, returns[e].tolist())},
            captures=caps,
            collided=col,
            terminated=dict(zip(names, terminated[e].tolist())),
            truncated=dict(zip(names, truncated[e].tolist())),
            outcome=outcome,
            success=success,
            time_to_capture=first_capture[e],
            min_separation=float(min_sep[e]),
            obstacles=arena.obstacles[e],
            positions=positions,
            collided_with=dict(zip(names, collided_with[e].tolist())),
        )
        if record:
            for i, a in enumerate(names):
                mask = acted[:, i]
                rec.observations[a] = stacked["obs"][sl][mask, i].reshape(-1, OBS_DIM)
                rec.actions[a] = stacked["act"][sl][mask, i].reshape(-1, 2)
                rec.rewards[a] = stacked["rew"][sl][mask, i]
        out.append(rec)
    return out


class _Infos(Sequence[Mapping[str, Any]]):
    """The info dicts of some ``(episode, uav)`` slots of an arena, each built when it is read."""

    def __init__(self, arena: BatchedArena, slots: list[tuple[int, int]]):
        self._arena, self._slots = arena, slots
        self._es = np.array([e for e, _ in slots], dtype=np.int64)
        self._rows = np.array([i for _, i in slots], dtype=np.int64)

    def radar_states(self) -> dict[str, np.ndarray]:
        """Every slot's own state and its teammates' at once (:meth:`BatchedArena.radar_states`): the fast
        path of the radar safety filter, the same numbers as the ``teammates`` infos."""
        return self._arena.radar_states(self._es, self._rows)

    def __len__(self) -> int:
        return len(self._slots)

    @overload
    def __getitem__(self, k: int) -> Mapping[str, Any]: ...

    @overload
    def __getitem__(self, k: slice) -> Sequence[Mapping[str, Any]]: ...

    def __getitem__(self, k: int | slice) -> Mapping[str, Any] | Sequence[Mapping[str, Any]]:
        if isinstance(k, slice):
            return [self[j] for j in range(len(self))[k]]
        e, i = self._slots[k]
        return self._arena.info(e, i)


def _separation(pos: np.ndarray, acting: np.ndarray, n_p: int) -> float:
    """Smallest pursuer-evader centroid distance (m) among the ``acting [M]`` UAVs at ``pos [M, 2]``."""
    best = np.inf
    for p in np.nonzero(acting[:n_p])[0].tolist():
        for ev in (np.nonzero(acting[n_p:])[0] + n_p).tolist():
            best = min(best, float(np.linalg.norm(pos[p] - pos[ev])))
    return best


def _update_separation(
    min_sep: list[float], es: np.ndarray, pos: np.ndarray, acting: np.ndarray, n_p: int
) -> None:
    """Lower ``min_sep[es[k]]`` by this step's separations (``pos [K, M, 2]``): exact norms (as
    :func:`_separation` computes them) only for the episodes whose quick distance may be a new minimum."""
    d = pos[:, :n_p, None, :] - pos[:, None, n_p:, :]
    quick = np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1])
    quick = np.where(acting[:, :n_p, None] & acting[:, None, n_p:], quick, np.inf).min(axis=(1, 2))
    for k in np.nonzero(quick <= np.asarray([min_sep[e] for e in es.tolist()]) * (1.0 + 1e-9))[0].tolist():
        e = int(es[k])
        min_sep[e] = min(min_sep[e], _separation(pos[k], acting[k], n_p))
