"""Obstacle layouts: the shipped ``default`` (a data file in ``obstacle_layouts/``), seeded ``random`` ones, or a user list.

Layout names are registered in :data:`mmots.registry.OBSTACLE_LAYOUTS` as functions
``fn(config, rng) -> obstacles`` (``default``, ``random``, ``empty`` here); a new layout is one such function
plus one registration.

An obstacle is a dict, ``{"type": "circle", "center": [x, y], "radius": r}`` or
``{"type": "polygon", "vertices": [[x, y], ...]}`` (convex and simple, each corner once, in either
orientation; a repeated vertex or a star is refused), in metres with
the origin at the centre of the site. :func:`validate_obstacles` checks a user list;
:func:`resolve_obstacles` turns a config's ``obstacles`` field into the list for one episode.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from importlib import resources
from typing import Any, Protocol, TypeGuard

import numpy as np

from mmots.registry import OBSTACLE_LAYOUTS


class SiteConfig(Protocol):
    """What the layouts read of a :class:`mmots.envs.config.ArenaConfig`: a protocol, not that class, which
    validates its obstacles with this module (so this module does not import it, even for annotations)."""

    @property
    def site_width(self) -> float: ...
    @property
    def site_height(self) -> float: ...
    @property
    def half_width(self) -> float: ...
    @property
    def half_height(self) -> float: ...
    @property
    def safe_distance(self) -> float: ...
    @property
    def n_random_obstacles(self) -> int: ...
    @property
    def obstacles(self) -> Any: ...


#: the Fig. 6 start zone kept clear by the default and random layouts: (xmin, xmax, ymin, ymax) in m
FIG6_ZONE = (170.0, 300.0, 60.0, 180.0)
#: the most obstacles a user list may hold: the arena traces every beam against every obstacle each step,
#: so a longer list is refused before any work (the shipped layouts hold under 20)
MAX_OBSTACLES = 1000
#: the most vertices one polygon may have (checked before anything else is: the checks are O(n log n))
MAX_POLYGON_VERTICES = 1000
#: the largest polygon whose non-convexity is told apart as "self-intersecting" (a pairwise edge test)
_EDGE_TEST_MAX = 64


def load_layout(name: str) -> tuple[dict[str, Any], ...]:
    """The obstacles of a shipped layout file ``obstacle_layouts/<name>.json``."""
    text = resources.files("mmots.envs").joinpath("obstacle_layouts").joinpath(f"{name}.json").read_text()
    return tuple(_normalise(o, i) for i, o in enumerate(json.loads(text)["obstacles"]))


def _finite_pair(v: Any) -> TypeGuard[Sequence[Any]]:
    return (
        isinstance(v, Sequence)
        and not isinstance(v, str)
        and len(v) == 2
        and all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in v)
    )


#: obstacle (as JSON) -> its normalised dict (as JSON): every episode reset resolves its layout again, so a
#: valid obstacle is checked once
_NORMALISED: dict[str, str] = {}
_NORMALISED_MAX = 4096


def _normalise(o: Any, i: int) -> dict[str, Any]:
    """One obstacle checked and normalised (a fresh dict each call); ``i`` names it in errors."""
    vs = o.get("vertices") if isinstance(o, Mapping) else None
    if isinstance(vs, Sequence) and len(vs) > MAX_POLYGON_VERTICES:  # refused before the cache key is built
        return _normalise_checked(o, i)
    try:
        key = json.dumps(o, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError):  # not plain JSON (a numpy scalar, NaN, a non-dict mapping): check it
        return _normalise_checked(o, i)
    hit = _NORMALISED.get(key)
    if hit is not None:
        return json.loads(hit)  # floats round-trip exactly
    out = _normalise_checked(o, i)  # raises for an invalid obstacle, which is never cached
    if len(_NORMALISED) < _NORMALISED_MAX:
        _NORMALISED[key] = json.dumps(out)
    return out


def _normalise_checked(o: Any, i: int) -> dict[str, Any]:
    where = f"obstacles[{i}]"
    if not isinstance(o, Mapping) or o.get("type") not in ("circle", "polygon"):
        raise ValueError(f"{where}: expected a dict with type 'circle' or 'polygon', got {o!r}")
    if o["type"] == "circle":
        c, r = o.get("center"), o.get("radius")
        if not _finite_pair(c):
            raise ValueError(f"{where}.center: expected [x, y] finite, got {c!r}")
        if not isinstance(r, (int, float)) or isinstance(r, bool) or not math.isfinite(r) or r <= 0:
            raise ValueError(f"{where}.radius: expected a finite number > 0, got {r!r}")
        return {"type": "circle", "center": [float(c[0]), float(c[1])], "radius": float(r)}
    vs = o.get("vertices")
    if isinstance(vs, Sequence) and not isinstance(vs, str) and len(vs) > MAX_POLYGON_VERTICES:
        raise ValueError(
            f"{where}.vertices: at most {MAX_POLYGON_VERTICES} vertices per polygon (MAX_POLYGON_VERTICES), "
            f"got {len(vs)}"
        )
    if not isinstance(vs, Sequence) or len(vs) < 3 or not all(_finite_pair(v) for v in vs):
        raise ValueError(f"{where}.vertices: expected >= 3 finite [x, y] points, got {_short(vs)}")
    pts = np.asarray(vs, dtype=np.float64)
    same = _first_repeat(pts)
    if same is not None:
        j, k = same
        raise ValueError(
            f"{where}.vertices: repeated vertex {vs[j]!r} (positions {j} and {k}; list each corner once, "
            f"without closing the ring): {_short(vs)}"
        )
    area2 = float(np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - np.roll(pts[:, 0], -1) * pts[:, 1]))
    if abs(area2) < 1e-9:
        raise ValueError(f"{where}.vertices: the polygon has zero area: {_short(vs)}")
    if area2 < 0:  # store counter-clockwise
        pts = pts[::-1]
    e = np.roll(pts, -1, axis=0) - pts
    cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    if np.any(cross < -1e-9):
        if len(pts) <= _EDGE_TEST_MAX and _edges_cross(pts):
            raise ValueError(
                f"{where}.vertices: the polygon is self-intersecting (two edges cross): {_short(vs)}"
            )
        raise ValueError(
            f"{where}.vertices: the polygon must be convex (split it into convex parts): {_short(vs)}"
        )
    # every turn has one sign; a simple convex polygon turns once around (2 pi), a star (pentagram) twice
    dot = e[:, 0] * np.roll(e, -1, axis=0)[:, 0] + e[:, 1] * np.roll(e, -1, axis=0)[:, 1]
    turning = float(np.sum(np.arctan2(cross, dot)))
    if abs(turning) > 2 * math.pi * (1 + 1e-6):
        raise ValueError(
            f"{where}.vertices: the polygon is self-intersecting (it winds {abs(turning) / (2 * math.pi):.0f} "
            f"times around, as a star does): {_short(vs)}"
        )
    return {"type": "polygon", "vertices": [[float(x), float(y)] for x, y in pts]}


def _short(v: Any, limit: int = 200) -> str:
    """``repr(v)`` cut to ``limit`` characters (an error message names a huge input, not prints it)."""
    text = repr(v)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _first_repeat(pts: np.ndarray, tol: float = 1e-9) -> tuple[int, int] | None:
    """The first pair ``(j, k)``, ``j < k``, of vertices closer than ``tol``, or ``None``: sorted by ``x``,
    only neighbours within ``tol`` in ``x`` are compared (O(n log n) for the vertices of any real polygon;
    at most n^2 / 2 distances where thousands share one ``x``, which :data:`MAX_POLYGON_VERTICES` bounds)."""
    order = np.lexsort((pts[:, 1], pts[:, 0]))
    xs = pts[order, 0]
    best: tuple[int, int] | None = None
    for d in range(1, len(pts)):
        near = (xs[d:] - xs[:-d]) < tol  # grows with d (xs is sorted): none near means none further
        if not near.any():
            break
        a, b = order[:-d][near], order[d:][near]
        hit = np.linalg.norm(pts[a] - pts[b], axis=1) < tol
        for i, j in zip(a[hit].tolist(), b[hit].tolist()):
            pair = (min(i, j), max(i, j))
            best = pair if best is None else min(best, pair)
    return best


def _edges_cross(pts: np.ndarray) -> bool:
    """Whether two non-adjacent edges of the closed polygon ``pts`` intersect (error path only, for at most
    :data:`_EDGE_TEST_MAX` vertices: O(n^2))."""
    n = len(pts)

    def orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
        return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    for i in range(n):
        a, b = pts[i], pts[(i + 1) % n]
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue  # adjacent through the closing edge
            c, d = pts[j], pts[(j + 1) % n]
            d1, d2, d3, d4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
            if d1 * d2 <= 0 and d3 * d4 <= 0 and not (d1 == d2 == 0 and d3 == d4 == 0):
                return True
            if d1 == d2 == d3 == d4 == 0:  # collinear: overlapping projections
                lo, hi = sorted((float(np.dot(a, b - a)), float(np.dot(b, b - a))))
                p, q = sorted((float(np.dot(c, b - a)), float(np.dot(d, b - a))))
                if max(lo, p) <= min(hi, q):
                    return True
    return False


def bounding_box(o: Mapping[str, Any]) -> tuple[float, float, float, float]:
    """``(xmin, xmax, ymin, ymax)`` of an obstacle in m."""
    if o["type"] == "circle":
        (x, y), r = o["center"], o["radius"]
        return x - r, x + r, y - r, y + r
    pts = np.asarray(o["vertices"])
    return float(pts[:, 0].min()), float(pts[:, 0].max()), float(pts[:, 1].min()), float(pts[:, 1].max())


def validate_obstacles(obstacles: Any, cfg: SiteConfig) -> tuple[dict[str, Any], ...]:
    """Check a user obstacle list against the site; returns normalised dicts (polygons counter-clockwise)."""
    if isinstance(obstacles, Mapping) or not isinstance(obstacles, Sequence):
        raise ValueError(
            f"obstacles: expected a layout name or a list of obstacle dicts, got {_short(obstacles)}"
        )
    if len(obstacles) > MAX_OBSTACLES:
        raise ValueError(
            f"obstacles: at most {MAX_OBSTACLES} obstacles (MAX_OBSTACLES), got {len(obstacles)}"
        )
    out = tuple(_normalise(o, i) for i, o in enumerate(obstacles))
    hw, hh = cfg.site_width / 2, cfg.site_height / 2
    for i, o in enumerate(out):
        x0, x1, y0, y1 = bounding_box(o)
        if x0 < -hw or x1 > hw or y0 < -hh or y1 > hh:
            raise ValueError(
                f"obstacles[{i}]: lies outside the site x in [{-hw}, {hw}], y in [{-hh}, {hh}]: {o}"
            )
    return out


def random_layout(cfg: SiteConfig, rng: np.random.Generator) -> tuple[dict[str, Any], ...]:
    """``cfg.n_random_obstacles`` circles and rotated rectangles drawn from ``rng``.

    Obstacles keep 2 * safe_distance + 10 m between their bounding circles (so a UAV fits through every gap),
    stay 20 m from the walls, and keep the Fig. 6 start zone clear.
    """
    hw, hh = cfg.half_width, cfg.half_height
    placed: list[tuple[float, float, float]] = []  # bounding circles
    out: list[dict[str, Any]] = []
    gap = 2 * cfg.safe_distance + 10.0
    zx0, zx1, zy0, zy1 = FIG6_ZONE
    for _ in range(50 * max(cfg.n_random_obstacles, 1)):
        if len(out) >= cfg.n_random_obstacles:
            break
        size = float(rng.uniform(6.0, 20.0))
        x = float(rng.uniform(-hw + 20 + size, hw - 20 - size))
        y = float(rng.uniform(-hh + 20 + size, hh - 20 - size))
        if zx0 - size - 10 < x < zx1 + size + 10 and zy0 - size - 10 < y < zy1 + size + 10:
            continue
        if any(math.hypot(x - px, y - py) < size + pr + gap for px, py, pr in placed):
            continue
        out.append(random_shape(rng, x, y, size))
        placed.append((x, y, size))
    return tuple(_normalise(o, i) for i, o in enumerate(out))


def random_shape(rng: np.random.Generator, x: float, y: float, size: float) -> dict[str, Any]:
    """A circle of radius ``size`` or a rectangle inside that circle, rotated at random, centred on ``(x, y)``.

    Half and half (one draw from ``rng``); a rectangle draws its angle and its aspect next. ``size`` (m) is
    the radius of the obstacle's bounding circle, which the random layouts keep apart.
    """
    if rng.uniform() < 0.5:
        return {"type": "circle", "center": [x, y], "radius": size}
    a = float(rng.uniform(0, math.pi))
    half_w, half_h = size * 0.7071, size * float(rng.uniform(0.35, 0.7071))
    c, s = math.cos(a), math.sin(a)
    corners = [(-half_w, -half_h), (half_w, -half_h), (half_w, half_h), (-half_w, half_h)]
    return {"type": "polygon", "vertices": [[x + c * u - s * v, y + s * u + c * v] for u, v in corners]}


def default_layout(cfg: SiteConfig, rng: np.random.Generator) -> tuple[dict[str, Any], ...]:
    """The ``default`` layout: the shipped ``obstacle_layouts/default.json`` (draws nothing from ``rng``)."""
    return load_layout("default")


def empty_layout(cfg: SiteConfig, rng: np.random.Generator) -> tuple[dict[str, Any], ...]:
    """The ``empty`` layout: no obstacles, only the walls."""
    return ()


def resolve_obstacles(cfg: SiteConfig, rng: np.random.Generator) -> tuple[dict[str, Any], ...]:
    """The obstacle list of one episode for ``cfg.obstacles`` (a random layout draws from ``rng``).

    A name is looked up in :data:`mmots.registry.OBSTACLE_LAYOUTS` and its function's obstacles are
    validated against the site like a user list.
    """
    if isinstance(cfg.obstacles, str):
        return validate_obstacles(OBSTACLE_LAYOUTS.get(cfg.obstacles)(cfg, rng), cfg)
    return tuple(cfg.obstacles)
