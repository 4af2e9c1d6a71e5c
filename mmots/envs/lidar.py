"""Geometry of the arena: the 24-beam lidar, exact clearances and the UAV kinematics, compiled with numba.

One implementation, used by the batched arena for every UAV of every episode at once (``lidar_rows``,
``clearance_rows`` over a :class:`SceneStack`; ``lidar`` and ``static_clearance`` are the same ray and point
routines on one scene). Beams are rays from a UAV's centroid;
the reading is the distance to the first hit on a static circle, a polygon edge, a wall or another UAV's
body circle, capped at the range. ``tests/test_lidar.py`` checks it against pymunk's ``segment_query_first``
on the same scenes and against hand-computed distances; ``benchmarks/perf.py`` measures it against a loop
of those queries. The functions are small loops (numba ``njit``, cached on disk): on the handful of UAVs and
obstacles of one arena a compiled loop is far faster than numpy's per-call overhead.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

N_BEAMS = 24
#: beam k points at heading + k * 15 degrees (counter-clockwise, k = 0 straight ahead)
BEAM_ANGLES = np.arange(N_BEAMS) * (2.0 * np.pi / N_BEAMS)
#: the beam directions in the body frame (cos, sin), for the kernels
BEAM_COS, BEAM_SIN = np.cos(BEAM_ANGLES), np.sin(BEAM_ANGLES)
_NO_UAVS = np.zeros((0, 2))


@dataclass(frozen=True)
class StaticScene:
    """The static geometry of one episode as flat arrays (m).

    ``circles [C, 3]`` rows ``(x, y, r)``; ``segments [S, 4]`` rows ``(px, py, ex, ey)`` (start point and
    edge vector) holding every polygon edge followed by the four inner faces of the walls;
    ``poly_starts [P + 1]`` the first edge row of each polygon, then ``n_poly_edges`` (polygons are
    counter-clockwise).
    """

    circles: np.ndarray
    segments: np.ndarray
    poly_starts: np.ndarray
    n_poly_edges: int
    half_width: float
    half_height: float

    @classmethod
    def build(
        cls, obstacles: Sequence[Mapping[str, Any]], half_width: float, half_height: float
    ) -> StaticScene:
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
        starts.append(n_poly)
        w, h = half_width, half_height
        # inner faces of the walls, counter-clockwise around the site
        segs += [(-w, -h, 2 * w, 0.0), (w, -h, 0.0, 2 * h), (w, h, -2 * w, 0.0), (-w, h, 0.0, -2 * h)]
        return cls(
            circles=np.ascontiguousarray(np.asarray(circles, dtype=np.float64).reshape(-1, 3)),
            segments=np.ascontiguousarray(np.asarray(segs, dtype=np.float64).reshape(-1, 4)),
            poly_starts=np.asarray(starts, dtype=np.int64),
            n_poly_edges=n_poly,
            half_width=float(w),
            half_height=float(h),
        )


@dataclass(frozen=True)
class SceneStack:
    """The static scenes of ``K`` episodes (one site size) concatenated for the batched kernels.

    Episode ``e`` owns ``circles[c_off[e]:c_off[e + 1]]``, ``segments[s_off[e]:s_off[e + 1]]`` and the
    polygons ``p_off[e] .. p_off[e + 1] - 2`` of ``poly_starts`` (global segment rows; each episode's list
    ends with its ``n_poly_edges`` row, so polygon ``p`` has the edges ``poly_starts[p]:poly_starts[p + 1]``).
    """

    circles: np.ndarray
    c_off: np.ndarray
    segments: np.ndarray
    s_off: np.ndarray
    poly_starts: np.ndarray
    p_off: np.ndarray
    half_width: float
    half_height: float

    @classmethod
    def of(cls, scenes: Sequence[StaticScene]) -> SceneStack:
        def offsets(sizes: list[int]) -> np.ndarray:
            return np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)

        c_off = offsets([len(s.circles) for s in scenes])
        s_off = offsets([len(s.segments) for s in scenes])
        p_off = offsets([len(s.poly_starts) for s in scenes])
        return cls(
            circles=np.ascontiguousarray(np.concatenate([s.circles for s in scenes]).reshape(-1, 3)),
            c_off=c_off,
            segments=np.ascontiguousarray(np.concatenate([s.segments for s in scenes]).reshape(-1, 4)),
            s_off=s_off,
            poly_starts=np.concatenate([s.poly_starts + o for s, o in zip(scenes, s_off[:-1])]).astype(
                np.int64
            ),
            p_off=p_off,
            half_width=scenes[0].half_width,
            half_height=scenes[0].half_height,
        )


def lidar_rows(
    stack: SceneStack,
    pos: np.ndarray,
    heading: np.ndarray,
    alive: np.ndarray,
    rows_e: np.ndarray,
    rows_i: np.ndarray,
    max_range: float,
    radius: float,
    rows_s: np.ndarray | None = None,
) -> np.ndarray:
    """Lidar ``float64 [R, 24]`` (m) of UAV ``rows_i[r]`` in episode ``rows_e[r]`` of ``pos [K, M, 2]``,
    ``heading [K, M]`` (rad); beams see the episode's obstacles, walls and its other living UAVs
    (``alive [K, M]``). The episode's scene is ``rows_s[r]`` of the stack (default: ``rows_e[r]``)."""
    rows_e = np.asarray(rows_e, dtype=np.int64)
    return _lidar_rows(
        stack.circles,
        stack.c_off,
        stack.segments,
        stack.s_off,
        pos,
        heading,
        alive,
        rows_e,
        np.asarray(rows_i, dtype=np.int64),
        rows_e if rows_s is None else np.asarray(rows_s, dtype=np.int64),
        float(max_range),
        float(radius),
        BEAM_COS,
        BEAM_SIN,
    )


