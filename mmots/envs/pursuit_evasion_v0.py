"""Multi-UAV pursuit-evasion (``pursuit_evasion_v0``): the MMOTS arena as a PettingZoo ``ParallelEnv``.

```python
from mmots.envs import pursuit_evasion_v0
env = pursuit_evasion_v0.parallel_env(n_pursuers=3, mode="game", capture_distance=8.0)
observations, infos = env.reset(seed=0)
while env.agents:
    actions = {a: env.action_space(a).sample() for a in env.agents if a.startswith("pursuer")}
    observations, rewards, terminations, truncations, infos = env.step(actions)
```

| | |
|---|---|
| API | PettingZoo parallel (``parallel_env``); AEC through ``env`` |
| agents | ``pursuer_0 .. pursuer_{n-1}``, ``evader_0 .. evader_{m-1}`` |
| action space | ``Box(-1, 1, (2,), float32)``: ``[a, s]`` as fractions of a_max = 5 m/s^2 (along the heading) and varsigma_max = 3 rad/s^2 |
| observation space | ``Box(float32, (28,))`` in physical units, below |
| site | 610 m (x) by 430 m (y), origin at the centre, walled |
| step | dt = 0.5 s, 6 physics substeps; truncation at ``max_steps`` = 3000 |

**Observation** (the paper's eq. 5), ``float32 [28]``:
``[0:24]`` lidar distances (m, 0 .. ``lidar_range`` = 50): beam k at heading + k * 15 deg, counter-clockwise,
k = 0 straight ahead, from the centroid to the first hit on an obstacle, a wall or another UAV;
``[24]`` distance to the target, centroid to centroid (m); ``[25]`` the smallest lidar reading (m);
``[26]`` heading psi (rad, wrapped to [-pi, pi]); ``[27]`` bearing of the target relative to the heading
(rad, [-pi, pi], counter-clockwise positive). Learners normalise for themselves.

**Targets.** A pursuer's target is its own evader (``paired_targets``, the default in train mode when there
are as many evaders as pursuers: pursuer i chases evader i) or else the nearest evader; an evader's target is
the nearest pursuer.

**Motion.** Unicycle kinematics with the paper's limits, enforced on every substep: speed in [0, 6] m/s
along the heading (no side-slip), yaw rate within +-1.5 rad/s, quadratic air drag; see ``mmots.envs.arena``.
Out-of-range actions are clipped; a wrong shape, NaN/inf or an unknown agent id raises ``ValueError``.

**Rewards** (eqs. 22 and 23), with this precedence on each step for a pursuer: a collision -500; else a
capture +80; else +2 when the distance to its target shrank, -2 when it grew, 0 otherwise (the distance
before the step is measured to the target it has now, so a change of target or a respawn gives no spurious
shaping). An evader gets -500 when it collides or is captured, else 0.

**Collisions and captures.** A UAV collides when its clearance (the exact distance from its centroid to the
nearest obstacle or wall surface, or to the body of another UAV of its own side) falls below
``safe_distance`` (l_min = 6 m). Pursuer-evader closeness is never a collision: the pursuer's goal is to close
in, and a capture happens when a pursuer is within ``capture_distance`` (l_max = 8 m) of its target, centroid
to centroid. A pursuer that collides on the same step cannot capture.

**Modes.**
``"train"`` (stage 1, the paper's 2 v 2): evaders are ``static`` by default; on capture the evader respawns at a
random clear point 20-60 m from its pursuer (with ``hidden_target_fraction``, that often a point behind an
obstacle as the pursuer sees it) and the episode goes on; any collision ends the episode for every
agent (all ``terminations`` True).
``"game"`` (stage 2 and evaluation): n pursuers against one evader (``avoid`` by default); the first capture
terminates every agent (success); a crashed pursuer is terminated and leaves the game while the others go on;
the episode ends when every pursuer has crashed, when the evader collides, or at ``max_steps`` (truncation).

**Evaders.** Every UAV is a PettingZoo agent. Pursuer actions are required in ``step``; an evader whose action
is left out is flown by the ``evader`` behaviour (``static``, ``avoid``, ``flee``, or any Policy/callable, see
``mmots.envs.behaviours``), which draws its randomness from the environment's ``np_random``.

**Infos.** ``infos[agent]``: ``position`` (m, ``float64 [2]``), ``heading`` (rad), ``speed`` (m/s),
``yaw_rate`` (rad/s), ``clearance`` (m), ``target`` (agent id), ``target_distance`` (m), ``captured`` and
``collided`` (events of this step), ``collided_with`` (what a colliding UAV came within ``safe_distance`` of:
``"uav"``, ``"wall"`` or ``"obstacle"``, the nearest one; ``""`` without a collision), ``captures`` (count so
far), ``action`` (the clipped action applied this step), ``role``; evaders also get ``pursuer_positions`` (``[k, 2]``, the living pursuers: the paper's radar).

**Arguments.** The fields of :class:`mmots.envs.ArenaConfig` as keyword arguments (or ``config=``). Start states:
``reset(seed, options={"start": {agent: [x, y, heading], ...}})`` places agents exactly (every agent must be
given); otherwise ``start="random"`` draws clear starts from the seed (pursuers at least 2 * l_min apart; in
train mode evader i 20-60 m from pursuer i, in game mode the evader at least 40 m from every pursuer) and
``start="fig6"`` uses the paper's Fig. 6 positions (pursuers (280, 80), (250, 80), (190, 80), (220, 84), evader
(235, 160), all facing +y) with ``start_jitter`` metres of uniform jitter per coordinate, drawn as the evaluation
protocol draws it (``mmots.envs.starts.fig6_starts``: ``reset(seed=s)`` starts where the protocol's episode of
seed ``s`` does). ``options={"obstacles": [...]}`` replaces the layout for that episode.

**Choices where the paper is ambiguous.** The paper's 430 x 610 m site is laid out 610 m along x so that its
Fig. 6 starts fit; its 3-D dynamics are reduced to the fixed-altitude unicycle above; the obstacle layout of its
Gazebo scene is unknown, so a layout is shipped (``obstacle_layouts/default.json``); clearance is computed
exactly instead of from the 15-degree beams; pursuer-evader proximity is a capture, not a collision.

**Version history.** v0: first release; the ``collided_with`` info key was added later without changing the
dynamics, rewards or observations; the ``start="fig6"`` jitter was later drawn as the evaluation protocol draws
it (a seeded ``fig6`` reset now starts elsewhere than before; explicit starts and ``start="random"`` unchanged);
the ``cluttered`` and ``cluttered_random`` layouts and ``hidden_target_fraction`` (default 0: nothing changes)
were added later.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv
from pettingzoo.utils import parallel_to_aec, wrappers

from mmots.envs.arena import World
from mmots.envs.behaviours import make_behaviour
from mmots.envs.config import ArenaConfig, make_config
from mmots.envs.layouts import resolve_obstacles, validate_obstacles
from mmots.envs.layouts_clutter import line_of_sight_blocked
from mmots.envs.starts import fig6_starts
from mmots.policy import Policy, as_policy

COLLISION_REWARD = -500.0
CAPTURE_REWARD = 80.0
APPROACH_REWARD = 2.0


def pursuer_rewards(
    collided: np.ndarray, captured: np.ndarray, d_before: np.ndarray, d_after: np.ndarray
) -> np.ndarray:
    """Eq. (22) with the precedence collision > capture > approach: ``float64 [n]`` rewards."""
    shaping = np.where(
        d_after < d_before, APPROACH_REWARD, np.where(d_after > d_before, -APPROACH_REWARD, 0.0)
    )
    return np.where(collided, COLLISION_REWARD, np.where(captured, CAPTURE_REWARD, shaping))


def evader_rewards(collided: np.ndarray, captured: np.ndarray) -> np.ndarray:
    """Eq. (23): -500 when the evader collides or is captured, else 0."""
    return np.where(collided | captured, COLLISION_REWARD, 0.0)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


class PursuitEvasionEnv(ParallelEnv):
    """The pursuit-evasion arena (see the module docstring for the full description)."""

    metadata = {
        "name": "pursuit_evasion_v0",
        "render_modes": ["rgb_array"],
        "render_fps": 2,
        "is_parallelizable": True,
    }

    def __init__(self, config: ArenaConfig | Mapping[str, Any] | None = None, **kwargs: Any):
        self.config = cfg = make_config(config, **kwargs)
        self.render_mode = cfg.render_mode
        self.n_p, self.n_e = cfg.n_pursuers, cfg.n_evaders
        self.possible_agents = cfg.agents
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._is_pursuer = np.arange(len(self.possible_agents)) < self.n_p
        role = self._is_pursuer
        self._counts = role[:, None] == role[None, :]  # pairs whose closeness is a collision
        diag = math.hypot(cfg.site_width, cfg.site_height)
        low = np.zeros(28, dtype=np.float32)
        high = np.full(28, cfg.lidar_range, dtype=np.float32)
        low[24], high[24] = 0.0, diag
        low[26:], high[26:] = -np.pi, np.pi
        self._obs_space = spaces.Box(low, high, dtype=np.float32)
        self._obs_low, self._obs_high = low.astype(np.float64), high.astype(np.float64)
        self._act_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        beh = cfg.evader_behaviour
        self.evader_policy: Policy = make_behaviour(beh) if isinstance(beh, str) else as_policy(beh)
        speeds = [cfg.max_speed] * self.n_p + [cfg.evader_max_speed or cfg.max_speed] * self.n_e
        self._max_speeds = speeds
        self.np_random, self._np_random_seed = seeding.np_random(None)
        self.world: World | None = None
        self.obstacles: tuple[dict[str, Any], ...] = ()
        self._zero_obs = np.zeros(28, dtype=np.float32)
        self._set_agents([])
        self.captures = np.zeros(len(self.possible_agents), dtype=np.int64)
        self._last_action = np.zeros((len(self.possible_agents), 2), dtype=np.float32)
        n_p = self.n_p
        # paired targets never change: pursuer i -> evader i (rows after the pursuers)
        self._fixed_targets = None
        if cfg.paired:
            self._fixed_targets = np.arange(len(self.possible_agents))
            self._fixed_targets[:n_p] = np.arange(n_p) + n_p
        elif self.n_e == 1:
            self._fixed_targets = np.arange(len(self.possible_agents))
            self._fixed_targets[:n_p] = n_p

    # -- spaces (the same object on every call) -------------------------------------------------------
    @functools.cache  # noqa: B019 - one entry per agent, lives as long as the env
    def observation_space(self, agent: str) -> spaces.Box:
        return self._obs_space

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Box:
        return self._act_space

    # -- reset ---------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: Mapping[str, Any] | None = None):
        if seed is not None:
            self.np_random, self._np_random_seed = seeding.np_random(seed)
        cfg = self.config
        options = dict(options or {})
        unknown = sorted(set(options) - {"start", "obstacles"})
        if unknown:  # PettingZoo's API test passes foreign keys: tolerate them, but say so
            warnings.warn(
                f"reset: ignoring unknown option keys {unknown}; known: 'start', 'obstacles'", stacklevel=2
            )
        if options.get("obstacles") is not None:
            self.obstacles = validate_obstacles(options["obstacles"], cfg)
        else:
            self.obstacles = resolve_obstacles(cfg, self.np_random)
        self.world = World(cfg, self.obstacles, self._max_speeds)
        m = len(self.possible_agents)
        starts = self._starts(options.get("start"), seed)
        for i, (x, y, psi) in enumerate(starts):
            self.world.place(i, x, y, psi)
        self._set_agents(list(self.possible_agents))
        self.num_steps = 0
        self.captures = np.zeros(m, dtype=np.int64)
        self._last_action = np.zeros((m, 2), dtype=np.float32)
        self._prev_pos = self.world.pos.copy()
        self.evader_policy.reset(self.possible_agents[self.n_p :], self.np_random)
        zeros = np.zeros(m, dtype=bool)
        obs, infos = self._observe(np.arange(m), zeros, zeros)
        self._last_obs, self._last_infos = obs, infos
        if self.render_mode == "rgb_array":
            self._trail: list[np.ndarray] = [self.world.pos.copy()]
        return obs, infos

    def _starts(self, start: Any, seed: int | None) -> list[tuple[float, float, float]]:
        cfg, world = self.config, self.world
        assert world is not None
        if start is not None:
            if not isinstance(start, Mapping):
                raise ValueError(f"options['start']: expected {{agent: [x, y, heading]}}, got {start!r}")
            missing = [a for a in self.possible_agents if a not in start]
            extra = [a for a in start if a not in self._index]
            if extra:
                raise ValueError(f"options['start']: unknown agent {extra[0]!r}")
            if missing:
                raise ValueError(f"options['start']: no start state for {missing[0]!r} (give every agent)")
            out = []
            for a in self.possible_agents:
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
            self._check_starts(out)
            return out
        if cfg.start == "fig6":
            # the evaluation protocol's draw (mmots.envs.starts): reset(seed=s) starts where the protocol's
            # episode of seed s does; an unseeded reset takes the jitter's seed from the env's stream
            if seed is None:
                seed = int(self.np_random.integers(2**32))
            out = fig6_starts(seed, self.n_p, self.n_e, cfg.start_jitter)
            self._check_starts(out)
            return out
        return self._random_starts()

    def _check_starts(self, starts: list[tuple[float, float, float]]) -> None:
        assert self.world is not None
        cfg = self.config
        xy = np.array([s[:2] for s in starts])
        clear = self.world.point_clearance(xy)
        for a, c, p in zip(self.possible_agents, clear, xy):
            if c < cfg.safe_distance:
                where = (
                    "inside an obstacle or outside the site"
                    if c < 0
                    else f"only {c:.3g} m from an obstacle or wall"
                )
                raise ValueError(
                    f"start: {a} at {p.tolist()} is {where} (safe_distance is {cfg.safe_distance} m)"
                )

    def _random_point(
        self,
        near: np.ndarray | None,
        lo: float,
        hi: float,
        avoid: list[np.ndarray],
        sep: float,
        hidden: bool = False,
    ) -> np.ndarray:
        """A clear point (``near is None``: anywhere; else ``lo..hi`` m from ``near``, and with ``hidden``
        behind an obstacle as seen from ``near`` when one of the first 2000 draws is: else any clear one)."""
        cfg, world, rng = self.config, self.world, self.np_random
        assert world is not None
        margin = cfg.safe_distance + 4.0
        fallback = None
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
            if hidden and near is not None and not line_of_sight_blocked(world.scene, near, p)[0]:
                fallback = p if fallback is None else fallback
                continue
            return p
        if fallback is not None:
            return fallback
        raise ValueError("start: could not find a clear start point; the layout is too crowded for the site")

    def _hide_target(self) -> bool:
        """Whether this (re)spawn hides the evader behind an obstacle (``hidden_target_fraction``)."""
        frac = self.config.hidden_target_fraction
        return frac > 0.0 and bool(self.np_random.uniform() < frac)  # no draw at 0: streams unchanged

    def _random_starts(self) -> list[tuple[float, float, float]]:
        cfg, rng = self.config, self.np_random
        sep = 2.0 * cfg.safe_distance + 2.0 * cfg.uav_radius
        pts: list[np.ndarray] = []
        for _ in range(self.n_p):
            pts.append(self._random_point(None, 0, 0, pts, sep))
        for j in range(self.n_e):
            if cfg.mode == "train" and cfg.paired:
                lo, hi = cfg.respawn_distance
                p = self._random_point(
                    pts[j], lo, hi, pts, max(sep, cfg.capture_distance + 2.0), self._hide_target()
                )
            else:
                p = self._random_point(None, 0, 0, pts, max(sep, 40.0))
            pts.append(p)
        return [(float(p[0]), float(p[1]), float(rng.uniform(-np.pi, np.pi))) for p in pts]

    # -- step ----------------------------------------------------------------------------------------
    def _refuse_action_types(self, rows: list[int], vals: list[Any]) -> None:
        """Raise for the first action that is not real numbers (strings, complex); ragged ones pass on.

        Booleans are numbers to numpy (0/1) and are accepted as such, alone or mixed with floats alike.
        """
        for r, v in zip(rows, vals):
            try:
                kind = np.asarray(v).dtype.kind
            except (ValueError, TypeError):
                continue  # ragged: the shape check names it
            if kind not in "fiubO":
                what = {"U": "strings", "S": "bytes", "c": "complex numbers"}.get(kind, repr(kind))
                raise ValueError(
                    f"actions[{self.possible_agents[r]!r}]: expected real numbers, got {what}: {v!r}"
                )

    def _actions(self, actions: Mapping[str, Any]) -> np.ndarray:
        """Validate and clip the step's actions into ``[M, 2]``; fly the evaders that were left out."""
        if not isinstance(actions, Mapping):
            raise ValueError(f"actions: expected a dict {{agent: action}}, got {type(actions).__name__}")
        index, alive = self._index, self._alive_set
        rows, vals = [], []
        for a, v in actions.items():
            i = index.get(a)
            if i is None:
                raise ValueError(f"actions: unknown agent {a!r}; agents are {self.possible_agents}")
            if a in alive:  # a finished agent's action is ignored (wrappers often pass every agent)
                rows.append(i)
                vals.append(v)
        try:
            arr = np.asarray(vals)
            if arr.dtype.kind not in "fiub":  # strings, complex, ragged lists: named per agent below
                self._refuse_action_types(rows, vals)
            arr = np.asarray(arr, dtype=np.float64).reshape(len(vals), -1)
        except (ValueError, TypeError) as e:
            if str(e).startswith("actions["):
                raise
            arr = np.zeros((0, 0))
        if arr.shape != (len(vals), 2):
            for r, v in zip(rows, vals):
                try:
                    shape: Any = np.shape(v)
                except ValueError:
                    shape = "a ragged sequence"
                if shape != (2,):
                    raise ValueError(
                        f"actions[{self.possible_agents[r]!r}]: expected shape (2,), got {shape}"
                    )
        if not np.isfinite(arr).all():
            bad = int(np.nonzero(~np.isfinite(arr).all(axis=1))[0][0])
            raise ValueError(f"actions[{self.possible_agents[rows[bad]]!r}]: not finite: {arr[bad].tolist()}")
        act = np.zeros((len(self.possible_agents), 2), dtype=np.float32)
        act[rows] = np.minimum(np.maximum(arr, -1.0), 1.0)
        given = set(rows)
        for i in self._alive_pursuer_rows:
            if i not in given:
                raise ValueError(
                    f"actions: missing action for {self.possible_agents[i]!r} (every living pursuer needs one)"
                )
        fly = [i for i in self._alive_evader_rows if i not in given]
        if fly:
            names, n_p = self.possible_agents, self.n_p
            # the behaviour sees every evader slot on every call (the Policy contract), in a fixed order
            ev_names = names[n_p:]
            obs = np.stack([self._last_obs.get(a, self._zero_obs) for a in ev_names])
            infos = [self._last_infos.get(a, {}) for a in ev_names]
            out = np.asarray(self.evader_policy.act(obs, infos), dtype=np.float64).reshape(len(ev_names), 2)
            if not np.isfinite(out).all():
                raise ValueError(
                    f"evader: the behaviour {self.evader_policy.name!r} returned non-finite actions"
                )
            act[fly] = np.minimum(np.maximum(out[np.asarray(fly) - n_p], -1.0), 1.0)
        return act

    def _set_agents(self, agents: list[str]) -> None:
        self.agents = agents
        self._alive_set = set(agents)
        rows = [self._index[a] for a in agents]
        self._alive_pursuer_rows = [i for i in rows if i < self.n_p]
        self._alive_evader_rows = [i for i in rows if i >= self.n_p]

    def step(self, actions: Mapping[str, Any]):
        if self.world is None:
            raise RuntimeError("step() called before reset()")
        if not self.agents:
            raise RuntimeError("step() called after the episode ended; call reset()")
        cfg, world, n_p = self.config, self.world, self.n_p
        act = self._actions(actions)
        self._last_action = act
        world.step(act)
        self.num_steps += 1
        live_rows = np.array([self._index[a] for a in self.agents], dtype=np.intp)
        m = len(self.possible_agents)
        alive = world.alive

        clearance = np.full(m, np.inf)
        clearance[live_rows] = world.clearance(live_rows, self._counts)
        collided = clearance < cfg.safe_distance
        tgt = self._targets()
        pos = world.pos
        delta = pos[tgt] - pos
        d_now = np.hypot(delta[:, 0], delta[:, 1])
        prev = self._prev_pos
        d_before = np.hypot(prev[tgt, 0] - prev[:, 0], prev[tgt, 1] - prev[:, 1])
        captured_by = self._is_pursuer & alive & ~collided & (d_now <= cfg.capture_distance) & alive[tgt]
        evader_captured = np.zeros(m, dtype=bool)
        evader_captured[tgt[captured_by]] = True

        rewards = np.empty(m)
        rewards[:n_p] = pursuer_rewards(collided[:n_p], captured_by[:n_p], d_before[:n_p], d_now[:n_p])
        rewards[n_p:] = evader_rewards(collided[n_p:], evader_captured[n_p:])
        self.captures += captured_by | evader_captured  # made by pursuers, suffered by evaders

        term = np.zeros(m, dtype=bool)
        live_collided = collided & alive
        if cfg.mode == "train":
            if live_collided.any():
                term[:] = True
            elif evader_captured.any():
                for e in np.nonzero(evader_captured)[0]:
                    self._respawn(int(e), captured_by)
                tgt = self._targets()
        else:
            if evader_captured.any() or live_collided[n_p:].any():
                term[:] = True
            else:
                term[:n_p] = collided[:n_p]
                if (term[:n_p] | ~alive[:n_p]).all():
                    term[:] = True
        trunc = ~term if self.num_steps >= cfg.max_steps else np.zeros(m, dtype=bool)

        causes = self._collision_causes(collided, clearance) if collided.any() else None
        obs, infos = self._observe(live_rows, captured_by | evader_captured, collided, clearance, tgt, causes)
        names = self.possible_agents
        live = live_rows.tolist()
        rew_l, term_l, trunc_l = rewards.tolist(), term.tolist(), trunc.tolist()
        rew = {names[i]: rew_l[i] for i in live}
        terminations = {names[i]: term_l[i] for i in live}
        truncations = {names[i]: trunc_l[i] for i in live}
        self._prev_pos = pos.copy()
        if cfg.mode == "game" and not term.all():
            for i in live:
                if term_l[i] and i < n_p:
                    world.remove(i)  # a crashed pursuer leaves the game
        self._set_agents([names[i] for i in live if not (term_l[i] or trunc_l[i])])
        self._last_obs, self._last_infos = obs, infos
        if self.render_mode == "rgb_array":
            self._trail.append(world.pos.copy())
        return obs, rew, terminations, truncations, infos

    def _respawn(self, e: int, captured_by: np.ndarray) -> None:
        """Train mode: put evader ``e`` back at a clear point 20-60 m from its pursuer."""
        world = self.world
        assert world is not None
        cfg = self.config
        pursuer = e - self.n_p if cfg.paired else int(np.nonzero(captured_by)[0][0])
        others = [world.pos[i] for i in np.nonzero(world.alive)[0] if i != e]
        lo, hi = cfg.respawn_distance
        sep = max(2.0 * cfg.safe_distance + 2.0 * cfg.uav_radius, cfg.capture_distance + 2.0)
        p = self._random_point(world.pos[pursuer].copy(), lo, hi, others, sep, self._hide_target())
        world.place(e, p[0], p[1], float(self.np_random.uniform(-np.pi, np.pi)))
        self._prev_pos[e] = world.pos[e]  # no shaping across a respawn: the distance is measured afresh

    # -- observations --------------------------------------------------------------------------------
    def _targets(self) -> np.ndarray:
        """Target row of every UAV (its own row when it has none)."""
        world = self.world
        assert world is not None
        m, n_p = len(self.possible_agents), self.n_p
        alive = world.alive
        pos = world.pos
        if self._fixed_targets is not None and alive[n_p:].all():
            tgt = self._fixed_targets.copy()
        else:
            tgt = np.arange(m)
            ev_alive = np.nonzero(alive[n_p:])[0] + n_p
            if self.config.paired:
                tgt[:n_p] = np.arange(n_p) + n_p
            elif len(ev_alive) == 1:
                tgt[:n_p] = ev_alive[0]
            elif len(ev_alive):
                d = np.linalg.norm(pos[:n_p, None] - pos[None, ev_alive], axis=2)
                tgt[:n_p] = ev_alive[d.argmin(axis=1)]
        pu_alive = np.nonzero(alive[:n_p])[0]
        if len(pu_alive):
            dx = pos[n_p:, None, 0] - pos[None, pu_alive, 0]
            dy = pos[n_p:, None, 1] - pos[None, pu_alive, 1]
            tgt[n_p:] = pu_alive[(dx * dx + dy * dy).argmin(axis=1)]
        return tgt

    def _collision_causes(self, collided: np.ndarray, clearance: np.ndarray) -> list[str]:
        """What each colliding UAV came too close to: ``"uav"``, ``"wall"`` or ``"obstacle"`` (``""`` if none).

        The nearest surface decides: a UAV body when the clearance is below the static clearance, else
        the site wall or an obstacle, whichever is nearer (computed only on steps with a collision).
        """
        world = self.world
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

    def _observe(
        self,
        rows: np.ndarray,
        captured: np.ndarray,
        collided: np.ndarray,
        clearance: np.ndarray | None = None,
        tgt: np.ndarray | None = None,
        causes: list[str] | None = None,
    ):
        world = self.world
        assert world is not None
        names = self.possible_agents
        rows = np.asarray(rows, dtype=np.intp)
        alive = world.alive
        if clearance is None:
            clearance = np.full(len(names), np.inf)
            clearance[rows] = world.clearance(rows, self._counts)
        if tgt is None:
            tgt = self._targets()
        pos, heading = world.pos, world.heading
        delta = pos[tgt[rows]] - pos[rows]
        mat = np.empty((len(rows), 28))
        seen = alive[rows]
        if seen.all():
            mat[:, :24] = world.lidar(rows)
        else:  # a pursuer removed this very step keeps its last reading
            if seen.any():
                mat[seen, :24] = world.lidar(rows[seen])
            for j in np.nonzero(~seen)[0]:
                mat[j, :24] = self._last_obs[names[rows[j]]][:24]
        mat[:, 24] = np.hypot(delta[:, 0], delta[:, 1])
        mat[:, 25] = mat[:, :24].min(axis=1)
        mat[:, 26] = heading[rows]
        mat[:, 27] = _wrap(np.arctan2(delta[:, 1], delta[:, 0]) - heading[rows])
        mat = np.minimum(np.maximum(mat, self._obs_low), self._obs_high).astype(np.float32)
        rl = rows.tolist()
        pos_rows = pos[rows]
        heading_l, speed_l, yaw_l = (
            heading[rows].tolist(),
            world.speed[rows].tolist(),
            world.yaw_rate[rows].tolist(),
        )
        clear_l, dist_l = clearance[rows].tolist(), mat[:, 24].tolist()
        cap_l, col_l, n_cap = captured[rows].tolist(), collided[rows].tolist(), self.captures[rows].tolist()
        tgt_l = tgt[rows].tolist()
        acts = self._last_action[rows]
        pursuer_pos = None
        obs: dict[str, np.ndarray] = {}
        infos: dict[str, dict[str, Any]] = {}
        for k, i in enumerate(rl):
            a = names[i]
            obs[a] = mat[k]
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
                "collided_with": causes[i] if causes is not None else "",
                "captures": n_cap[k],
                "action": acts[k],
                "role": "pursuer" if i < self.n_p else "evader",
            }
            if i >= self.n_p:
                if pursuer_pos is None:
                    pursuer_pos = pos[: self.n_p][alive[: self.n_p]]
                info["pursuer_positions"] = pursuer_pos
            infos[a] = info
        return obs, infos

    # -- rendering -----------------------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            return None
        from mmots.envs.render import render_frame

        assert self.world is not None
        return render_frame(
            self.config,
            self.obstacles,
            self.world.pos,
            self.world.heading,
            self.world.alive,
            self.n_p,
            np.asarray(self._trail),
        )

    def close(self) -> None:
        self.world = None

    def state(self) -> np.ndarray:
        """Global state ``float32 [M, 5]``: x, y (m), heading (rad), speed (m/s), alive (0/1) per UAV."""
        w = self.world
        assert w is not None
        return np.column_stack([w.pos, w.heading, w.speed, w.alive]).astype(np.float32)


