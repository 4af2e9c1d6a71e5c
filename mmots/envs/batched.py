"""Many episodes of one arena stepped in one call: the one implementation of the game behind every view.

:class:`BatchedArena` holds ``N`` episodes of one :class:`~mmots.envs.ArenaConfig`. The rigid-body physics
stays pymunk, one space per episode (:class:`~mmots.envs.arena.World`); everything around it is computed for
all episodes at once: the kinematics of every body (one numba call), lidar and clearances of all episodes x
UAVs x beams (one numba call each, over a :class:`~mmots.envs.lidar.SceneStack`), observations, rewards,
terminations and the scripted evaders (``act_many``). Info dicts are built only when asked for
(:meth:`BatchedArena.infos`, :meth:`BatchedArena.info`), from snapshots taken when the agent was observed.

A step is a handful of kernels (actions, may-touch, kinematics, clearances, judging, lidar and observation,
snapshot) around the pymunk substeps: at N = 1 each numpy call costs about as much as the arithmetic it
does. numpy stays where its floats are not libm's (``arctan2``, ``cos``/``sin`` of the evaders); the kernels
that replaced numpy arithmetic reproduce numpy's floats to the bit (``np_clip``, ``np_sum`` in
:mod:`mmots.envs.lidar`; ``tests/test_kernels_bitwise.py``), so trajectories are those of before.

Episodes are independent: episode ``e`` draws from its own ``np_random`` (``rngs[e]``) and its own evader
instance, so its trajectory depends only on its seed, options and actions, never on the batch around it.
An episode that ends is masked (not stepped) until it is reset with :meth:`BatchedArena.reset`.

The PettingZoo env (:mod:`mmots.envs.pursuit_evasion_v0`) is the ``N = 1`` view of this class, and
:func:`mmots.rollout.run_episodes` flies its batches through it; the rules of the game (rewards, captures,
collisions, modes, starts) are documented on the env's page.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from numba import njit

from mmots.envs.arena import World, may_touch, step_worlds
from mmots.envs.behaviours import make_behaviour
from mmots.envs.config import ArenaConfig, make_config
from mmots.envs.layouts import resolve_obstacles, validate_obstacles
from mmots.envs.layouts_clutter import line_of_sight_blocked
from mmots.envs.lidar import (
    BEAM_COS,
    BEAM_SIN,
    SceneStack,
    StaticScene,
    clearance_grid,
    np_clip,
    ray_buffers,
    uav_lidar,
)
from mmots.envs.starts import fig6_starts
from mmots.policy import Policy, as_policy

COLLISION_REWARD = -500.0
CAPTURE_REWARD = 80.0
APPROACH_REWARD = 2.0
OBS_DIM = 28
_SCENE_0 = np.zeros(1, dtype=np.int64)  # a lone episode's scene row in its world's stack
#: what a collision was with (the ``collided_with`` info), ``""`` for none
CAUSES = ("", "uav", "wall", "obstacle")
#: the keys of a pursuer's info dict (:meth:`BatchedArena.infos`): what a policy that reads infos may rely on
INFO_KEYS = (
    "position",
    "heading",
    "speed",
    "yaw_rate",
    "clearance",
    "target",
    "target_distance",
    "captured",
    "collided",
    "collided_with",
    "captures",
    "action",
    "role",
    "teammates",
)
#: the keys of an evader's info dict: no teammates; the pursuers' positions instead (the paper's radar)
EVADER_INFO_KEYS = (*INFO_KEYS[:-1], "pursuer_positions")


@njit(cache=True)
def _pursuer_reward(collided, captured, d_before, d_after):  # pragma: no cover
    """Eq. (22) for one pursuer, with the precedence collision > capture > approach (the one reward rule)."""
    if collided:
        return COLLISION_REWARD
    if captured:
        return CAPTURE_REWARD
    if d_after < d_before:
        return APPROACH_REWARD
    if d_after > d_before:
        return -APPROACH_REWARD
    return 0.0


@njit(cache=True)
def _evader_reward(collided, captured):  # pragma: no cover
    """Eq. (23) for one evader: -500 when it collides or is captured, else 0."""
    return COLLISION_REWARD if collided or captured else 0.0


@njit(cache=True)
def _pursuer_rewards(collided, captured, d_before, d_after):  # pragma: no cover
    out = np.empty(collided.shape[0])
    for i in range(out.shape[0]):
        out[i] = _pursuer_reward(collided[i], captured[i], d_before[i], d_after[i])
    return out


@njit(cache=True)
def _evader_rewards(collided, captured):  # pragma: no cover
    out = np.empty(collided.shape[0])
    for i in range(out.shape[0]):
        out[i] = _evader_reward(collided[i], captured[i])
    return out


def pursuer_rewards(
    collided: np.ndarray, captured: np.ndarray, d_before: np.ndarray, d_after: np.ndarray
) -> np.ndarray:
    """Eq. (22) with the precedence collision > capture > approach: ``float64`` rewards, elementwise."""
    c = np.asarray(collided, dtype=bool)
    args = np.broadcast_arrays(
        c, np.asarray(captured, dtype=bool), np.asarray(d_before, float), np.asarray(d_after, float)
    )
    flat = [np.ascontiguousarray(a).reshape(-1) for a in args]
    return _pursuer_rewards(*flat).reshape(args[0].shape)


def evader_rewards(collided: np.ndarray, captured: np.ndarray) -> np.ndarray:
    """Eq. (23): -500 when the evader collides or is captured, else 0."""
    args = np.broadcast_arrays(np.asarray(collided, dtype=bool), np.asarray(captured, dtype=bool))
    flat = [np.ascontiguousarray(a).reshape(-1) for a in args]
    return _evader_rewards(*flat).reshape(args[0].shape)


@njit(cache=True, inline="always")
def _target_row(pos_e, alive_e, n_p, fixed, paired, out):  # pragma: no cover
    """Target row of every UAV of one episode into ``out [M]`` (its own row when it has none): a pursuer's
    fixed target (``fixed [M]``, empty if none) while every evader lives, else its own evader (paired) or
    the nearest living one; an evader's is the nearest living pursuer (first of equals)."""
    m = pos_e.shape[0]
    ev_all = True
    n_ev = 0
    last_ev = -1
    for i in range(m):
        out[i] = i
        if i >= n_p:
            if alive_e[i]:
                n_ev += 1
                last_ev = i
            else:
                ev_all = False
    if fixed.shape[0] > 0 and ev_all:
        for i in range(n_p):
            out[i] = fixed[i]
    elif paired:
        for i in range(n_p):
            out[i] = i + n_p
    elif n_ev == 1:
        for i in range(n_p):
            out[i] = last_ev
    elif n_ev > 1:
        for i in range(n_p):
            best, arg = np.inf, -1
            for j in range(n_p, m):
                if alive_e[j]:
                    dx, dy = pos_e[i, 0] - pos_e[j, 0], pos_e[i, 1] - pos_e[j, 1]
                    d = math.sqrt(dx * dx + dy * dy)
                    if arg < 0 or d < best:
                        best, arg = d, j
            out[i] = arg
    for i in range(n_p, m):
        best, arg = np.inf, -1
        for j in range(n_p):
            if alive_e[j]:
                dx, dy = pos_e[i, 0] - pos_e[j, 0], pos_e[i, 1] - pos_e[j, 1]
                d = dx * dx + dy * dy
                if arg < 0 or d < best:
                    best, arg = d, j
        if arg >= 0:
            out[i] = arg


