"""Layouts with obstacles in the way: the shipped ``cluttered`` one and seeded ``cluttered_random`` ones.

The ``default`` and ``random`` layouts keep the paper's Fig. 6 start zone clear (``layouts.FIG6_ZONE``), so
Table 2 never asks a pursuer to go around anything. These two do not:

``cluttered``
    the shipped ``obstacle_layouts/cluttered.json``: the default layout plus a 70 m bar and three pillars
    across the corridor between the Fig. 6 pursuer starts and the evader start. Every straight line from a
    Fig. 6 pursuer start to the evader start crosses an obstacle (:func:`check_layout` with
    ``blocked=True`` says so).
``cluttered_random``
    drawn from the reset generator: :data:`CORRIDOR_BLOCKERS` obstacles centred on the straight lines
    from Fig. 6 pursuer starts to the evader start (a random pursuer, 30-70 % of the way), then
    ``n_random_obstacles`` obstacles anywhere in the site, corridor included. A new layout every episode
    (the environment draws it at ``reset``), so it is also the stage-1 switch for training on randomised
    layouts: ``arena={"obstacles": "cluttered_random"}`` (more obstacles make targets more often hidden,
    :func:`line_of_sight_blocked` measures how often).

Both keep what a start or a respawn needs: every Fig. 6 start point has :data:`FIG6_CLEARANCE_M` of
clearance (a start jitter up to :data:`FIG6_MAX_JITTER_M` per coordinate stays more than the safe distance
+ 4 m from every surface), every gap between two obstacles' bounding circles is at least
``2 * safe_distance + 10`` m (a UAV fits through every gap) and obstacles stay 20 m from the walls, so random
starts and respawn points (the environment's rejection sampler, ``safe_distance + 4`` m of clearance) always
find room. A random layout that cannot place all its obstacles raises ``ValueError`` naming the field.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from mmots.envs.config import FIG6_EVADER, FIG6_PURSUERS
from mmots.envs.layouts import load_layout, random_shape, validate_obstacles
from mmots.envs.lidar import StaticScene, static_clearance

if TYPE_CHECKING:  # pragma: no cover
    from mmots.envs.config import ArenaConfig

#: clearance (m) from each Fig. 6 start point (pursuers and evader) to the nearest obstacle surface
FIG6_CLEARANCE_M = 20.0
#: the largest Fig. 6 start jitter per coordinate (m) these layouts are checked for (the protocol's 5 m)
FIG6_MAX_JITTER_M = 5.0
#: obstacles ``cluttered_random`` puts on the straight lines from the Fig. 6 pursuer starts to the evader
CORRIDOR_BLOCKERS = 2
#: bounding-circle radii (m) of the corridor blockers and of the other random obstacles
BLOCKER_SIZE_M = (6.0, 12.0)
OBSTACLE_SIZE_M = (6.0, 20.0)
#: obstacles keep this far (m) from the site's walls
WALL_MARGIN_M = 20.0
_TRIES_PER_OBSTACLE = 200
#: protocol seed of the cluttered evaluation rows of pipeline seed s: ``CLUTTER_PROTOCOL_SEED + s`` (no other
#: table, model selection or development run uses 1800..1899; ``results/clutter/clutter_table.py`` asserts it)
CLUTTER_PROTOCOL_SEED = 1800

#: the stage-1 switch for training on randomised layouts (``ArenaConfig`` fields over ``STAGE1_ARENA``):
#: a new ``cluttered_random`` layout of 2 + 30 obstacles every episode, and half of the evaders' starts and
#: respawns drawn behind an obstacle as their pursuer sees it (``tests/test_clutter.py`` measures the hidden
#: share). Use it as
#: ``TrainSACConfig(arena=CLUTTER_STAGE1_ARENA)`` or ``mmots train-sac --arena obstacles=cluttered_random
#: n_random_obstacles=30 hidden_target_fraction=0.5``.
CLUTTER_STAGE1_ARENA: Mapping[str, Any] = MappingProxyType(
    {"obstacles": "cluttered_random", "n_random_obstacles": 30, "hidden_target_fraction": 0.5}
)


def fig6_points() -> np.ndarray:
    """``[5, 2]`` the nominal Fig. 6 start positions (m): the four pursuers, then the evader."""
    return np.array([*FIG6_PURSUERS, FIG6_EVADER], dtype=np.float64)


def cluttered_layout(cfg: ArenaConfig, rng: np.random.Generator) -> tuple[dict[str, Any], ...]:
    """The ``cluttered`` layout: the shipped ``obstacle_layouts/cluttered.json`` (draws nothing from ``rng``)."""
    return load_layout("cluttered")


def cluttered_random_layout(cfg: ArenaConfig, rng: np.random.Generator) -> tuple[dict[str, Any], ...]:
    """A ``cluttered_random`` layout drawn from ``rng`` (see the module docstring).

    ``ValueError`` naming ``n_random_obstacles`` when the site has no room for that many obstacles with
    the gaps kept.
    """
    hw, hh = cfg.half_width, cfg.half_height
    gap = 2.0 * cfg.safe_distance + 10.0
    keep = fig6_points()
    placed: list[tuple[float, float, float]] = []  # bounding circles (x, y, r)
    out: list[dict[str, Any]] = []

    def fits(x: float, y: float, size: float) -> bool:
        if not (-hw + WALL_MARGIN_M + size <= x <= hw - WALL_MARGIN_M - size):
            return False
        if not (-hh + WALL_MARGIN_M + size <= y <= hh - WALL_MARGIN_M - size):
            return False
        if np.min(np.hypot(keep[:, 0] - x, keep[:, 1] - y)) < size + FIG6_CLEARANCE_M:
            return False
        return not any(math.hypot(x - px, y - py) < size + pr + gap for px, py, pr in placed)

    evader = keep[-1]
    for _ in range(_TRIES_PER_OBSTACLE):  # the blockers as a set: a first one in the middle may leave no room
        out.clear()
        placed.clear()
        for _ in range(_TRIES_PER_OBSTACLE):
            start = keep[int(rng.integers(len(FIG6_PURSUERS)))]
            x, y = (float(v) for v in start + float(rng.uniform(0.3, 0.7)) * (evader - start))
            size = float(rng.uniform(*BLOCKER_SIZE_M))
            if fits(x, y, size):
                out.append(random_shape(rng, x, y, size))
                placed.append((x, y, size))
                if len(out) == CORRIDOR_BLOCKERS:
                    break
        if len(out) == CORRIDOR_BLOCKERS:
            break
    else:  # pragma: no cover - the corridor holds two blockers for any safe distance that fits the site
        raise ValueError(
            f"safe_distance: cluttered_random found no room for {CORRIDOR_BLOCKERS} corridor obstacles "
            f"with gaps of {gap:g} m between them (safe_distance {cfg.safe_distance!r})"
        )
    n = cfg.n_random_obstacles
    for k in range(n):
        for _ in range(_TRIES_PER_OBSTACLE):
            size = float(rng.uniform(*OBSTACLE_SIZE_M))
            x = float(rng.uniform(-hw + WALL_MARGIN_M + size, hw - WALL_MARGIN_M - size))
            y = float(rng.uniform(-hh + WALL_MARGIN_M + size, hh - WALL_MARGIN_M - size))
            if fits(x, y, size):
                out.append(random_shape(rng, x, y, size))
                placed.append((x, y, size))
                break
        else:
            raise ValueError(
                f"n_random_obstacles: cluttered_random could place only {k} of {n} obstacles in the "
                f"{cfg.site_width:g} x {cfg.site_height:g} m site with gaps of {gap:g} m between them "
                f"({_TRIES_PER_OBSTACLE} tries for the next one); ask for fewer, got {n!r}"
            )
    return validate_obstacles(out, cfg)


# ------------------------------------------------------------------------------------------------ checks
def line_of_sight_blocked(
    obstacles: Sequence[Mapping[str, Any]] | StaticScene,
    a: Sequence[float] | np.ndarray,
    b: Sequence[float] | np.ndarray,
    *,
    half_width: float = 305.0,
    half_height: float = 215.0,
    step_m: float = 0.5,
) -> np.ndarray:
    """Whether the straight segment from each ``a`` to each ``b`` (``[N, 2]`` or ``[2]``, m) crosses an obstacle.

    Sampled every ``step_m`` metres along the segment (every obstacle of these layouts is several metres
    across); walls do not count. Returns ``bool [N]``.
    """
    scene = (
        obstacles
        if isinstance(obstacles, StaticScene)
        else StaticScene.build(tuple(obstacles), half_width, half_height)
    )
    pa, pb = np.atleast_2d(np.asarray(a, dtype=np.float64)), np.atleast_2d(np.asarray(b, dtype=np.float64))
    pa, pb = np.broadcast_arrays(pa, pb)
    out = np.zeros(len(pa), dtype=bool)
    if not len(scene.circles) and not scene.n_poly_edges:
        return out
    inner = StaticScene(
        scene.circles, scene.segments, scene.poly_starts, scene.n_poly_edges, np.inf, np.inf
    )  # no walls: only obstacles block
    # every segment's samples in one clearance call (a hidden respawn checks a hundred candidates at once)
    samples = []
    for i in range(len(pa)):
        n = max(2, int(math.ceil(float(np.linalg.norm(pb[i] - pa[i])) / step_m)) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        samples.append(pa[i] + t * (pb[i] - pa[i]))
    starts = np.cumsum([0] + [len(x) for x in samples[:-1]])
    inside = static_clearance(inner, np.concatenate(samples)) < 0.0
    out[:] = np.logical_or.reduceat(inside, starts)
    return out


def narrowest_gap_m(obstacles: Sequence[Mapping[str, Any]], step_m: float = 0.25) -> float:
    """The smallest surface-to-surface distance (m) between two obstacles (boundaries sampled every ``step_m``)."""
    obs = tuple(obstacles)
    best = math.inf
    for i, o in enumerate(obs):
        others = obs[:i] + obs[i + 1 :]
        if not others:
            continue
        scene = StaticScene(*_obstacle_arrays(others), np.inf, np.inf)
        best = min(best, float(static_clearance(scene, _boundary(o, step_m)).min()))
    return best


def _obstacle_arrays(
    obstacles: Sequence[Mapping[str, Any]],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    s = StaticScene.build(tuple(obstacles), 1.0, 1.0)
    return s.circles, s.segments, s.poly_starts, s.n_poly_edges


def _boundary(o: Mapping[str, Any], step_m: float) -> np.ndarray:
    if o["type"] == "circle":
        (x, y), r = o["center"], o["radius"]
        a = np.linspace(0.0, 2.0 * math.pi, max(16, int(2.0 * math.pi * r / step_m)), endpoint=False)
        return np.column_stack([x + r * np.cos(a), y + r * np.sin(a)])
    vs = np.asarray(o["vertices"], dtype=np.float64)
    pts = []
    for p, q in zip(vs, np.roll(vs, -1, axis=0)):
        n = max(2, int(math.ceil(float(np.linalg.norm(q - p)) / step_m)))
        pts.append(p + np.linspace(0.0, 1.0, n, endpoint=False)[:, None] * (q - p))
    return np.concatenate(pts)


def check_layout(
    obstacles: Sequence[Mapping[str, Any]], cfg: ArenaConfig, *, blocked: bool = False
) -> tuple[dict[str, Any], ...]:
    """Validate a cluttered layout for ``cfg``; returns the normalised obstacles, else ``ValueError`` saying why.

    Checks: the obstacles fit the site (:func:`mmots.envs.layouts.validate_obstacles`); every Fig. 6 start
    point, jittered by up to :data:`FIG6_MAX_JITTER_M` per coordinate, keeps more than ``safe_distance + 4``
    m of clearance; every gap between two obstacles is at least ``2 * safe_distance`` m (a UAV fits);
    with ``blocked``, every straight line from a Fig. 6 pursuer start to the evader start crosses an obstacle.
    """
    obs = validate_obstacles(obstacles, cfg)
    scene = StaticScene.build(obs, cfg.half_width, cfg.half_height)
    need = cfg.safe_distance + 4.0
    j = FIG6_MAX_JITTER_M
    corners = np.array([(-j, -j), (-j, j), (j, -j), (j, j), (0.0, 0.0)])
    for p in fig6_points():
        worst = float(static_clearance(scene, p + corners).min())
        if worst <= need:
            raise ValueError(
                f"obstacles: the Fig. 6 start {p.tolist()} jittered by {j:g} m keeps only {worst:.3g} m of "
                f"clearance (needs more than safe_distance + 4 = {need:g} m)"
            )
    gap = narrowest_gap_m(obs)
    if gap < 2.0 * cfg.safe_distance:
        raise ValueError(
            f"obstacles: two obstacles are only {gap:.3g} m apart; a UAV needs 2 x safe_distance = "
            f"{2.0 * cfg.safe_distance:g} m to pass between them"
        )
    if blocked:
        pts = fig6_points()
        open_ = ~line_of_sight_blocked(scene, pts[:-1], pts[-1])
        if open_.any():
            first = pts[:-1][np.nonzero(open_)[0][0]].tolist()
            raise ValueError(
                f"obstacles: the straight line from the Fig. 6 pursuer start {first} to the evader start "
                f"{pts[-1].tolist()} crosses no obstacle"
            )
    return obs


__all__ = [
    "CLUTTER_PROTOCOL_SEED",
    "CLUTTER_STAGE1_ARENA",
    "CORRIDOR_BLOCKERS",
    "FIG6_CLEARANCE_M",
    "FIG6_MAX_JITTER_M",
    "check_layout",
    "cluttered_layout",
    "cluttered_random_layout",
    "fig6_points",
    "line_of_sight_blocked",
    "narrowest_gap_m",
]