def parallel_env(config: ArenaConfig | Mapping[str, Any] | None = None, **kwargs: Any) -> PursuitEvasionEnv:
    """The PettingZoo parallel environment; keyword arguments are :class:`ArenaConfig` fields."""
    return PursuitEvasionEnv(config, **kwargs)


def env(config: ArenaConfig | Mapping[str, Any] | None = None, **kwargs: Any):
    """The AEC version (``parallel_to_aec``), with PettingZoo's order-enforcing wrapper."""
    aec = parallel_to_aec(parallel_env(config, **kwargs))
    return wrappers.OrderEnforcingWrapper(aec)


raw_env = parallel_env


if __name__ == "__main__":  # a heuristic demo: scripted pursuers against the avoiding evader
    from mmots.envs.behaviours import ScriptedPursuer

    demo = parallel_env(n_pursuers=3, start="fig6", start_jitter=5.0)
    observations, infos = demo.reset(seed=0)
    pilot = ScriptedPursuer()
    pilot.reset([a for a in demo.agents if a.startswith("pursuer")], demo.np_random)
    totals = dict.fromkeys(demo.possible_agents, 0.0)
    while demo.agents:
        pursuers = [f"pursuer_{i}" for i in range(demo.n_p)]
        obs = np.stack([observations.get(a, np.zeros(28, np.float32)) for a in pursuers])
        acts = pilot.act(obs)
        observations, rewards, terminations, truncations, infos = demo.step(
            {a: acts[i] for i, a in enumerate(pursuers) if a in demo.agents}
        )
        for a, r in rewards.items():
            totals[a] += r
    print(f"episode over after {demo.num_steps} steps; returns: {totals}")