@njit(cache=True)
def _targets_k(pos, alive, es, n_p, fixed, paired):  # pragma: no cover
    out = np.empty((es.shape[0], pos.shape[1]), dtype=np.int64)
    for k in range(es.shape[0]):
        _target_row(pos[es[k]], alive[es[k]], n_p, fixed, paired, out[k])
    return out


@njit(cache=True)
def _actions_k(actions, es, live, given, n_p):  # pragma: no cover
    """The actions ``float32 [K, M, 2]`` of the live UAVs of episodes ``es`` whose rows were ``given``
    (others zero), which live evaders the arena flies (``fly [K, M]``), and the ``k`` with one (``flown``)."""
    k_n, m = es.shape[0], live.shape[1]
    act = np.zeros((k_n, m, 2), dtype=np.float32)
    fly = np.zeros((k_n, m), dtype=np.bool_)
    flown = np.empty(k_n, dtype=np.int64)
    n_flown = 0
    for k in range(k_n):
        e = es[k]
        any_fly = False
        for i in range(m):
            if not live[k, i]:
                continue
            if given[e, i]:
                act[k, i, 0], act[k, i, 1] = np.float32(actions[e, i, 0]), np.float32(actions[e, i, 1])
            elif i >= n_p:
                fly[k, i] = any_fly = True
        if any_fly:
            flown[n_flown] = k
            n_flown += 1
    return act, fly, flown[:n_flown]


@njit(cache=True)
def _put_evaders(act, fly, flown, ev, n_p):  # pragma: no cover
    """Write the evader actions ``ev [F, n_e, 2]`` of episodes ``flown [F]``, clipped to ``[-1, 1]``, into
    ``act`` where ``fly``; ``False`` (nothing written) if any of them is not finite."""
    for f in range(flown.shape[0]):
        for j in range(ev.shape[1]):
            if not (np.isfinite(ev[f, j, 0]) and np.isfinite(ev[f, j, 1])):
                return False
    for f in range(flown.shape[0]):
        k = flown[f]
        for j in range(ev.shape[1]):
            if fly[k, n_p + j]:
                for c in range(2):
                    act[k, n_p + j, c] = np.float32(np_clip(np.float64(ev[f, j, c]), -1.0, 1.0))
    return True


