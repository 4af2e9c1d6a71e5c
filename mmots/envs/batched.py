"""Many episodes of one arena stepped in one call: the one implementation of the game behind every view.

:class:`BatchedArena` holds ``N`` episodes of one :class:`~mmots.envs.ArenaConfig`. The rigid-body physics
stays pymunk, one space per episode (:class:`~mmots.envs.arena.World`); everything around it is computed for
all episodes at once: the kinematics of every body (one numba call), lidar and clearances of all episodes x
UAVs x beams (one numba call each, over a :class:`~mmots.envs.lidar.SceneStack`), observations, rewards,
terminations and the scripted evaders (``act_many``). Info dicts are built only when asked for
(:meth:`BatchedArena.infos`, :meth:`BatchedArena.info`), from snapshots taken when the agent was observed.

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

from mmots.envs.arena import World, may_touch, step_worlds
from mmots.envs.behaviours import make_behaviour
from mmots.envs.config import ArenaConfig, make_config
from mmots.envs.layouts import resolve_obstacles, validate_obstacles
from mmots.envs.lidar import SceneStack, StaticScene, clearance_rows, lidar_rows
from mmots.envs.starts import fig6_starts
from mmots.policy import Policy, as_policy

COLLISION_REWARD = -500.0
CAPTURE_REWARD = 80.0
APPROACH_REWARD = 2.0
OBS_DIM = 28


def pursuer_rewards(
    collided: np.ndarray, captured: np.ndarray, d_before: np.ndarray, d_after: np.ndarray
) -> np.ndarray:
    """Eq. (22) with the precedence collision > capture > approach: ``float64`` rewards, elementwise."""
    shaping = np.where(
        d_after < d_before, APPROACH_REWARD, np.where(d_after > d_before, -APPROACH_REWARD, 0.0)
    )
    return np.where(collided, COLLISION_REWARD, np.where(captured, CAPTURE_REWARD, shaping))


def evader_rewards(collided: np.ndarray, captured: np.ndarray) -> np.ndarray:
    """Eq. (23): -500 when the evader collides or is captured, else 0."""
    return np.where(collided | captured, COLLISION_REWARD, 0.0)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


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
        # paired targets never change: pursuer i -> evader i (rows after the pursuers)
        self._fixed_targets: np.ndarray | None = None
        if cfg.paired:
            self._fixed_targets = np.arange(m)
            self._fixed_targets[:n_p] = np.arange(n_p) + n_p
        elif n_e == 1:
            self._fixed_targets = np.arange(m)
            self._fixed_targets[:n_p] = n_p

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
        self._i_cause = np.full((n, m), "", dtype=object)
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
        self._observe(np.array([e]), self.live[e : e + 1].copy(), zeros, zeros)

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

    def _random_point(
        self, e: int, near: np.ndarray | None, lo: float, hi: float, avoid: list[np.ndarray], sep: float
    ) -> np.ndarray:
        cfg, world, rng = self.config, self.worlds[e], self.rngs[e]
        assert world is not None
        margin = cfg.safe_distance + 4.0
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

    def _random_starts(self, e: int) -> list[tuple[float, float, float]]:
        cfg, rng = self.config, self.rngs[e]
        sep = 2.0 * cfg.safe_distance + 2.0 * cfg.uav_radius
        pts: list[np.ndarray] = []
        for _ in range(self.n_p):
            pts.append(self._random_point(e, None, 0, 0, pts, sep))
        for j in range(self.n_e):
            if cfg.mode == "train" and cfg.paired:
                lo, hi = cfg.respawn_distance
                p = self._random_point(e, pts[j], lo, hi, pts, max(sep, cfg.capture_distance + 2.0))
            else:
                p = self._random_point(e, None, 0, 0, pts, max(sep, 40.0))
            pts.append(p)
        return [(float(p[0]), float(p[1]), float(rng.uniform(-np.pi, np.pi))) for p in pts]

    def _respawn(self, e: int, ev: int, captured_by: np.ndarray) -> None:
        """Train mode: put evader ``ev`` of episode ``e`` back at a clear point 20-60 m from its pursuer."""
        world = self.worlds[e]
        assert world is not None
        cfg = self.config
        pursuer = ev - self.n_p if cfg.paired else int(np.nonzero(captured_by)[0][0])
        others = [world.pos[i] for i in np.nonzero(world.alive)[0] if i != ev]
        lo, hi = cfg.respawn_distance
        sep = max(2.0 * cfg.safe_distance + 2.0 * cfg.uav_radius, cfg.capture_distance + 2.0)
        p = self._random_point(e, world.pos[pursuer].copy(), lo, hi, others, sep)
        world.place(ev, p[0], p[1], float(self.rngs[e].uniform(-np.pi, np.pi)))

    # -- step ----------------------------------------------------------------------------------------
    def step(self, actions: np.ndarray, given: np.ndarray | None = None) -> StepResult:
        """Advance every episode that has live agents by one step.

        ``actions [N, M, 2]`` are finite and already clipped to ``[-1, 1]`` (the views validate them); rows
        of finished agents are ignored. ``given [N, M]`` says which rows were given (default: every
        pursuer row); a live evader whose row was not given is flown by the arena's ``evader`` behaviour.
        """
        es = np.nonzero(self.live.any(axis=1))[0]
        if not len(es):
            raise RuntimeError("step: every episode has ended; reset one first")
        cfg, n_p, m = self.config, self.n_p, self.m
        live = self.live[es]
        if given is None:
            given = np.broadcast_to(self.is_pursuer, (self.n, m))
        use = live & given[es]
        act = np.where(use[..., None], actions[es], np.float32(0.0)).astype(np.float32)
        fly = live & ~given[es] & ~self.is_pursuer
        flown = np.nonzero(fly.any(axis=1))[0]
        if len(flown):
            ev = self._evader_actions(es[flown])
            sub = act[flown, n_p:]
            act[flown, n_p:] = np.where(fly[flown, n_p:, None], ev, sub)
        self.last_action[es] = act
        worlds = [self.worlds[e] for e in es]
        stack, pos, _, alive, ids = self._geom(es)
        kk, ii = np.nonzero(self.alive[es])
        near = np.zeros((len(es), m), dtype=bool)
        near[kk, ii] = may_touch(stack, pos, alive, ids[kk], ii, cfg, self._fastest)
        step_worlds(worlds, act, near)  # type: ignore[arg-type]
        self.num_steps[es] += 1

        kk, ii = np.nonzero(live)
        clearance = np.full((len(es), m), np.inf)
        clearance[kk, ii] = clearance_rows(stack, pos, alive, ids[kk], ii, self.counts, cfg.uav_radius)[0]
        collided = clearance < cfg.safe_distance
        tgt = self._targets(es)
        pos_k, prev, alive_k = self.pos[es], self._prev_pos[es], self.alive[es]
        at = np.take_along_axis(pos_k, tgt[..., None], axis=1)
        delta = at - pos_k
        d_now = np.hypot(delta[..., 0], delta[..., 1])
        pt = np.take_along_axis(prev, tgt[..., None], axis=1)
        d_before = np.hypot(pt[..., 0] - prev[..., 0], pt[..., 1] - prev[..., 1])
        alive_t = np.take_along_axis(alive_k, tgt, axis=1)
        captured_by = self.is_pursuer & alive_k & ~collided & (d_now <= cfg.capture_distance) & alive_t
        evader_captured = np.zeros_like(captured_by)
        ck, ci = np.nonzero(captured_by)
        evader_captured[ck, tgt[ck, ci]] = True

        rewards = np.empty((len(es), m))
        rewards[:, :n_p] = pursuer_rewards(
            collided[:, :n_p], captured_by[:, :n_p], d_before[:, :n_p], d_now[:, :n_p]
        )
        rewards[:, n_p:] = evader_rewards(collided[:, n_p:], evader_captured[:, n_p:])
        captured = captured_by | evader_captured
        self.captures[es] += captured  # made by pursuers, suffered by evaders

        term = np.zeros((len(es), m), dtype=bool)
        live_collided = collided & alive_k
        if cfg.mode == "train":
            crash = live_collided.any(axis=1)
            term[crash] = True
            respawn = np.nonzero(~crash & evader_captured.any(axis=1))[0]
            for k in respawn.tolist():
                for ev in np.nonzero(evader_captured[k])[0].tolist():
                    self._respawn(int(es[k]), ev, captured_by[k])
            if len(respawn):
                tgt[respawn] = self._targets(es[respawn])
        else:
            end = evader_captured.any(axis=1) | live_collided[:, n_p:].any(axis=1)
            term[end] = True
            rest = ~end
            term[rest, :n_p] = collided[rest, :n_p]
            term[rest & (term[:, :n_p] | ~alive_k[:, :n_p]).all(axis=1)] = True
        trunc = ~term & (self.num_steps[es] >= cfg.max_steps)[:, None]

        causes: dict[int, list[str]] = {}
        for k in np.nonzero(collided.any(axis=1))[0].tolist():
            causes[k] = self._collision_causes(int(es[k]), collided[k], clearance[k])
        self._observe(es, live, captured, collided, clearance, tgt, causes)
        self._prev_pos[es] = self.pos[es]
        if cfg.mode == "game":
            crashed = live & term & self.is_pursuer & ~np.asarray(term.all(axis=1))[:, None]
            for k, i in zip(*np.nonzero(crashed)):
                world = self.worlds[es[k]]
                assert world is not None
                world.remove(int(i))  # a crashed pursuer leaves the game
        self.live[es] = live & ~(term | trunc)
        return StepResult(es, live, rewards, term, trunc, captured, collided)

    def _evader_actions(self, eps: np.ndarray) -> np.ndarray:
        """Actions ``float64 [K, n_e, 2]`` (clipped) of the evader behaviours of episodes ``eps``.

        Each behaviour sees every evader slot of its episode on every call (the Policy contract), in a fixed
        order; the named ``static`` and ``avoid`` behaviours fly all the episodes in one ``act_many`` call.
        """
        n_p, n_e = self.n_p, self.n_e
        obs = self.last_obs[eps, n_p:]
        pols = [self.evaders[e] for e in eps]
        many = getattr(type(pols[0]), "act_many", None) if self._named_evader else None
        if many is not None:
            out = np.asarray(
                many(pols, obs, self._i_speed[eps, n_p:], self._i_yaw[eps, n_p:]), dtype=np.float64
            )
        else:
            out = np.stack(
                [
                    np.asarray(
                        p.act(obs[k], list(self.infos(int(e), range(n_p, self.m)).values())), dtype=np.float64
                    ).reshape(n_e, 2)
                    for k, (p, e) in enumerate(zip(pols, eps.tolist()))
                ]
            )
        out = out.reshape(len(eps), n_e, 2)
        if not np.isfinite(out).all():
            raise ValueError(f"evader: the behaviour {pols[0].name!r} returned non-finite actions")
        return np.minimum(np.maximum(out, -1.0), 1.0)

    def _geom(self, es: np.ndarray) -> tuple[SceneStack, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The kernels' inputs for episodes ``es``: ``(stack, pos, heading, alive, ids)``, ``ids[k]`` being
        ``es[k]``'s row in them (one episode: its own scene and views, no batch stack to build)."""
        if len(es) == 1:
            e = int(es[0])
            world = self.worlds[e]
            assert world is not None
            sl = slice(e, e + 1)
            return world.stack, self.pos[sl], self.heading[sl], self.alive[sl], np.zeros(1, dtype=np.int64)
        if self._stack is None:
            self._stack = SceneStack.of(
                [w.scene if w is not None else self._empty_scene for w in self.worlds]
            )
        return self._stack, self.pos, self.heading, self.alive, np.asarray(es, dtype=np.int64)

    def _targets(self, es: np.ndarray) -> np.ndarray:
        """Target row ``[K, M]`` of every UAV of episodes ``es`` (its own row when it has none)."""
        m, n_p = self.m, self.n_p
        alive, pos = self.alive[es], self.pos[es]
        tgt = np.tile(np.arange(m), (len(es), 1))
        ev_all = alive[:, n_p:].all(axis=1)
        if self._fixed_targets is not None:
            tgt[ev_all] = self._fixed_targets
            rest = np.nonzero(~ev_all)[0]
        else:
            rest = np.arange(len(es))
        for k in rest.tolist():
            ev_alive = np.nonzero(alive[k, n_p:])[0] + n_p
            if self.config.paired:
                tgt[k, :n_p] = np.arange(n_p) + n_p
            elif len(ev_alive) == 1:
                tgt[k, :n_p] = ev_alive[0]
            elif len(ev_alive):
                d = np.linalg.norm(pos[k, :n_p, None] - pos[k, None, ev_alive], axis=2)
                tgt[k, :n_p] = ev_alive[d.argmin(axis=1)]
        dx = pos[:, n_p:, None, 0] - pos[:, None, :n_p, 0]
        dy = pos[:, n_p:, None, 1] - pos[:, None, :n_p, 1]
        d2 = np.where(alive[:, None, :n_p], dx * dx + dy * dy, np.inf)
        some = alive[:, :n_p].any(axis=1)
        tgt[some, n_p:] = d2[some].argmin(axis=2)
        return tgt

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
        stack, pos, heading, alive, ids = self._geom(es)
        kk, ii = np.nonzero(rows)
        if clearance is None:
            clearance = np.full(rows.shape, np.inf)
            clearance[kk, ii] = clearance_rows(stack, pos, alive, ids[kk], ii, self.counts, cfg.uav_radius)[0]
        if tgt is None:
            tgt = self._targets(es)
        ee = es[kk]
        ti = tgt[kk, ii]
        here = self.pos[ee, ii]
        delta = self.pos[ee, ti] - here
        hd = self.heading[ee, ii]
        mat = np.empty((len(kk), OBS_DIM))
        seen = self.alive[ee, ii]
        if seen.all():
            mat[:, :24] = lidar_rows(stack, pos, heading, alive, ids[kk], ii, cfg.lidar_range, cfg.uav_radius)
        else:  # a UAV already out of the world keeps its last reading
            if seen.any():
                mat[seen, :24] = lidar_rows(
                    stack, pos, heading, alive, ids[kk[seen]], ii[seen], cfg.lidar_range, cfg.uav_radius
                )
            mat[~seen, :24] = self.last_obs[ee[~seen], ii[~seen], :24]
        mat[:, 24] = np.hypot(delta[:, 0], delta[:, 1])
        mat[:, 25] = mat[:, :24].min(axis=1)
        mat[:, 26] = hd
        mat[:, 27] = _wrap(np.arctan2(delta[:, 1], delta[:, 0]) - hd)
        mat32 = np.minimum(np.maximum(mat, self._obs_low), self._obs_high).astype(np.float32)
        self.last_obs[ee, ii] = mat32
        self._i_pos[ee, ii] = here
        self._i_heading[ee, ii] = hd
        self._i_speed[ee, ii] = self.speed[ee, ii]
        self._i_yaw[ee, ii] = self.yaw_rate[ee, ii]
        self._i_clear[ee, ii] = clearance[kk, ii]
        self._i_tgt[ee, ii] = ti
        self._i_tdist[ee, ii] = mat32[:, 24]
        self._i_captured[ee, ii] = captured[kk, ii]
        self._i_collided[ee, ii] = collided[kk, ii]
        self._i_cause[ee, ii] = ""
        for k, c in (causes or {}).items():
            e = es[k]
            for i in np.nonzero(rows[k])[0].tolist():
                self._i_cause[e, i] = c[i]
        self._i_captures[ee, ii] = self.captures[ee, ii]
        self._i_action[ee, ii] = self.last_action[ee, ii]
        radar = es[rows[:, self.n_p :].any(axis=1)]
        self._i_ppos[radar] = self.pos[radar, : self.n_p]
        self._i_palive[radar] = self.alive[radar, : self.n_p]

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
                "collided_with": self._i_cause[e, i],
                "captures": n_cap[k],
                "action": acts[k],
                "role": "pursuer" if i < n_p else "evader",
            }
            if i >= n_p:
                if pursuer_pos is None:
                    pursuer_pos = self._i_ppos[e][self._i_palive[e]]
                info["pursuer_positions"] = pursuer_pos
            infos[names[i]] = info
        return infos

    def info(self, e: int, i: int) -> dict[str, Any]:
        """The info dict of UAV ``i`` of episode ``e`` at its last observation."""
        return self.infos(e, [i])[self.names[i]]