def clearance_rows(
    stack: SceneStack,
    pos: np.ndarray,
    alive: np.ndarray,
    rows_e: np.ndarray,
    rows_i: np.ndarray,
    counts: np.ndarray,
    radius: float,
    rows_s: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Clearance ``[R]`` (m) of UAV ``rows_i[r]`` in episode ``rows_e[r]`` to its episode's obstacles,
    walls and the bodies of counted living UAVs (``counts [M, M]`` bool), and each one's distance ``[R]``
    to the nearest other living body of any kind. The episode's scene is ``rows_s[r]`` of the stack
    (default: ``rows_e[r]``)."""
    rows_e = np.asarray(rows_e, dtype=np.int64)
    return _clearance_rows(
        stack.circles,
        stack.c_off,
        stack.segments,
        stack.s_off,
        stack.poly_starts,
        stack.p_off,
        stack.half_width,
        stack.half_height,
        pos,
        alive,
        rows_e,
        np.asarray(rows_i, dtype=np.int64),
        rows_e if rows_s is None else np.asarray(rows_s, dtype=np.int64),
        counts,
        float(radius),
    )


@njit(cache=True, inline="always")
def np_clip(v, lo, hi):  # pragma: no cover
    """``np.minimum(np.maximum(v, lo), hi)`` of one float to the bit, for kernels that replace numpy code:
    NaN kept, and of equal values (such as -0.0 and 0.0) the bound, as numpy's ``maximum``/``minimum``
    return their second operand then."""
    if v <= lo:
        v = lo
    if v >= hi:
        v = hi
    return v


@njit(cache=True, inline="always")
def np_sum(a):  # pragma: no cover
    """``a.sum()`` of a float64 row of 8 to 128 values (the beams) to the bit: numpy's pairwise summation,
    which for that length is eight running sums added as a tree, then the leftover values in turn."""
    n = a.shape[0]
    r0, r1, r2, r3, r4, r5, r6, r7 = a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7]
    i = 8
    while i < n - n % 8:
        r0, r1, r2, r3 = r0 + a[i], r1 + a[i + 1], r2 + a[i + 2], r3 + a[i + 3]
        r4, r5, r6, r7 = r4 + a[i + 4], r5 + a[i + 5], r6 + a[i + 6], r7 + a[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[i]
        i += 1
    return res


@njit(cache=True, inline="always")
def _hit_circle(ox, oy, dx, dy, cx, cy, r, best):  # pragma: no cover
    """Distance along the unit ray to a circle's surface if it is nearer than ``best``, else ``best``."""
    fx, fy = ox - cx, oy - cy
    cc = fx * fx + fy * fy - r * r
    if cc < 0.0:
        return best  # inside: a beam from within a body sees out of it
    b = fx * dx + fy * dy
    disc = b * b - cc
    if disc >= 0.0:
        t = -b - math.sqrt(disc)
        if 0.0 <= t < best:
            return t
    return best


#: slack (m) on the reach test of :func:`_gather`: far above the rounding of a ray's hit distance (~1e-13 m)
_REACH_SLACK_M = 1.0


@njit(cache=True, inline="always")
def _gather(
    ox, oy, reach, circles, c0, c1, segments, s0, s1, upos, ualive, skip, radius, cc, ss
):  # pragma: no cover
    """What a ray of length ``reach`` from ``(ox, oy)`` can hit at all: the static circles ``c0:c1`` and the
    living UAV bodies other than ``skip`` into ``cc [:, 3]`` rows ``(x, y, r)``, the segments ``s0:s1``
    into ``ss [:, 4]``; returns their counts. Anything whose bounding circle lies beyond the reach (with
    :data:`_REACH_SLACK_M` to spare) has no hit nearer than the range, so leaving it out changes no reading:
    a reading is the least hit distance, whatever the order the candidates are tried in."""
    reach = reach + _REACH_SLACK_M
    nc = 0
    for c in range(c0, c1):
        if math.hypot(circles[c, 0] - ox, circles[c, 1] - oy) - circles[c, 2] < reach:
            cc[nc, 0], cc[nc, 1], cc[nc, 2] = circles[c, 0], circles[c, 1], circles[c, 2]
            nc += 1
    for u in range(upos.shape[0]):
        if u != skip and ualive[u]:  # a UAV's own body, the removed ones
            if math.hypot(upos[u, 0] - ox, upos[u, 1] - oy) - radius < reach:
                cc[nc, 0], cc[nc, 1], cc[nc, 2] = upos[u, 0], upos[u, 1], radius
                nc += 1
    ns = 0
    for s in range(s0, s1):
        ex, ey = segments[s, 2], segments[s, 3]
        mx, my = segments[s, 0] + 0.5 * ex, segments[s, 1] + 0.5 * ey
        if math.hypot(mx - ox, my - oy) - 0.5 * math.hypot(ex, ey) < reach:
            for q in range(4):
                ss[ns, q] = segments[s, q]
            ns += 1
    return nc, ns


@njit(cache=True, inline="always")
def _cast(ox, oy, dx, dy, best, cc, nc, ss, ns):  # pragma: no cover
    """First hit along the unit ray from ``(ox, oy)`` on the circles ``cc[:nc]`` and segments ``ss[:ns]``
    (:func:`_gather`); ``best`` (the range) when nothing is nearer. The one ray routine."""
    for c in range(nc):
        best = _hit_circle(ox, oy, dx, dy, cc[c, 0], cc[c, 1], cc[c, 2], best)
    for s in range(ns):
        ex, ey = ss[s, 2], ss[s, 3]
        denom = dx * ey - dy * ex
        if denom == 0.0:
            continue
        qx, qy = ss[s, 0] - ox, ss[s, 1] - oy
        t = (qx * ey - qy * ex) / denom
        if t < 0.0 or t >= best:
            continue
        u_ = (qx * dy - qy * dx) / denom
        if 0.0 <= u_ <= 1.0:
            best = t
    return best


@njit(cache=True, inline="always")
def _beams(ox, oy, heading, max_range, cc, nc, ss, ns, cos_b, sin_b, out):  # pragma: no cover
    """Every beam of one UAV at ``(ox, oy)`` with ``heading`` into ``out [n_beams]``."""
    ch, sh = math.cos(heading), math.sin(heading)
    for k in range(cos_b.shape[0]):
        dx = ch * cos_b[k] - sh * sin_b[k]
        dy = sh * cos_b[k] + ch * sin_b[k]
        out[k] = _cast(ox, oy, dx, dy, max_range, cc, nc, ss, ns)


@njit(cache=True, fastmath=False)
def _lidar(
    circles, segments, px, py, heading, max_range, upos, radius, self_index, cos_b, sin_b
):  # pragma: no cover
    n, nb = px.shape[0], cos_b.shape[0]
    out = np.empty((n, nb))
    ualive = np.ones(upos.shape[0], dtype=np.bool_)
    cc = np.empty((circles.shape[0] + upos.shape[0], 3))
    ss = np.empty((segments.shape[0], 4))
    for i in range(n):
        nc, ns = _gather(
            px[i],
            py[i],
            max_range,
            circles,
            0,
            circles.shape[0],
            segments,
            0,
            segments.shape[0],
            upos,
            ualive,
            self_index[i],
            radius,
            cc,
            ss,
        )
        _beams(px[i], py[i], heading[i], max_range, cc, nc, ss, ns, cos_b, sin_b, out[i])
    return out


@njit(cache=True)
def ray_buffers(c_off, s_off, sids, m):  # pragma: no cover
    """Scratch ``(cc, ss)`` for :func:`uav_lidar` over the scenes ``sids`` of a stack, with ``m`` UAVs."""
    most_c, most_s = 0, 0
    for sc in sids:
        most_c = max(most_c, c_off[sc + 1] - c_off[sc])
        most_s = max(most_s, s_off[sc + 1] - s_off[sc])
    return np.empty((most_c + m, 3)), np.empty((most_s, 4))


@njit(cache=True, inline="always")
def uav_lidar(
    circles,
    c_off,
    segments,
    s_off,
    pos_e,
    heading_e,
    alive_e,
    i,
    sc,
    max_range,
    radius,
    cos_b,
    sin_b,
    cc,
    ss,
    out,
):  # pragma: no cover
    """Lidar of UAV ``i`` of one episode (``pos_e [M, 2]``, ``heading_e``, ``alive_e [M]``, scene ``sc`` of
    a stack) into ``out [n_beams]``, with the scratch of :func:`ray_buffers`; for the batched kernels."""
    ox, oy = pos_e[i, 0], pos_e[i, 1]
    nc, ns = _gather(
        ox,
        oy,
        max_range,
        circles,
        c_off[sc],
        c_off[sc + 1],
        segments,
        s_off[sc],
        s_off[sc + 1],
        pos_e,
        alive_e,
        i,
        radius,
        cc,
        ss,
    )
    _beams(ox, oy, heading_e[i], max_range, cc, nc, ss, ns, cos_b, sin_b, out)


@njit(cache=True, fastmath=False)
def _lidar_rows(
    circles,
    c_off,
    segments,
    s_off,
    pos,
    heading,
    alive,
    rows_e,
    rows_i,
    rows_s,
    max_range,
    radius,
    cos_b,
    sin_b,
):  # pragma: no cover
    """Lidar of UAV ``rows_i[r]`` of episode ``rows_e[r]`` (scene ``rows_s[r]``) for every row: ``[R, n_beams]``."""
    n, nb = rows_e.shape[0], cos_b.shape[0]
    out = np.empty((n, nb))
    cc, ss = ray_buffers(c_off, s_off, rows_s, pos.shape[1])
    for r in range(n):
        e = rows_e[r]
        uav_lidar(
            circles,
            c_off,
            segments,
            s_off,
            pos[e],
            heading[e],
            alive[e],
            rows_i[r],
            rows_s[r],
            max_range,
            radius,
            cos_b,
            sin_b,
            cc,
            ss,
            out[r],
        )
    return out


def lidar(
    scene: StaticScene,
    positions: np.ndarray,
    headings: np.ndarray,
    max_range: float,
    uav_positions: np.ndarray | None = None,
    uav_radius: float = 0.5,
    self_index: np.ndarray | None = None,
) -> np.ndarray:
    """Lidar distances ``float64 [N, 24]`` (m) for UAVs at ``positions [N, 2]`` with ``headings [N]`` (rad).

    ``uav_positions [M, 2]`` are the UAV bodies the beams can hit (circles of ``uav_radius``);
    ``self_index [N]`` gives, for each casting UAV, its own row in ``uav_positions`` (excluded), or -1.
    """
    positions = np.asarray(positions, dtype=np.float64)
    n = len(positions)
    upos = _NO_UAVS if uav_positions is None else np.ascontiguousarray(uav_positions, dtype=np.float64)
    sidx = np.full(n, -1, dtype=np.int64) if self_index is None else np.asarray(self_index, dtype=np.int64)
    return _lidar(
        scene.circles,
        scene.segments,
        np.ascontiguousarray(positions[:, 0]),
        np.ascontiguousarray(positions[:, 1]),
        np.asarray(headings, dtype=np.float64),
        float(max_range),
        upos,
        float(uav_radius),
        sidx,
        BEAM_COS,
        BEAM_SIN,
    )


@njit(cache=True, inline="always")
def _clear_point(x, y, circles, c0, c1, segments, poly_starts, p0, p1, hw, hh):  # pragma: no cover
    """Signed distance from ``(x, y)`` to the walls, circles ``c0:c1`` and polygons ``p0:p1`` (the one
    point-clearance routine): negative inside an obstacle or outside the site."""
    best = min(min(x + hw, hw - x), min(y + hh, hh - y))
    for c in range(c0, c1):
        d = math.hypot(x - circles[c, 0], y - circles[c, 1]) - circles[c, 2]
        if d < best:
            best = d
    for p in range(p0, p1):
        inside = True
        dmin = np.inf
        for s in range(poly_starts[p], poly_starts[p + 1]):
            sx, sy, ex, ey = segments[s, 0], segments[s, 1], segments[s, 2], segments[s, 3]
            rx, ry = x - sx, y - sy
            u = (rx * ex + ry * ey) / (ex * ex + ey * ey)
            u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
            d = math.hypot(rx - u * ex, ry - u * ey)
            if d < dmin:
                dmin = d
            if ex * ry - ey * rx <= 0.0:  # not on the inner side of a counter-clockwise edge
                inside = False
        d = -dmin if inside else dmin
        if d < best:
            best = d
    return best


@njit(cache=True)
def _static_clearance(circles, segments, poly_starts, n_poly, hw, hh, px, py):  # pragma: no cover
    n = px.shape[0]
    out = np.empty(n)
    for i in range(n):
        out[i] = _clear_point(
            px[i],
            py[i],
            circles,
            0,
            circles.shape[0],
            segments,
            poly_starts,
            0,
            poly_starts.shape[0] - 1,
            hw,
            hh,
        )
    return out


@njit(cache=True, inline="always")
def _clear_uav(
    circles, c0, c1, segments, poly_starts, p0, p1, hw, hh, pos_e, alive_e, i, counts, radius
):  # pragma: no cover
    """UAV ``i`` of one episode (``pos_e [M, 2]``, ``alive_e [M]``): its clearance to the obstacles, walls
    and counted living UAV bodies (``counts [M, M]``), and its distance to the nearest other living body."""
    x, y = pos_e[i, 0], pos_e[i, 1]
    best = _clear_point(x, y, circles, c0, c1, segments, poly_starts, p0, p1, hw, hh)
    nearest = np.inf
    for j in range(pos_e.shape[0]):
        if j == i or not alive_e[j]:
            continue
        d = math.hypot(x - pos_e[j, 0], y - pos_e[j, 1]) - radius
        if d < nearest:
            nearest = d
        if counts[i, j] and d < best:
            best = d
    return best, nearest


@njit(cache=True)
def _clearance_rows(
    circles,
    c_off,
    segments,
    s_off,
    poly_starts,
    p_off,
    hw,
    hh,
    pos,
    alive,
    rows_e,
    rows_i,
    rows_s,
    counts,
    radius,
):  # pragma: no cover
    """Per row ``(rows_e[r], rows_i[r])`` (scene ``rows_s[r]``): the clearance to obstacles, walls and counted living UAV bodies
    (``counts [M, M]``), and the distance to the nearest other living body of any kind."""
    n = rows_e.shape[0]
    out = np.empty(n)
    nearest_any = np.empty(n)
    for r in range(n):
        e, sc = rows_e[r], rows_s[r]
        out[r], nearest_any[r] = _clear_uav(
            circles,
            c_off[sc],
            c_off[sc + 1],
            segments,
            poly_starts,
            p_off[sc],
            p_off[sc + 1] - 1,
            hw,
            hh,
            pos[e],
            alive[e],
            rows_i[r],
            counts,
            radius,
        )
    return out, nearest_any


@njit(cache=True)
def _clearance_grid(
    circles, c_off, segments, s_off, poly_starts, p_off, hw, hh, pos, alive, es, sids, rows, counts, radius
):  # pragma: no cover
    """:func:`_clearance_rows` on the grid ``rows [K, M]`` of episodes ``es`` (scenes ``sids``); inf elsewhere."""
    k_n, m = es.shape[0], pos.shape[1]
    out = np.full((k_n, m), np.inf)
    nearest_any = np.full((k_n, m), np.inf)
    for k in range(k_n):
        e, sc = es[k], sids[k]
        for i in range(m):
            if rows[k, i]:
                out[k, i], nearest_any[k, i] = _clear_uav(
                    circles,
                    c_off[sc],
                    c_off[sc + 1],
                    segments,
                    poly_starts,
                    p_off[sc],
                    p_off[sc + 1] - 1,
                    hw,
                    hh,
                    pos[e],
                    alive[e],
                    i,
                    counts,
                    radius,
                )
    return out, nearest_any


def clearance_grid(
    stack: SceneStack,
    pos: np.ndarray,
    alive: np.ndarray,
    es: np.ndarray,
    sids: np.ndarray,
    rows: np.ndarray,
    counts: np.ndarray,
    radius: float,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`clearance_rows` for the UAVs ``rows [K, M]`` (bool) of episodes ``es [K]`` (int64; episode
    ``es[k]`` is scene ``sids[k]`` of the stack): clearances and nearest-body distances ``[K, M]`` (m), inf
    where ``rows`` is false."""
    return _clearance_grid(
        stack.circles,
        stack.c_off,
        stack.segments,
        stack.s_off,
        stack.poly_starts,
        stack.p_off,
        stack.half_width,
        stack.half_height,
        pos,
        alive,
        es,
        sids,
        rows,
        counts,
        float(radius),
    )


def static_clearance(scene: StaticScene, positions: np.ndarray) -> np.ndarray:
    """Exact distance ``[N]`` (m) from each centroid to the nearest obstacle or wall surface.

    Negative inside an obstacle or outside the site.
    """
    p = np.atleast_2d(np.asarray(positions, dtype=np.float64))
    return _static_clearance(
        scene.circles,
        scene.segments,
        scene.poly_starts,
        scene.n_poly_edges,
        scene.half_width,
        scene.half_height,
        np.ascontiguousarray(p[:, 0]),
        np.ascontiguousarray(p[:, 1]),
    )


@njit(cache=True)
def kinematics(v, w, psi, acc, yacc, vmax, wmax, drag_h, h, n_sub, start):  # pragma: no cover
    """Integrate the unicycle model for ``n_sub - start`` substeps from the given states (in place).

    ``acc``/``yacc`` are speed/yaw-rate increments per substep (m/s, rad/s). Returns the per-substep
    ``vx, vy, v, w, psi`` arrays ``[n_sub, M]`` (rows before ``start`` are left as zeros).
    """
    m = v.shape[0]
    vx = np.zeros((n_sub, m))
    vy = np.zeros((n_sub, m))
    vs = np.zeros((n_sub, m))
    ws = np.zeros((n_sub, m))
    ps = np.zeros((n_sub, m))
    for j in range(m):
        vj, wj, pj = v[j], w[j], psi[j]
        for t in range(start, n_sub):
            vj = vj + acc[j] - drag_h * vj * vj
            vj = 0.0 if vj < 0.0 else (vmax[j] if vj > vmax[j] else vj)
            wj = wj + yacc[j]
            wj = -wmax if wj < -wmax else (wmax if wj > wmax else wj)
            pj = pj + wj * h
            if pj > math.pi:
                pj -= 2.0 * math.pi
            elif pj < -math.pi:
                pj += 2.0 * math.pi
            vx[t, j] = vj * math.cos(pj)
            vy[t, j] = vj * math.sin(pj)
            vs[t, j], ws[t, j], ps[t, j] = vj, wj, pj
    return vx, vy, vs, ws, ps
