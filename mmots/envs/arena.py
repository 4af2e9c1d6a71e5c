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
substep (``v_max * h <= 2 * radius``), and walls are thick boxes outside the site.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pymunk

from mmots.envs.config import ArenaConfig
from mmots.envs.lidar import StaticScene, lidar, static_clearance

_WALL_THICKNESS = 20.0


class World:
    """pymunk bodies plus numpy state for ``len(max_speeds)`` UAVs (see the module docstring)."""

    def __init__(self, cfg: ArenaConfig, obstacles: Sequence[Mapping[str, Any]], max_speeds: Sequence[float]):
        self.cfg = cfg
        self.obstacles = tuple(obstacles)
        self.scene = StaticScene.build(self.obstacles, cfg.half_width, cfg.half_height)
        self.space = space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        sb = space.static_body
        for o in self.obstacles:
            if o["type"] == "circle":
                shape = pymunk.Circle(sb, o["radius"], offset=tuple(o["center"]))
            else:
                shape = pymunk.Poly(sb, [tuple(v) for v in o["vertices"]])
            shape.friction = 0.0
            space.add(shape)
        w, h, t = cfg.half_width, cfg.half_height, _WALL_THICKNESS
        for x0, y0, x1, y1 in ((-w - t, -h - t, w + t, -h), (-w - t, h, w + t, h + t),
                               (-w - t, -h, -w, h), (w, -h, w + t, h)):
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
        self.max_speed = np.asarray(max_speeds, dtype=np.float64)
        self.pos = np.zeros((m, 2))
        self.heading = np.zeros(m)
        self.speed = np.zeros(m)
        self.yaw_rate = np.zeros(m)
        self.alive = np.zeros(m, dtype=bool)

    # -- bodies -------------------------------------------------------------------------------------
    def place(self, i: int, x: float, y: float, heading: float) -> None:
        """Put UAV ``i`` at ``(x, y)`` (m) with ``heading`` (rad), at rest; adds it to the space if needed."""
        body = self.bodies[i]
        if not self.alive[i]:
            self.space.add(body, self.shapes[i])
            self.alive[i] = True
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
            self.speed[i] = 0.0
            self.yaw_rate[i] = 0.0

    # -- dynamics -----------------------------------------------------------------------------------
    def step(self, actions: np.ndarray) -> None:
        """Advance ``dt`` with ``actions [M, 2]`` already clipped to ``[-1, 1]`` (rows of dead UAVs ignored)."""
        cfg = self.cfg
        n_sub = cfg.substeps
        h = cfg.dt / n_sub
        k = cfg.drag_coefficient
        da = cfg.max_accel * h
        dw = cfg.max_yaw_accel * h
        wmax = cfg.max_yaw_rate
        idx = np.nonzero(self.alive)[0].tolist()
        bodies = [self.bodies[i] for i in idx]
        acc = [float(actions[i, 0]) * da for i in idx]
        yacc = [float(actions[i, 1]) * dw for i in idx]
        vmax = [float(self.max_speed[i]) for i in idx]
        v = [float(self.speed[i]) for i in idx]
        w = [float(self.yaw_rate[i]) for i in idx]
        psi = [float(self.heading[i]) for i in idx]
        cos, sin = math.cos, math.sin
        step = self.space.step
        for _ in range(n_sub):
            for j, body in enumerate(bodies):
                vj = v[j] + acc[j] - k * v[j] * v[j] * h
                vj = 0.0 if vj < 0.0 else (vmax[j] if vj > vmax[j] else vj)
                wj = w[j] + yacc[j]
                wj = -wmax if wj < -wmax else (wmax if wj > wmax else wj)
                pj = psi[j] + wj * h
                if pj > math.pi:
                    pj -= 2.0 * math.pi
                elif pj < -math.pi:
                    pj += 2.0 * math.pi
                v[j], w[j], psi[j] = vj, wj, pj
                body.velocity = (vj * cos(pj), vj * sin(pj))
                body.angular_velocity = 0.0  # heading is ours (no side-slip), contacts do not spin the body
            step(h)
        for j, i in enumerate(idx):
            p = bodies[j].position
            self.pos[i, 0], self.pos[i, 1] = p.x, p.y
            self.speed[i], self.yaw_rate[i], self.heading[i] = v[j], w[j], psi[j]

    # -- sensing ------------------------------------------------------------------------------------
    def lidar(self, rows: np.ndarray) -> np.ndarray:
        """Lidar ``[len(rows), 24]`` (m) of the UAVs ``rows``; beams see obstacles, walls and living UAVs."""
        alive = np.nonzero(self.alive)[0]
        lookup = np.full(len(self.alive), -1, dtype=np.intp)
        lookup[alive] = np.arange(len(alive))
        return lidar(self.scene, self.pos[rows], self.heading[rows], self.cfg.lidar_range,
                     uav_positions=self.pos[alive], uav_radius=self.cfg.uav_radius, self_index=lookup[rows])

    def clearance(self, rows: np.ndarray, counts: np.ndarray) -> np.ndarray:
        """Exact clearance ``[len(rows)]`` (m): nearest obstacle/wall surface or counted living UAV body.

        ``counts [M, M]`` says which UAV pairs count (pursuer-evader pairs do not: closing in is a capture).
        """
        out = static_clearance(self.scene, self.pos[rows])
        others = np.nonzero(self.alive)[0]
        if len(others) > 1:
            d = np.linalg.norm(self.pos[rows, None, :] - self.pos[None, others, :], axis=2) - self.cfg.uav_radius
            mask = counts[np.ix_(rows, others)] & (rows[:, None] != others[None, :])
            d = np.where(mask, d, np.inf)
            out = np.minimum(out, d.min(axis=1))
        return out

    def point_clearance(self, xy: np.ndarray) -> np.ndarray:
        """Clearance ``[N]`` (m) of points ``[N, 2]`` to obstacles and walls (for placing starts)."""
        return static_clearance(self.scene, np.atleast_2d(np.asarray(xy, dtype=np.float64)))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi
