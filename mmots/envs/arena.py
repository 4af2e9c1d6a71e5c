"""The physical world of one episode: a pymunk space with static obstacles, walls and UAV bodies.

The world integrates the UAV motion model of the paper restricted to a fixed altitude: each UAV has a
position, a heading psi, a forward speed v (no side-slip: the velocity follows the heading) and a yaw rate
omega. An action ``[a, s]`` in ``[-1, 1]^2`` commands the acceleration ``a * a_max`` along the heading and the
angular acceleration ``s * varsigma_max``. On every physics substep of length ``h = dt / substeps``::

    v     <- clip(v + (a * a_max - k * v**2) * h, 0, v_max)        # quadratic air drag k
    omega <- clip(omega + s * varsigma_max * h, -omega_max, omega_max)
    psi   <- wrap(psi + omega * h)
    body.velocity <- v * (cos psi, sin psi);  space.step(h)       # pymunk moves and resolves contacts

pymunk has no continuous collision detection, so the configuration bounds the distance a body may move in one
substep (``v_max * h <= radius``), and walls are thick boxes outside the site.

A :class:`World` is one episode (one pymunk space); :func:`step_worlds` advances many at once: the
kinematics of every body of every world in one numba call, then each world's pymunk substeps.
``World.step`` is the one-world case of it. A world's state arrays may be views into a batch's arrays
(``mmots.envs.batched``), which then reads every episode's state without copying.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pymunk
from numba import njit

try:  # pymunk's property wrappers cost ~2 us a call; the substep loop calls chipmunk directly
    from pymunk._chipmunk_cffi import lib as _cp
except ImportError:  # pragma: no cover - other pymunk builds: the public properties
    _cp = None

from mmots.envs.config import ArenaConfig
from mmots.envs.lidar import (
    SceneStack,
    StaticScene,
    clearance_grid,
    clearance_rows,
    kinematics,
    lidar_rows,
    static_clearance,
)

_WALL_THICKNESS = 20.0


class World:
    """pymunk bodies plus numpy state for ``len(max_speeds)`` UAVs (see the module docstring)."""

    def __init__(
        self,
        cfg: ArenaConfig,
        obstacles: Sequence[Mapping[str, Any]],
        max_speeds: Sequence[float],
        state: Mapping[str, np.ndarray] | None = None,
    ):
        """``state``: optional arrays to hold the UAV state in place (``pos [M, 2]``, ``heading``, ``speed``,
        ``yaw_rate`` ``[M]`` float64, ``alive [M]`` bool), e.g. views of a batch's arrays; they are zeroed."""
        self.cfg = cfg
        self.obstacles = tuple(obstacles)
        self.scene = StaticScene.build(self.obstacles, cfg.half_width, cfg.half_height)
        self._stack: SceneStack | None = None
        self.space = space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        # resolve overlaps within a substep or two (the default bias is tuned for 60 Hz steps)
        space.collision_bias = 1e-6  # fraction of an overlap left after 1 s
        space.collision_slop = 0.01
        sb = space.static_body
        shape: pymunk.Shape
        for o in self.obstacles:
            if o["type"] == "circle":
                shape = pymunk.Circle(sb, o["radius"], offset=tuple(o["center"]))
            else:
                shape = pymunk.Poly(sb, [tuple(v) for v in o["vertices"]])
            shape.friction = 0.0
            space.add(shape)
        w, h, t = cfg.half_width, cfg.half_height, _WALL_THICKNESS
        for x0, y0, x1, y1 in (
            (-w - t, -h - t, w + t, -h),
            (-w - t, h, w + t, h + t),
            (-w - t, -h, -w, h),
            (w, -h, w + t, h),
        ):
            wall = pymunk.Poly(sb, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
            wall.friction = 0.0
            space.add(wall)
        m = len(max_speeds)
        self.bodies: list[pymunk.Body] = []
        self.shapes: list[pymunk.Circle] = []
        for i in range(m):
            body = pymunk.Body(cfg.mass, cfg.inertia)
            shape = pymunk.Circle(body, cfg.uav_radius)
            shape.friction = 0.0
            shape.filter = pymunk.ShapeFilter(group=i + 1)  # a UAV's own beams never hit itself
            self.bodies.append(body)
            self.shapes.append(shape)
        self._handles = [b._body for b in self.bodies] if _cp is not None else list(self.bodies)
        self._active: list[int] = []  # the rows of the bodies in the space, ascending
        self.max_speed = np.asarray(max_speeds, dtype=np.float64)
        if state is None:
            state = {
                "pos": np.zeros((m, 2)),
                "heading": np.zeros(m),
                "speed": np.zeros(m),
                "yaw_rate": np.zeros(m),
                "alive": np.zeros(m, dtype=bool),
            }
        self.pos, self.heading, self.speed = state["pos"], state["heading"], state["speed"]
        self.yaw_rate, self.alive = state["yaw_rate"], state["alive"]
        for arr in (self.pos, self.heading, self.speed, self.yaw_rate, self.alive):
            arr[...] = 0

    # -- bodies -------------------------------------------------------------------------------------
    def place(self, i: int, x: float, y: float, heading: float) -> None:
        """Put UAV ``i`` at ``(x, y)`` (m) with ``heading`` (rad), at rest; adds it to the space if needed."""
        body = self.bodies[i]
        if not self.alive[i]:
            self.space.add(body, self.shapes[i])
            self.alive[i] = True
            self._active = np.flatnonzero(self.alive).tolist()
        body.position = (float(x), float(y))
        body.velocity = (0.0, 0.0)
        body.angular_velocity = 0.0
        body.angle = float(heading)
        self.pos[i] = (x, y)
        self.heading[i] = _wrap(float(heading))
        self.speed[i] = 0.0
        self.yaw_rate[i] = 0.0
        self.space.reindex_shapes_for_body(body)

    def remove(self, i: int) -> None:
        """Take UAV ``i`` out of the world (a crashed pursuer leaves the game)."""
        if self.alive[i]:
            self.space.remove(self.bodies[i], self.shapes[i])
            self.alive[i] = False
            self._active = np.flatnonzero(self.alive).tolist()
            self.speed[i] = 0.0
            self.yaw_rate[i] = 0.0

    # -- dynamics -----------------------------------------------------------------------------------
    @property
    def stack(self) -> SceneStack:
        """This world's scene as a one-episode :class:`SceneStack` (for the batched kernels)."""
        if self._stack is None:
            self._stack = SceneStack.of([self.scene])
        return self._stack

    def step(self, actions: np.ndarray) -> None:
        """Advance ``dt`` with ``actions [M, 2]`` already clipped to ``[-1, 1]`` (rows of dead UAVs ignored)."""
        zero = np.zeros(1, dtype=np.int64)
        fastest = float(self.max_speed.max())
        near = may_touch(self.stack, self.pos[None], self.alive[None], zero, zero, self.cfg, fastest)
        state = (self.pos[None], self.heading[None], self.speed[None], self.yaw_rate[None], self.alive[None])
        step_worlds([self], np.asarray(actions)[None], near, state, zero)

    def _api(self) -> tuple[Any, Any, Any]:
        """``(set_velocity(handle, (vx, vy)), get_velocity(handle), step(dt))`` on this world's bodies."""
        if _cp is not None:  # no callbacks or deferred adds/removals here: chipmunk's step is all we need
            space_ptr, cp_step = self.space._space, _cp.cpSpaceStep

            def step(dt: float) -> None:
                cp_step(space_ptr, dt)

            return _cp.cpBodySetVelocity, _cp.cpBodyGetVelocity, step
        return _set_velocity, _get_velocity, self.space.step  # pragma: no cover

    def _free_substeps(self, vx: list[list[float]], vy: list[list[float]], col0: int) -> None:
        """The pymunk substeps of one step when no body can touch anything: body ``i`` flies
        ``(vx[t][col0 + i], vy[t][col0 + i])`` on substep ``t`` (no contact can slow it: nothing is read back)."""
        if not self._active:  # an empty world is not stepped
            return
        set_vel, _, step = self._api()
        h = self.cfg.dt / self.cfg.substeps
        handles, active = self._handles, self._active
        for vxt, vyt in zip(vx, vy):
            for i in active:
                set_vel(handles[i], (vxt[col0 + i], vyt[col0 + i]))
            step(h)

    def _substeps(
        self,
        cols: np.ndarray,
        kin: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
        acc: np.ndarray,
        yacc: np.ndarray,
        vmax: np.ndarray,
        watch: list[int],
    ) -> None:
        """The pymunk substeps of one step for the living bodies, which are the columns ``cols`` of their
        integrated kinematics ``kin = (vx, vy, v, w, psi) [n_sub, C]`` (updated in place when a contact slows
        a body); ``watch`` are the bodies (positions in ``cols``) that may touch something."""
        cfg = self.cfg
        n_sub = cfg.substeps
        h = cfg.dt / n_sub
        k = cfg.drag_coefficient
        wmax = cfg.max_yaw_rate
        vx, vy, vs, ws, ps = kin
        set_vel, get_vel, step = self._api()
        handles = [self._handles[i] for i in self._active]
        m = len(handles)
        vxl, vyl, vsl = vx[:, cols].tolist(), vy[:, cols].tolist(), vs[:, cols].tolist()
        for t in range(n_sub):
            vxt, vyt = vxl[t], vyl[t]
            for j in range(m):
                set_vel(handles[j], (vxt[j], vyt[j]))
            step(h)
            vst = vsl[t]
            slowed = False
            for j in watch:
                vel = get_vel(handles[j])
                # a contact that slowed the body down stops it pushing on (no side-slip: only the
                # forward component survives), so bodies never creep into walls or obstacles
                fwd = (vel.x * vxt[j] + vel.y * vyt[j]) / vst[j] if vst[j] > 0.0 else 0.0
                if fwd < vst[j] - 1e-9:
                    c = cols[j]
                    v1 = np.array([max(fwd, 0.0)])
                    sub = kinematics(
                        v1,
                        ws[t, c : c + 1].copy(),
                        ps[t, c : c + 1].copy(),
                        acc[c : c + 1],
                        yacc[c : c + 1],
                        vmax[c : c + 1],
                        wmax,
                        k * h,
                        h,
                        n_sub,
                        t + 1,
                    )
                    vs[t, c] = v1[0]
                    for arr, new in zip((vx, vy, vs, ws, ps), sub):
                        arr[t + 1 :, c] = new[t + 1 :, 0]
                    slowed = True
            if slowed:  # the later substeps of the slowed bodies were integrated afresh
                vxl, vyl, vsl = vx[:, cols].tolist(), vy[:, cols].tolist(), vs[:, cols].tolist()

    # -- sensing ------------------------------------------------------------------------------------
    def lidar(self, rows: np.ndarray) -> np.ndarray:
        """Lidar ``[len(rows), 24]`` (m) of the UAVs ``rows``; beams see obstacles, walls and living UAVs."""
        rows = np.asarray(rows, dtype=np.int64)
        return lidar_rows(
            self.stack,
            self.pos[None],
            self.heading[None],
            self.alive[None],
            np.zeros(len(rows), dtype=np.int64),
            rows,
            self.cfg.lidar_range,
            self.cfg.uav_radius,
        )

    def clearance(self, rows: np.ndarray, counts: np.ndarray) -> np.ndarray:
        """Exact clearance ``[len(rows)]`` (m): nearest obstacle/wall surface or counted living UAV body.

        ``counts [M, M]`` says which UAV pairs count (pursuer-evader pairs do not: closing in is a capture).
        """
        rows = np.asarray(rows, dtype=np.int64)
        zeros = np.zeros(len(rows), dtype=np.int64)
        return clearance_rows(
            self.stack, self.pos[None], self.alive[None], zeros, rows, counts, self.cfg.uav_radius
        )[0]

    def point_clearance(self, xy: np.ndarray) -> np.ndarray:
        """Clearance ``[N]`` (m) of points ``[N, 2]`` to obstacles and walls (for placing starts)."""
        return static_clearance(self.scene, np.atleast_2d(np.asarray(xy, dtype=np.float64)))


def may_touch(
    stack: SceneStack,
    pos: np.ndarray,
    alive: np.ndarray,
    es: np.ndarray,
    sids: np.ndarray,
    cfg: ArenaConfig,
    fastest: float,
) -> np.ndarray:
    """``bool [K, M]``: whether living body ``i`` of episode ``es[k]`` (scene ``sids[k]`` of the stack) is
    close enough to an obstacle, a wall or a UAV to touch one during the next step (only those are watched
    for contacts in the substeps)."""
    reach = fastest * cfg.dt + 2.0 * cfg.uav_radius
    static, others = clearance_grid(
        stack, pos, alive, es, sids, alive[es], _no_pairs(alive.shape[1]), cfg.uav_radius
    )
    return _near_k(static, others, reach)


def _no_pairs(m: int) -> np.ndarray:
    """``counts [M, M]`` with no pair counted (the distance to any body is what :func:`may_touch` needs)."""
    if m not in _NO_PAIRS:
        _NO_PAIRS[m] = np.zeros((m, m), dtype=bool)
    return _NO_PAIRS[m]


_NO_PAIRS: dict[int, np.ndarray] = {}


@njit(cache=True)
def _near_k(static, others, reach):  # pragma: no cover
    return (static < reach) | (others < 2.0 * reach)


def step_worlds(
    worlds: Sequence[World],
    actions: np.ndarray,
    near: np.ndarray,
    state: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    es: np.ndarray,
) -> None:
    """Advance ``dt`` in every world (one config) with ``actions [K, M, 2]`` (clipped; dead rows ignored):
    the unicycle kinematics of every body of every world in one call, then each world's pymunk substeps,
    watching for contacts only the bodies flagged in ``near [K, M]`` (:func:`may_touch`).

    ``state = (pos [B, M, 2], heading, speed, yaw_rate, alive [B, M])`` are the arrays the worlds' state
    lives in (``worlds[k]`` is row ``es[k]``); the new positions and velocities are written there."""
    if not len(worlds):
        return
    pos, heading, speed, yaw_rate, alive = state
    cfg = worlds[0].cfg
    n_sub = cfg.substeps
    h = cfg.dt / n_sub
    m = alive.shape[1]
    kin, acc, yacc, vmax = _integrate(
        np.asarray(actions),
        es,
        speed,
        yaw_rate,
        heading,
        worlds[0].max_speed,  # one config: the same limits in every world
        cfg.max_accel * h,
        cfg.max_yaw_accel * h,
        cfg.max_yaw_rate,
        cfg.drag_coefficient * h,
        h,
        n_sub,
    )
    vx, vy, vs, ws, ps = kin
    # flat lists (not a list per body: containers that live through the loop wake the garbage collector)
    vxl, vyl = vx.tolist(), vy.tolist()
    watched = np.flatnonzero(near.any(axis=1)).tolist() if near.any() else []
    for k in watched:
        world = worlds[k]
        cols = k * m + np.asarray(world._active, dtype=np.int64)
        world._substeps(cols, kin, acc, yacc, vmax, np.flatnonzero(near[k, world._active]).tolist())
    get_pos = _cp.cpBodyGetPosition if _cp is not None else _get_position
    xy: list[float] = []
    is_watched = set(watched)
    for k, world in enumerate(worlds):
        if k not in is_watched:
            world._free_substeps(vxl, vyl, k * m)
        for i in world._active:
            p = get_pos(world._handles[i])
            xy += (p.x, p.y)
    _store(np.array(xy), vs[-1], ws[-1], ps[-1], es, *state)


@njit(cache=True)
def _integrate(
    actions, es, speed, yaw_rate, heading, max_speed, a_h, y_h, wmax, drag_h, h, n_sub
):  # pragma: no cover
    """:func:`kinematics` of every body of the worlds ``es`` from their state rows and ``actions [K, M, 2]``:
    ``((vx, vy, v, w, psi) [n_sub, K * M], acc, yacc, vmax [K * M])`` (the increments per substep)."""
    k_n, m = es.shape[0], speed.shape[1]
    v, w, psi = np.empty(k_n * m), np.empty(k_n * m), np.empty(k_n * m)
    acc, yacc, vmax = np.empty(k_n * m), np.empty(k_n * m), np.empty(k_n * m)
    for k in range(k_n):
        e = es[k]
        for i in range(m):
            c = k * m + i
            v[c], w[c], psi[c] = speed[e, i], yaw_rate[e, i], heading[e, i]
            acc[c], yacc[c] = np.float64(actions[k, i, 0]) * a_h, np.float64(actions[k, i, 1]) * y_h
            vmax[c] = max_speed[i]
    return kinematics(v, w, psi, acc, yacc, vmax, wmax, drag_h, h, n_sub, 0), acc, yacc, vmax


@njit(cache=True)
def _store(xy, v, w, psi, es, pos, heading, speed, yaw_rate, alive):  # pragma: no cover
    """Write the end-of-step positions ``xy [2 R]`` (the living bodies, episode-major) and velocities
    ``[K * M]`` into the state rows ``es``."""
    m = alive.shape[1]
    r = 0
    for k in range(es.shape[0]):
        e = es[k]
        for i in range(m):
            if alive[e, i]:
                pos[e, i, 0], pos[e, i, 1] = xy[2 * r], xy[2 * r + 1]
                c = k * m + i
                speed[e, i], yaw_rate[e, i], heading[e, i] = v[c], w[c], psi[c]
                r += 1


def _set_velocity(body: pymunk.Body, vel: tuple[float, float]) -> None:  # pragma: no cover
    body.velocity = vel


def _get_velocity(body: pymunk.Body) -> pymunk.Vec2d:  # pragma: no cover
    return body.velocity


def _get_position(body: pymunk.Body) -> pymunk.Vec2d:  # pragma: no cover
    return body.position


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi
