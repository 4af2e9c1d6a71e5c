"""Vectorised geometry of the arena: the 24-beam lidar and exact clearances, in numpy.

One implementation, used by the environment for every UAV at once. Beams are rays from a UAV's centroid;
the reading is the distance to the first hit on a static circle, a polygon edge, a wall or another UAV's
body circle, capped at the range. ``tests/test_lidar.py`` checks it against pymunk's ``segment_query_first``
on the same scenes, and ``benchmarks/perf.py`` measures it against a loop of those queries.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

N_BEAMS = 24
#: beam k points at heading + k * 15 degrees (counter-clockwise, k = 0 straight ahead)
BEAM_ANGLES = np.arange(N_BEAMS) * (2.0 * np.pi / N_BEAMS)
_COS_B, _SIN_B = np.cos(BEAM_ANGLES), np.sin(BEAM_ANGLES)


@dataclass(frozen=True)
class StaticScene:
    """The static geometry of one episode as flat arrays (m).

    ``circles [C, 3]`` rows ``(x, y, r)``; ``segments [S, 4]`` rows ``(px, py, ex, ey)`` (start point and
    edge vector) holding every polygon edge followed by the four inner faces of the walls;
    ``poly_starts [P]`` the first edge row of each polygon (polygons are counter-clockwise);
    ``n_poly_edges`` how many of the segment rows are polygon edges.
    """

    circles: np.ndarray
    segments: np.ndarray
    poly_starts: np.ndarray
    n_poly_edges: int
    half_width: float
    half_height: float

    @classmethod
    def build(cls, obstacles: Sequence[Mapping[str, Any]], half_width: float, half_height: float) -> StaticScene:
        circles = [(o["center"][0], o["center"][1], o["radius"]) for o in obstacles if o["type"] == "circle"]
        segs: list[tuple[float, float, float, float]] = []
        starts: list[int] = []
        for o in obstacles:
            if o["type"] != "polygon":
                continue
            starts.append(len(segs))
            vs = o["vertices"]
            for k, (x, y) in enumerate(vs):
                nx, ny = vs[(k + 1) % len(vs)]
                segs.append((x, y, nx - x, ny - y))
        n_poly = len(segs)
        w, h = half_width, half_height
        # inner faces of the walls, counter-clockwise around the site
        segs += [(-w, -h, 2 * w, 0.0), (w, -h, 0.0, 2 * h), (w, h, -2 * w, 0.0), (-w, h, 0.0, -2 * h)]
        return cls(
            circles=np.asarray(circles, dtype=np.float64).reshape(-1, 3),
            segments=np.asarray(segs, dtype=np.float64).reshape(-1, 4),
            poly_starts=np.asarray(starts, dtype=np.intp),
            n_poly_edges=n_poly,
            half_width=float(w),
            half_height=float(h),
        )


def beam_directions(headings: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit beam vectors ``(dx, dy)``, each ``[N, 24]``, for headings ``[N]`` (rad)."""
    c, s = np.cos(headings)[:, None], np.sin(headings)[:, None]
    return c * _COS_B - s * _SIN_B, s * _COS_B + c * _SIN_B


def lidar(
    scene: StaticScene,
    positions: np.ndarray,
    headings: np.ndarray,
    max_range: float,
    uav_positions: np.ndarray | None = None,
    uav_radius: float = 0.5,
    self_index: np.ndarray | None = None,
) -> np.ndarray:
    """Lidar distances ``float64 [N, 24]`` (m) for UAVs at ``positions [N, 2]`` with ``headings [N]``.

    ``uav_positions [M, 2]`` are the UAV bodies the beams can hit (circles of ``uav_radius``);
    ``self_index [N]`` gives, for each casting UAV, its own row in ``uav_positions`` (excluded), or -1.
    """
    ox, oy = positions[:, 0:1, None], positions[:, 1:2, None]  # [N,1,1]
    dx, dy = beam_directions(headings)
    dx, dy = dx[:, :, None], dy[:, :, None]  # [N,B,1]
    best = np.full(dx.shape[:2], max_range)

    circ = scene.circles
    if uav_positions is not None and len(uav_positions):
        uc = np.column_stack([uav_positions, np.full(len(uav_positions), uav_radius)])
        circ = np.concatenate([circ, uc]) if len(circ) else uc
    if len(circ):
        fx = ox - circ[None, None, :, 0]  # [N,1,C]
        fy = oy - circ[None, None, :, 1]
        c = fx * fx + fy * fy - circ[None, None, :, 2] ** 2
        b = fx * dx + fy * dy  # [N,B,C]
        disc = b * b - c
        with np.errstate(invalid="ignore"):
            t = -b - np.sqrt(disc)
        ok = (disc >= 0.0) & (t >= 0.0) & (c >= 0.0)
        if self_index is not None and uav_positions is not None:
            n_static = len(scene.circles)
            rows = np.nonzero(self_index >= 0)[0]
            ok[rows, :, n_static + self_index[rows]] = False
        best = np.minimum(best, np.where(ok, t, np.inf).min(axis=2))

    seg = scene.segments
    qx = seg[None, None, :, 0] - ox  # [N,1,S]
    qy = seg[None, None, :, 1] - oy
    ex, ey = seg[None, None, :, 2], seg[None, None, :, 3]
    denom = dx * ey - dy * ex  # [N,B,S]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / denom
        t = (qx * ey - qy * ex) * inv
        s = (qx * dy - qy * dx) * inv
    ok = (t >= 0.0) & (s >= 0.0) & (s <= 1.0) & np.isfinite(inv)
    best = np.minimum(best, np.where(ok, t, np.inf).min(axis=2))
    return best


def static_clearance(scene: StaticScene, positions: np.ndarray) -> np.ndarray:
    """Exact distance ``[N]`` (m) from each centroid to the nearest obstacle or wall surface.

    Negative inside an obstacle or outside the site.
    """
    px, py = positions[:, 0:1], positions[:, 1:2]
    w, h = scene.half_width, scene.half_height
    out = np.minimum(np.minimum(px[:, 0] + w, w - px[:, 0]), np.minimum(py[:, 0] + h, h - py[:, 0]))
    circ = scene.circles
    if len(circ):
        d = np.hypot(px - circ[None, :, 0], py - circ[None, :, 1]) - circ[None, :, 2]
        out = np.minimum(out, d.min(axis=1))
    n = scene.n_poly_edges
    if n:
        seg = scene.segments[:n]
        sx, sy, ex, ey = seg[None, :, 0], seg[None, :, 1], seg[None, :, 2], seg[None, :, 3]
        rx, ry = px - sx, py - sy
        u = np.clip((rx * ex + ry * ey) / (ex * ex + ey * ey), 0.0, 1.0)
        dist = np.hypot(rx - u * ex, ry - u * ey)  # [N, E]
        cross = ex * ry - ey * rx  # > 0 on the inner side of a counter-clockwise edge
        inside = np.minimum.reduceat(cross, scene.poly_starts, axis=1) > 0.0  # [N, P]
        dmin = np.minimum.reduceat(dist, scene.poly_starts, axis=1)  # [N, P]
        out = np.minimum(out, np.where(inside, -dmin, dmin).min(axis=1))
    return out