@njit(cache=True)
def _judge(
    clear,
    es,
    live,
    pos,
    prev,
    alive,
    n_p,
    safe,
    capture,
    fixed,
    paired,
    train,
    steps,
    max_steps,
    captures,
    live_out,
):  # pragma: no cover
    """Everything a step decides after the physics for the episodes ``es`` whose agents ``live [K, M]``
    began it, from the clearances ``clear [K, M]`` (inf for UAVs not in play): collisions, targets,
    captures, rewards (eqs. 22-23 with their precedence), terminations and truncations. Counts the step
    in ``steps [N]``, the captures in ``captures [N, M]``, writes which agents go on into ``live_out
    [N, M]``, and says which pursuers leave the game (``leave``: game mode, crashed while others fly on)."""
    k_n, m = es.shape[0], pos.shape[1]
    collided = np.zeros((k_n, m), dtype=np.bool_)
    tgt = np.empty((k_n, m), dtype=np.int64)
    captured_by = np.zeros((k_n, m), dtype=np.bool_)
    ev_captured = np.zeros((k_n, m), dtype=np.bool_)
    rewards = np.zeros((k_n, m))
    term = np.zeros((k_n, m), dtype=np.bool_)
    trunc = np.zeros((k_n, m), dtype=np.bool_)
    leave = np.zeros((k_n, m), dtype=np.bool_)
    n_leave = 0
    for k in range(k_n):
        e = es[k]
        steps[e] += 1
        pe, al = pos[e], alive[e]
        for i in range(m):
            collided[k, i] = clear[k, i] < safe
        _target_row(pe, al, n_p, fixed, paired, tgt[k])
        for i in range(m):
            t = tgt[k, i]
            d_now = math.hypot(pe[t, 0] - pe[i, 0], pe[t, 1] - pe[i, 1])
            d_before = math.hypot(prev[e, t, 0] - prev[e, i, 0], prev[e, t, 1] - prev[e, i, 1])
            if i < n_p:
                if al[i] and not collided[k, i] and d_now <= capture and al[t]:
                    captured_by[k, i] = True
                    ev_captured[k, t] = True
                rewards[k, i] = _pursuer_reward(collided[k, i], captured_by[k, i], d_before, d_now)
        any_crash, any_capture, ev_crash = False, False, False
        for i in range(m):
            if collided[k, i] and al[i]:
                any_crash = True
                if i >= n_p:
                    ev_crash = True
            if i >= n_p:
                if ev_captured[k, i]:
                    any_capture = True
                rewards[k, i] = _evader_reward(collided[k, i], ev_captured[k, i])
        end = False
        if train:
            end = any_crash
        elif any_capture or ev_crash:
            end = True
        else:
            gone = True
            for i in range(n_p):
                term[k, i] = collided[k, i]
                if not (term[k, i] or not al[i]):
                    gone = False
            end = gone
        if end:
            for i in range(m):
                term[k, i] = True
        if steps[e] >= max_steps:
            for i in range(m):
                trunc[k, i] = not term[k, i]
        for i in range(m):
            captures[e, i] += captured_by[k, i] or ev_captured[k, i]  # made by pursuers, suffered by evaders
            live_out[e, i] = live[k, i] and not (term[k, i] or trunc[k, i])
            if not train and not end and i < n_p and live[k, i] and term[k, i]:
                leave[k, i] = True  # a crashed pursuer leaves the game
                n_leave += 1
    return collided, tgt, captured_by, ev_captured, rewards, term, trunc, leave, n_leave


@njit(cache=True)
def _observe_k(
    circles, c_off, segments, s_off, es, sids, rows, pos, heading, alive, tgt, last_obs, max_range, radius
):  # pragma: no cover
    """Observation columns 0..26 (unclipped, float64) of the UAVs ``rows [K, M]`` of episodes ``es`` (scenes
    ``sids`` of a stack's arrays) in episode-major order: the lidar of those in the world (rows of the
    others keep their last reading), the target offsets ``dx, dy`` (column 27 is numpy's ``arctan2`` of
    them: its rounding is not libm's)."""
    nb = BEAM_COS.shape[0]
    n = 0
    for k in range(es.shape[0]):
        for i in range(pos.shape[1]):
            n += rows[k, i]
    mat = np.empty((n, 28))
    dx = np.empty(n)
    dy = np.empty(n)
    cc, ss = ray_buffers(c_off, s_off, sids, pos.shape[1])
    r = 0
    for k in range(es.shape[0]):
        e = es[k]
        for i in range(pos.shape[1]):
            if not rows[k, i]:
                continue
            if alive[e, i]:
                uav_lidar(
                    circles,
                    c_off,
                    segments,
                    s_off,
                    pos[e],
                    heading[e],
                    alive[e],
                    i,
                    sids[k],
                    max_range,
                    radius,
                    BEAM_COS,
                    BEAM_SIN,
                    cc,
                    ss,
                    mat[r, :nb],
                )
            else:
                for b in range(nb):
                    mat[r, b] = last_obs[e, i, b]
            t = tgt[k, i]
            dx[r], dy[r] = pos[e, t, 0] - pos[e, i, 0], pos[e, t, 1] - pos[e, i, 1]
            mat[r, 24] = math.hypot(dx[r], dy[r])
            low = mat[r, 0]
            for b in range(1, nb):
                if mat[r, b] < low:
                    low = mat[r, b]
            mat[r, 25] = low
            mat[r, 26] = heading[e, i]
            r += 1
    return mat, dx, dy


@njit(cache=True)
def _snapshot(
    es,
    rows,
    mat,
    bearing,
    obs_low,
    obs_high,
    pos,
    heading,
    speed,
    yaw_rate,
    alive,
    clear,
    tgt,
    captured,
    collided,
    captures,
    action,
    n_p,
    last_obs,
    i_pos,
    i_heading,
    i_speed,
    i_yaw,
    i_clear,
    i_tgt,
    i_tdist,
    i_captured,
    i_collided,
    i_captures,
    i_cause,
    i_action,
    i_ppos,
    i_palive,
):  # pragma: no cover
    """Store the observations ``mat [R, 28]`` of ``rows [K, M]``, column 27 the ``bearing [R]`` (world
    frame) less the heading wrapped to ``[-pi, pi)`` (numba's float ``%`` is numpy's), clipped to
    ``[obs_low, obs_high]`` and made float32, and what their info dicts will say."""
    r = 0
    for k in range(es.shape[0]):
        e = es[k]
        radar = False
        for i in range(rows.shape[1]):
            if not rows[k, i]:
                continue
            mat[r, 27] = (bearing[r] - mat[r, 26] + np.pi) % (2.0 * np.pi) - np.pi
            for c in range(mat.shape[1]):
                last_obs[e, i, c] = np.float32(np_clip(mat[r, c], obs_low[c], obs_high[c]))
            i_pos[e, i, 0], i_pos[e, i, 1] = pos[e, i, 0], pos[e, i, 1]
            i_heading[e, i], i_speed[e, i], i_yaw[e, i] = heading[e, i], speed[e, i], yaw_rate[e, i]
            i_clear[e, i], i_tgt[e, i], i_tdist[e, i] = clear[k, i], tgt[k, i], last_obs[e, i, 24]
            i_captured[e, i], i_collided[e, i] = captured[k, i], collided[k, i]
            i_captures[e, i] = captures[e, i]
            i_cause[e, i] = 0
            i_action[e, i, 0], i_action[e, i, 1] = action[e, i, 0], action[e, i, 1]
            if i >= n_p:
                radar = True
            r += 1
        if radar:
            for j in range(n_p):
                i_ppos[e, j, 0], i_ppos[e, j, 1] = pos[e, j, 0], pos[e, j, 1]
                i_palive[e, j] = alive[e, j]


@dataclass
class StepResult:
    """What one :meth:`BatchedArena.step` did; arrays are ``[K, M]`` over the stepped ``episodes [K]``."""

    episodes: np.ndarray
    acting: np.ndarray
    """agents that were live when the step began (the ones the step reports)"""
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    captured: np.ndarray
    """a capture made (pursuers) or suffered (evaders) this step"""
    collided: np.ndarray


class BatchedArena:
    """``n_episodes`` episodes of one arena (see the module docstring).

    State arrays, all indexed ``[episode, uav]`` (UAV rows: pursuers, then evaders): ``pos [N, M, 2]`` (m),
    ``heading`` (rad), ``speed`` (m/s), ``yaw_rate`` (rad/s), ``alive`` (body in the world), ``live`` (a
    PettingZoo agent still in the episode), ``captures``, ``last_action [N, M, 2]`` (the clipped action
    applied on the last step) and ``last_obs [N, M, 28]`` (float32, the last observation of each UAV).
    """

    def __init__(self, config: ArenaConfig | Mapping[str, Any] | None, n_episodes: int):
        if not isinstance(n_episodes, int) or isinstance(n_episodes, bool) or n_episodes < 1:
            raise ValueError(f"n_episodes: expected an integer >= 1, got {n_episodes!r}")
        self.config = cfg = make_config(config)
        self.n = n = n_episodes
        self.n_p, self.n_e = n_p, n_e = cfg.n_pursuers, cfg.n_evaders
        self.m = m = n_p + n_e
        self.names = cfg.agents
        self.is_pursuer = np.arange(m) < n_p
        role = self.is_pursuer
        self.counts = role[:, None] == role[None, :]  # pairs whose closeness is a collision
        self._pursuer_rows = np.broadcast_to(role, (n, m))
        diag = math.hypot(cfg.site_width, cfg.site_height)
        low = np.zeros(OBS_DIM, dtype=np.float32)
        high = np.full(OBS_DIM, cfg.lidar_range, dtype=np.float32)
        low[24], high[24] = 0.0, diag
        low[26:], high[26:] = -np.pi, np.pi
        self.obs_low32, self.obs_high32 = low, high
        self._obs_low, self._obs_high = low.astype(np.float64), high.astype(np.float64)
        self.max_speeds = [cfg.max_speed] * n_p + [cfg.evader_max_speed or cfg.max_speed] * n_e
        self._fastest = float(max(self.max_speeds))
        beh = cfg.evader_behaviour
        self._named_evader = isinstance(beh, str)
        self.evaders: list[Policy] = [
            make_behaviour(beh) if isinstance(beh, str) else as_policy(beh) for _ in range(n)
        ]
        # paired targets never change: pursuer i -> evader i (rows after the pursuers); empty: none fixed
        self._fixed = np.zeros(0, dtype=np.int64)
        if cfg.paired:
            self._fixed = np.arange(m)
            self._fixed[:n_p] = np.arange(n_p) + n_p
        elif n_e == 1:
            self._fixed = np.arange(m)
            self._fixed[:n_p] = n_p

        self.rngs: list[np.random.Generator] = []
        self.rng_seeds: list[int | None] = []
        for _ in range(n):
            rng, s = seeding.np_random(None)
            self.rngs.append(rng)
            self.rng_seeds.append(s)
        self.worlds: list[World | None] = [None] * n
        self.obstacles: list[tuple[dict[str, Any], ...]] = [()] * n
        self.pos = np.zeros((n, m, 2))
        self.heading = np.zeros((n, m))
        self.speed = np.zeros((n, m))
        self.yaw_rate = np.zeros((n, m))
        self.alive = np.zeros((n, m), dtype=bool)
        self.live = np.zeros((n, m), dtype=bool)
        self.num_steps = np.zeros(n, dtype=np.int64)
        self.captures = np.zeros((n, m), dtype=np.int64)
        self.last_action = np.zeros((n, m, 2), dtype=np.float32)
        self.last_obs = np.zeros((n, m, OBS_DIM), dtype=np.float32)
        self._prev_pos = np.zeros((n, m, 2))
        self._stack: SceneStack | None = None
        self._empty_scene = StaticScene.build((), cfg.half_width, cfg.half_height)
        # what the info dicts of each UAV's last observation hold
        self._i_pos = np.zeros((n, m, 2))
        self._i_heading = np.zeros((n, m))
        self._i_speed = np.zeros((n, m))
        self._i_yaw = np.zeros((n, m))
        self._i_clear = np.full((n, m), np.inf)
        self._i_tgt = np.zeros((n, m), dtype=np.int64)
        self._i_tdist = np.zeros((n, m), dtype=np.float32)
        self._i_captured = np.zeros((n, m), dtype=bool)
        self._i_collided = np.zeros((n, m), dtype=bool)
        self._i_cause = np.zeros((n, m), dtype=np.int8)  # an index into CAUSES
        self._i_captures = np.zeros((n, m), dtype=np.int64)
        self._i_action = np.zeros((n, m, 2), dtype=np.float32)
        self._i_ppos = np.zeros((n, n_p, 2))
        self._i_palive = np.zeros((n, n_p), dtype=bool)

    # -- reset ---------------------------------------------------------------------------------------
    def reset(self, e: int, seed: int | None = None, options: Mapping[str, Any] | None = None) -> None:
        """Start episode ``e`` afresh (``seed`` reseeds its ``np_random``; ``options`` as the env's ``reset``)."""
        if seed is not None:
            self.rngs[e], self.rng_seeds[e] = seeding.np_random(seed)
        cfg = self.config
        options = dict(options or {})
        unknown = sorted(set(options) - {"start", "obstacles"})
        if unknown:  # PettingZoo's API test passes foreign keys: tolerate them, but say so
            warnings.warn(
                f"reset: ignoring unknown option keys {unknown}; known: 'start', 'obstacles'", stacklevel=3
            )
        if options.get("obstacles") is not None:
            obstacles = validate_obstacles(options["obstacles"], cfg)
        else:
            obstacles = resolve_obstacles(cfg, self.rngs[e])
        self.obstacles[e] = obstacles
        state = {
            "pos": self.pos[e],
            "heading": self.heading[e],
            "speed": self.speed[e],
            "yaw_rate": self.yaw_rate[e],
            "alive": self.alive[e],
        }
        world = self.worlds[e] = World(cfg, obstacles, self.max_speeds, state=state)
        self._stack = None
        starts = self._starts(e, options.get("start"), seed)
        for i, (x, y, psi) in enumerate(starts):
            world.place(i, x, y, psi)
        self.live[e] = True
        self.num_steps[e] = 0
        self.captures[e] = 0
        self.last_action[e] = 0.0
        self._prev_pos[e] = self.pos[e]
        self.evaders[e].reset(self.names[self.n_p :], self.rngs[e])
        zeros = np.zeros((1, self.m), dtype=bool)
        self._observe(np.array([e], dtype=np.int64), self.live[e : e + 1].copy(), zeros, zeros)

    def _starts(self, e: int, start: Any, seed: int | None) -> list[tuple[float, float, float]]:
        cfg = self.config
        if start is not None:
            if not isinstance(start, Mapping):
                raise ValueError(f"options['start']: expected {{agent: [x, y, heading]}}, got {start!r}")
            missing = [a for a in self.names if a not in start]
            extra = [a for a in start if a not in self.names]
            if extra:
                raise ValueError(f"options['start']: unknown agent {extra[0]!r}")
            if missing:
                raise ValueError(f"options['start']: no start state for {missing[0]!r} (give every agent)")
            out = []
            for a in self.names:
                s = start[a]
                try:
                    x, y, psi = (float(v) for v in s)
                except (TypeError, ValueError):
                    raise ValueError(
                        f"options['start'][{a!r}]: expected [x, y, heading], got {s!r}"
                    ) from None
                if not all(math.isfinite(v) for v in (x, y, psi)):
                    raise ValueError(f"options['start'][{a!r}]: not finite: {s!r}")
                out.append((x, y, psi))
            self._check_starts(e, out)
            return out
        if cfg.start == "fig6":
            # the evaluation protocol's draw (mmots.envs.starts): reset(seed=s) starts where the protocol's
            # episode of seed s does; an unseeded reset takes the jitter's seed from the env's stream
            if seed is None:
                seed = int(self.rngs[e].integers(2**32))
            out = fig6_starts(seed, self.n_p, self.n_e, cfg.start_jitter)
            self._check_starts(e, out)
            return out
        return self._random_starts(e)

    def _check_starts(self, e: int, starts: list[tuple[float, float, float]]) -> None:
        world = self.worlds[e]
        assert world is not None
        cfg = self.config
        xy = np.array([s[:2] for s in starts])
        clear = world.point_clearance(xy)
        for a, c, p in zip(self.names, clear, xy):
            if c < cfg.safe_distance:
                where = (
                    "inside an obstacle or outside the site"
                    if c < 0
                    else f"only {c:.3g} m from an obstacle or wall"
                )
                raise ValueError(
                    f"start: {a} at {p.tolist()} is {where} (safe_distance is {cfg.safe_distance} m)"
                )
        # two bodies cannot share a place: pymunk would push them apart with an arbitrary impulse
        gaps = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
        i, j = np.triu_indices(len(xy), 1)
        close = np.flatnonzero(gaps[i, j] < 2 * cfg.uav_radius)
        if close.size:
            a, b = self.names[i[close[0]]], self.names[j[close[0]]]
            raise ValueError(
                f"start: {a} and {b} start {gaps[i[close[0]], j[close[0]]]:.3g} m apart, closer than two "
                f"UAV bodies can be (2 * uav_radius = {2 * cfg.uav_radius:g} m)"
            )

    def _random_point(
        self,
        e: int,
        near: np.ndarray | None,
        lo: float,
        hi: float,
        avoid: list[np.ndarray],
        sep: float,
        hidden: bool = False,
    ) -> np.ndarray:
        """A clear point of episode ``e`` (``near is None``: anywhere; else ``lo..hi`` m from ``near``; with
        ``hidden``, :meth:`_hidden_point`)."""
        cfg, world, rng = self.config, self.worlds[e], self.rngs[e]
        assert world is not None
        margin = cfg.safe_distance + 4.0
        if hidden and near is not None:
            return self._hidden_point(e, near, lo, hi, avoid, sep, margin)
        for _ in range(2000):
            if near is None:
                p = np.array(
                    [
                        rng.uniform(-cfg.half_width + margin, cfg.half_width - margin),
                        rng.uniform(-cfg.half_height + margin, cfg.half_height - margin),
                    ]
                )
            else:
                r, a = rng.uniform(lo, hi), rng.uniform(-np.pi, np.pi)
                p = near + r * np.array([math.cos(a), math.sin(a)])
            if world.point_clearance(p)[0] < margin:
                continue
            if any(np.linalg.norm(p - q) < sep for q in avoid):
                continue
            return p
        raise ValueError("start: could not find a clear start point; the layout is too crowded for the site")

    def _hidden_point(
        self,
        e: int,
        near: np.ndarray,
        lo: float,
        hi: float,
        avoid: list[np.ndarray],
        sep: float,
        margin: float,
    ) -> np.ndarray:
        """A clear point ``lo..hi`` m from ``near`` behind an obstacle as seen from ``near``: the first of up to
        2000 draws that is (else the first clear one). The draws come in blocks of 100, each block checked in
        one call (a respawn with no hidden point in reach tries all 2000)."""
        world, rng = self.worlds[e], self.rngs[e]
        assert world is not None
        others = np.asarray(avoid, dtype=np.float64).reshape(-1, 2)
        fallback = None
        for _ in range(20):
            r, a = rng.uniform(lo, hi, 100), rng.uniform(-np.pi, np.pi, 100)
            p = near + r[:, None] * np.stack([np.cos(a), np.sin(a)], axis=1)
            ok = world.point_clearance(p) >= margin
            if len(others):
                ok &= (np.linalg.norm(p[:, None, :] - others[None, :, :], axis=2) >= sep).all(axis=1)
            clear = np.flatnonzero(ok)
            if not clear.size:
                continue
            fallback = p[clear[0]] if fallback is None else fallback
            behind = line_of_sight_blocked(world.scene, near, p[clear])
            if behind.any():
                return p[clear[int(behind.argmax())]]
        if fallback is not None:
            return fallback
        raise ValueError("start: could not find a clear start point; the layout is too crowded for the site")

    def _hide_target(self, e: int) -> bool:
        """Whether this (re)spawn of episode ``e`` hides the evader behind an obstacle (``hidden_target_fraction``)."""
        frac = self.config.hidden_target_fraction
        return frac > 0.0 and bool(self.rngs[e].uniform() < frac)  # no draw at 0: streams unchanged

    def _random_starts(self, e: int) -> list[tuple[float, float, float]]:
        cfg, rng = self.config, self.rngs[e]
        sep = 2.0 * cfg.safe_distance + 2.0 * cfg.uav_radius
        pts: list[np.ndarray] = []
        for _ in range(self.n_p):
            pts.append(self._random_point(e, None, 0, 0, pts, sep))
        for j in range(self.n_e):
            if cfg.mode == "train" and cfg.paired:
                lo, hi = cfg.respawn_distance
                p = self._random_point(
                    e, pts[j], lo, hi, pts, max(sep, cfg.capture_distance + 2.0), self._hide_target(e)
                )
            else:
                p = self._random_point(e, None, 0, 0, pts, max(sep, 40.0))
            pts.append(p)
        return [(float(p[0]), float(p[1]), float(rng.uniform(-np.pi, np.pi))) for p in pts]

    def _respawn(self, e: int, ev: int, captured_by: np.ndarray) -> None:
        """Train mode: put evader ``ev`` of episode ``e`` back at a clear point 20-60 m from its pursuer (with
        ``hidden_target_fraction``, that often behind an obstacle as the pursuer sees it)."""
        world = self.worlds[e]
        assert world is not None
        cfg = self.config
        pursuer = ev - self.n_p if cfg.paired else int(np.nonzero(captured_by)[0][0])
        others = [world.pos[i] for i in np.nonzero(world.alive)[0] if i != ev]
        lo, hi = cfg.respawn_distance
        sep = max(2.0 * cfg.safe_distance + 2.0 * cfg.uav_radius, cfg.capture_distance + 2.0)
        p = self._random_point(e, world.pos[pursuer].copy(), lo, hi, others, sep, self._hide_target(e))
        world.place(ev, p[0], p[1], float(self.rngs[e].uniform(-np.pi, np.pi)))

    # -- step ----------------------------------------------------------------------------------------
    def step(self, actions: np.ndarray, given: np.ndarray | None = None) -> StepResult:
        """Advance every episode that has live agents by one step.

        ``actions [N, M, 2]`` are finite and already clipped to ``[-1, 1]`` (the views validate them); rows
        of finished agents are ignored. ``given [N, M]`` says which rows were given (default: every
        pursuer row); a live evader whose row was not given is flown by the arena's ``evader`` behaviour.
        """
        es = np.flatnonzero(self.live.any(axis=1))
        if not len(es):
            raise RuntimeError("step: every episode has ended; reset one first")
        cfg, n_p = self.config, self.n_p
        live = self.live[es]
        act, fly, flown = _actions_k(actions, es, live, self._pursuer_rows if given is None else given, n_p)
        if len(flown) and not _put_evaders(act, fly, flown, self._evader_actions(es[flown]), n_p):
            name = self.evaders[int(es[flown[0]])].name
            raise ValueError(f"evader: the behaviour {name!r} returned non-finite actions")
        self.last_action[es] = act
        stack, sids = self._geom(es)
        self._advance(es, act, stack, sids)

        clearance = clearance_grid(stack, self.pos, self.alive, es, sids, live, self.counts, cfg.uav_radius)[
            0
        ]
        collided, tgt, captured_by, evader_captured, rewards, term, trunc, leave, n_leave = _judge(
            clearance,
            es,
            live,
            self.pos,
            self._prev_pos,
            self.alive,
            n_p,
            cfg.safe_distance,
            cfg.capture_distance,
            self._fixed,
            cfg.paired,
            cfg.mode == "train",
            self.num_steps,
            cfg.max_steps,
            self.captures,
            self.live,
        )
        captured = captured_by | evader_captured
        if cfg.mode == "train" and evader_captured.any():
            respawn = np.flatnonzero(~term.any(axis=1) & evader_captured.any(axis=1))
            for k in respawn.tolist():
                for ev in np.flatnonzero(evader_captured[k]).tolist():
                    self._respawn(int(es[k]), ev, captured_by[k])
            if len(respawn):
                tgt[respawn] = self._targets(es[respawn])

        causes: dict[int, list[str]] = {}
        if collided.any():
            for k in np.flatnonzero(collided.any(axis=1)).tolist():
                causes[k] = self._collision_causes(int(es[k]), collided[k], clearance[k])
        self._observe(es, live, captured, collided, clearance, tgt, causes)
        self._prev_pos[es] = self.pos[es]
        if n_leave:
            for k, i in zip(*np.nonzero(leave)):
                world = self.worlds[es[k]]
                assert world is not None
                world.remove(int(i))
        return StepResult(es, live, rewards, term, trunc, captured, collided)

    def _advance(self, es: np.ndarray, act: np.ndarray, stack: SceneStack, sids: np.ndarray) -> None:
        """The physics of one step: move the UAVs of episodes ``es`` (scenes ``sids`` of ``stack``) with the
        clipped actions ``act [K, M, 2]``, writing ``pos``, ``heading``, ``speed`` and ``yaw_rate`` (another
        physics backend overrides this; everything the step judges afterwards is shared)."""
        worlds = [self.worlds[e] for e in es]
        near = may_touch(stack, self.pos, self.alive, es, sids, self.config, self._fastest)
        state = (self.pos, self.heading, self.speed, self.yaw_rate, self.alive)
        step_worlds(worlds, act, near, state, es)  # type: ignore[arg-type]

    def _sense(self, es: np.ndarray, rows: np.ndarray, mat: np.ndarray) -> None:
        """Hook for another sensor model: may overwrite the lidar columns 0..23 and their minimum (column 25)
        of the observation rows ``mat [R, 28]`` of ``rows [K, M]`` of episodes ``es`` (this arena's lidar
        is already in them)."""

    def _evader_actions(self, eps: np.ndarray) -> np.ndarray:
        """Actions ``[K, n_e, 2]`` (as the behaviours return them: not clipped, not checked) of the evader
        behaviours of episodes ``eps``.

        Each behaviour sees every evader slot of its episode on every call (the Policy contract), in a fixed
        order; the named ``static`` and ``avoid`` behaviours fly all the episodes in one ``act_many`` call.
        """
        n_p, n_e = self.n_p, self.n_e
        obs = self.last_obs[eps, n_p:]
        pols = [self.evaders[e] for e in eps]
        many = getattr(type(pols[0]), "act_many", None) if self._named_evader else None
        if many is not None:
            out = np.asarray(many(pols, obs, self._i_speed[eps, n_p:], self._i_yaw[eps, n_p:]))
        else:
            out = np.stack(
                [
                    np.asarray(
                        p.act(obs[k], list(self.infos(int(e), range(n_p, self.m)).values())), dtype=np.float64
                    ).reshape(n_e, 2)
                    for k, (p, e) in enumerate(zip(pols, eps.tolist()))
                ]
            )
        return out.reshape(len(eps), n_e, 2)

    def _geom(self, es: np.ndarray) -> tuple[SceneStack, np.ndarray]:
        """The scenes of episodes ``es`` for the kernels: ``(stack, sids)``, episode ``es[k]`` being scene
        ``sids[k]`` of the stack (one episode: its own scene, no batch stack to build)."""
        if len(es) == 1:
            world = self.worlds[int(es[0])]
            assert world is not None
            return world.stack, _SCENE_0
        if self._stack is None:
            self._stack = SceneStack.of(
                [w.scene if w is not None else self._empty_scene for w in self.worlds]
            )
        return self._stack, np.asarray(es, dtype=np.int64)

    def _targets(self, es: np.ndarray) -> np.ndarray:
        """Target row ``[K, M]`` of every UAV of episodes ``es`` (its own row when it has none)."""
        return _targets_k(
            self.pos, self.alive, np.asarray(es, dtype=np.int64), self.n_p, self._fixed, self.config.paired
        )

    def _collision_causes(self, e: int, collided: np.ndarray, clearance: np.ndarray) -> list[str]:
        """What each colliding UAV came too close to: ``"uav"``, ``"wall"`` or ``"obstacle"`` (``""`` if none).

        The nearest surface decides: a UAV body when the clearance is below the static clearance, else
        the site wall or an obstacle, whichever is nearer (computed only on steps with a collision).
        """
        world = self.worlds[e]
        assert world is not None
        causes = [""] * len(collided)
        rows = np.nonzero(collided)[0]
        xy = world.pos[rows]
        static = world.point_clearance(xy)
        hw, hh = world.scene.half_width, world.scene.half_height
        wall = np.minimum(np.minimum(xy[:, 0] + hw, hw - xy[:, 0]), np.minimum(xy[:, 1] + hh, hh - xy[:, 1]))
        for k, i in enumerate(rows.tolist()):
            if clearance[i] < static[k]:
                causes[i] = "uav"
            else:
                causes[i] = "wall" if wall[k] <= static[k] else "obstacle"
        return causes

    # -- observations --------------------------------------------------------------------------------
    def _observe(
        self,
        es: np.ndarray,
        rows: np.ndarray,
        captured: np.ndarray,
        collided: np.ndarray,
        clearance: np.ndarray | None = None,
        tgt: np.ndarray | None = None,
        causes: Mapping[int, list[str]] | None = None,
    ) -> None:
        """Observe the UAVs ``rows [K, M]`` of episodes ``es``: ``last_obs`` and the info snapshots."""
        cfg = self.config
        stack, sids = self._geom(es)
        if clearance is None:
            clearance = clearance_grid(
                stack, self.pos, self.alive, es, sids, rows, self.counts, cfg.uav_radius
            )[0]
        if tgt is None:
            tgt = self._targets(es)
        # every UAV observed is in the world except a pursuer removed on this very step (its lidar is kept)
        mat, dx, dy = _observe_k(
            stack.circles,
            stack.c_off,
            stack.segments,
            stack.s_off,
            es,
            sids,
            rows,
            self.pos,
            self.heading,
            self.alive,
            tgt,
            self.last_obs,
            cfg.lidar_range,
            cfg.uav_radius,
        )
        self._sense(es, rows, mat)
        _snapshot(
            es,
            rows,
            mat,
            np.arctan2(dy, dx),  # numpy's: its rounding is not libm's
            self._obs_low,
            self._obs_high,
            self.pos,
            self.heading,
            self.speed,
            self.yaw_rate,
            self.alive,
            clearance,
            tgt,
            captured,
            collided,
            self.captures,
            self.last_action,
            self.n_p,
            self.last_obs,
            self._i_pos,
            self._i_heading,
            self._i_speed,
            self._i_yaw,
            self._i_clear,
            self._i_tgt,
            self._i_tdist,
            self._i_captured,
            self._i_collided,
            self._i_captures,
            self._i_cause,
            self._i_action,
            self._i_ppos,
            self._i_palive,
        )
        for k, c in (causes or {}).items():
            e = es[k]
            for i in np.nonzero(rows[k])[0].tolist():
                self._i_cause[e, i] = CAUSES.index(c[i])

    def infos(self, e: int, rows: Sequence[int] | range) -> dict[str, dict[str, Any]]:
        """The info dicts of UAVs ``rows`` of episode ``e`` at their last observation (the env's ``infos``)."""
        rl = list(rows)
        names, n_p = self.names, self.n_p
        pos_rows = self._i_pos[e, rl]
        heading_l, speed_l, yaw_l = (
            self._i_heading[e, rl].tolist(),
            self._i_speed[e, rl].tolist(),
            self._i_yaw[e, rl].tolist(),
        )
        clear_l, dist_l = self._i_clear[e, rl].tolist(), self._i_tdist[e, rl].tolist()
        cap_l, col_l = self._i_captured[e, rl].tolist(), self._i_collided[e, rl].tolist()
        n_cap, tgt_l = self._i_captures[e, rl].tolist(), self._i_tgt[e, rl].tolist()
        acts = self._i_action[e, rl]
        pursuer_pos = None
        team = None
        infos: dict[str, dict[str, Any]] = {}
        for k, i in enumerate(rl):
            info = {
                "position": pos_rows[k],
                "heading": heading_l[k],
                "speed": speed_l[k],
                "yaw_rate": yaw_l[k],
                "clearance": clear_l[k],
                "target": names[tgt_l[k]],
                "target_distance": dist_l[k],
                "captured": cap_l[k],
                "collided": col_l[k],
                "collided_with": CAUSES[self._i_cause[e, i]],
                "captures": n_cap[k],
                "action": acts[k],
                "role": "pursuer" if i < n_p else "evader",
            }
            if i >= n_p:
                if pursuer_pos is None:
                    pursuer_pos = self._i_ppos[e][self._i_palive[e]]
                info["pursuer_positions"] = pursuer_pos
            else:
                if team is None:
                    team = self._team_states(e)
                others = self.alive[e, :n_p].copy()
                others[i] = False
                info["teammates"] = team[others]
            infos[names[i]] = info
        return infos

    def _team_states(self, e: int) -> np.ndarray:
        """``float64 [n_pursuers, 4]``: every pursuer's ``x, y`` (m), heading (rad) and speed (m/s) at its
        last observation in episode ``e`` (the radar picture of the ``teammates`` info)."""
        n_p = self.n_p
        return np.column_stack([self._i_pos[e, :n_p], self._i_heading[e, :n_p], self._i_speed[e, :n_p]])

    def radar_states(self, es: np.ndarray, rows: np.ndarray) -> dict[str, np.ndarray]:
        """The radar picture of pursuer slots ``(es[k], rows[k])`` at their last observation, vectorised:
        what the ``position``, ``heading``, ``speed``, ``yaw_rate`` and ``teammates`` infos hold, as
        ``pos [n, 2]``, ``psi``, ``v``, ``w [n]``, ``team [n, n_pursuers, 4]`` (every pursuer's ``x, y``,
        heading, speed) and ``known [n, n_pursuers]`` (the other living pursuers)."""
        es, rows = np.asarray(es, dtype=np.int64), np.asarray(rows, dtype=np.int64)
        n_p = self.n_p
        team = np.concatenate(
            [self._i_pos[es, :n_p], self._i_heading[es, :n_p, None], self._i_speed[es, :n_p, None]], axis=2
        )
        known = self.alive[es, :n_p] & (np.arange(n_p)[None, :] != rows[:, None])
        return {
            "pos": self._i_pos[es, rows].copy(),
            "psi": self._i_heading[es, rows].copy(),
            "v": self._i_speed[es, rows].copy(),
            "w": self._i_yaw[es, rows].copy(),
            "team": team,
            "known": known,
        }

    def info(self, e: int, i: int) -> dict[str, Any]:
        """The info dict of UAV ``i`` of episode ``e`` at its last observation."""
        return self.infos(e, [i])[self.names[i]]
