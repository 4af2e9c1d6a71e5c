"""Metrics of the evaluation grid: per-episode outcomes -> per-cell metrics -> mean ± std over pipeline seeds.

An :class:`EpisodeOutcome` is the small, picklable summary of one game-mode episode that everything here
works from (the grid builds it from a ``mmots.rollout`` record). :func:`cell_metrics` turns the outcomes of
one cell (one capture distance x one team size x one pipeline seed) into a :class:`CellMetrics`, and
:func:`summarize_seeds` combines the cells of the same grid point over pipeline seeds the way the paper's
Table 2 reports them: the mean ± standard deviation of the per-seed success rates, plus a Wilson 95 %
interval on the pooled episodes.

A capture that cost UAVs is not the same result as one that did not, so every cell also carries the
*clean-capture rate* (captured with every pursuer intact, the paper's constraint (10) kept), the share of
episodes that lose at least one pursuer, and the mean number of pursuers lost per episode, in all and by
cause (``uav``: another pursuer, since closing in on the evader is a capture, not a collision;
``obstacle``; ``wall``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

#: two-sided 95 % normal quantile, Phi^-1(0.975)
Z_95 = 1.959963984540054
#: what a crashed pursuer can have hit (the environment's ``collided_with`` info)
CRASH_CAUSES = ("uav", "obstacle", "wall")


def wilson_interval(successes: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval ``(low, high)`` (fractions in ``[0, 1]``) for ``successes`` out of ``n`` trials.

    Unlike the normal interval it stays inside ``[0, 1]`` and is not degenerate at 0 % or 100 %, which
    matters for cells of 100 episodes that succeed almost always. ``n == 0`` gives ``(0, 1)`` (no information).
    """
    if n < 0 or successes < 0 or successes > n:
        raise ValueError(f"wilson_interval: need 0 <= successes <= n, got successes={successes}, n={n}")
    if not z > 0:
        raise ValueError(f"wilson_interval: z must be > 0, got {z}")
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    # At p = 0 or 1 the bound is exactly 0 or 1 in exact arithmetic; do not report 0.9999999999999999.
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return low, high


@dataclass(frozen=True)
class EpisodeOutcome:
    """The summary of one game-mode episode.

    Exactly one of ``success``, ``timeout``, ``evader_crashed`` and ``all_crashed`` is true: a game-mode
    episode ends at the first capture, when the evader collides, when every pursuer has crashed, or at
    the step limit. Only a capture is a success (an evader that crashes on its own was not caught).
    """

    seed: int  #: the episode's environment seed
    n_pursuers: int
    success: bool  #: some pursuer came within the capture distance of the evader
    steps: int  #: env steps the episode lasted
    dt_s: float  #: seconds per env step
    pursuers_crashed: int  #: pursuers that collided (left the game) before the episode ended
    timeout: bool  #: the step limit ended the episode
    min_separation_m: float  #: smallest pursuer-evader centroid distance over the episode (m)
    evader_crashed: bool = False  #: the evader collided (ends the episode without a capture)
    returns: Mapping[str, float] = field(default_factory=dict)  #: episode return of every agent
    crash_causes: Mapping[str, int] | None = None
    """crashed pursuers by what they hit: ``{"uav": k, "wall": k, "obstacle": k}`` (None: not recorded)"""

    @property
    def clean_capture(self) -> bool:
        """True when the evader was caught and no pursuer was lost on the way."""
        return self.success and self.pursuers_crashed == 0

    @property
    def all_crashed(self) -> bool:
        """True when the episode ended because no pursuer was left."""
        return not (self.success or self.timeout or self.evader_crashed)

    @property
    def time_s(self) -> float:
        """Episode duration in seconds."""
        return self.steps * self.dt_s


@dataclass(frozen=True)
class CellMetrics:
    """Metrics of one cell (rates are fractions in ``[0, 1]``; NaN where undefined, e.g. no capture)."""

    episodes: int
    successes: int
    success_rate: float
    wilson_low: float
    wilson_high: float
    mean_steps_to_capture: float  #: over successful episodes
    mean_time_to_capture_s: float  #: over successful episodes
    collision_rate: float  #: fraction of episodes in which at least one pursuer crashed
    crashed_pursuer_rate: float  #: crashed pursuers / (episodes x pursuers)
    timeout_rate: float
    all_crashed_rate: float
    evader_crash_rate: float
    mean_min_separation_m: float  #: mean over episodes of the smallest pursuer-evader distance (m)
    min_separation_m: float  #: the smallest pursuer-evader distance of any episode (m)
    uav_collision_rate: float = math.nan
    """fraction of episodes in which a pursuer crashed into another UAV (NaN: causes not recorded)"""
    obstacle_collision_rate: float = math.nan  #: ... into an obstacle
    wall_collision_rate: float = math.nan  #: ... into the site wall
    clean_captures: int = -1
    """episodes captured with every pursuer intact (-1: not recorded, a row written before the field)"""
    clean_capture_rate: float = math.nan  #: ``clean_captures / episodes``
    clean_wilson_low: float = math.nan  #: Wilson 95 % interval of the clean-capture rate
    clean_wilson_high: float = math.nan
    pursuers_lost_mean: float = math.nan  #: pursuers lost (crashed) per episode, all causes
    uav_lost_mean: float = math.nan  #: pursuers lost per episode by hitting another UAV
    obstacle_lost_mean: float = math.nan  #: ... by hitting an obstacle
    wall_lost_mean: float = math.nan  #: ... by hitting the site wall

    def as_dict(self) -> dict[str, float | int]:
        return asdict(self)


def _nanmean(values: Sequence[float]) -> float:
    arr = np.asarray(values, dtype=np.float64)
    arr = arr[~np.isnan(arr)]
    return float(arr.mean()) if arr.size else math.nan


def cell_metrics(outcomes: Sequence[EpisodeOutcome]) -> CellMetrics:
    """Aggregate the outcomes of one cell; ``outcomes`` must be non-empty."""
    if not outcomes:
        raise ValueError("cell_metrics: outcomes is empty")
    n = len(outcomes)
    wins = [o for o in outcomes if o.success]
    k = len(wins)
    low, high = wilson_interval(k, n)
    crashed = sum(o.pursuers_crashed for o in outcomes)
    slots = sum(o.n_pursuers for o in outcomes)
    seps = [o.min_separation_m for o in outcomes]
    clean = sum(o.clean_capture for o in outcomes)
    c_low, c_high = wilson_interval(clean, n)
    return CellMetrics(
        episodes=n,
        successes=k,
        success_rate=k / n,
        wilson_low=low,
        wilson_high=high,
        mean_steps_to_capture=_nanmean([o.steps for o in wins]),
        mean_time_to_capture_s=_nanmean([o.time_s for o in wins]),
        collision_rate=sum(o.pursuers_crashed > 0 for o in outcomes) / n,
        crashed_pursuer_rate=crashed / slots if slots else math.nan,
        timeout_rate=sum(o.timeout for o in outcomes) / n,
        all_crashed_rate=sum(o.all_crashed for o in outcomes) / n,
        evader_crash_rate=sum(o.evader_crashed for o in outcomes) / n,
        mean_min_separation_m=_nanmean(seps),
        min_separation_m=float(np.nanmin(seps)) if not np.all(np.isnan(seps)) else math.nan,
        **{f"{kind}_collision_rate": _cause_rate(outcomes, kind) for kind in CRASH_CAUSES},
        clean_captures=clean,
        clean_capture_rate=clean / n,
        clean_wilson_low=c_low,
        clean_wilson_high=c_high,
        pursuers_lost_mean=crashed / n,
        **{f"{kind}_lost_mean": _cause_mean(outcomes, kind) for kind in CRASH_CAUSES},
    )


def _cause_mean(outcomes: Sequence[EpisodeOutcome], kind: str) -> float:
    if any(o.crash_causes is None for o in outcomes):
        return math.nan
    return sum(o.crash_causes.get(kind, 0) for o in outcomes if o.crash_causes is not None) / len(outcomes)


def _cause_rate(outcomes: Sequence[EpisodeOutcome], kind: str) -> float:
    if any(o.crash_causes is None for o in outcomes):
        return math.nan
    return sum(bool(o.crash_causes.get(kind, 0)) for o in outcomes if o.crash_causes is not None) / len(
        outcomes
    )


@dataclass(frozen=True)
class SeedSummary:
    """One grid point combined over pipeline seeds (rates as fractions)."""

    seeds: int
    episodes: int  #: pooled over seeds
    successes: int  #: pooled over seeds
    success_mean: float  #: mean of the per-seed success rates
    success_std: float  #: sample standard deviation (ddof=1) of the per-seed rates; 0 for one seed
    pooled_wilson_low: float
    pooled_wilson_high: float
    mean_time_to_capture_s: float  #: over all successful episodes of all seeds
    collision_rate: float  #: pooled
    timeout_rate: float  #: pooled
    uav_collision_rate: float = math.nan
    """pooled fraction of episodes in which a pursuer crashed into another UAV (NaN: not recorded)"""
    obstacle_collision_rate: float = math.nan  #: ... into an obstacle
    wall_collision_rate: float = math.nan  #: ... into the site wall
    clean_mean: float = math.nan  #: mean of the per-seed clean-capture rates (NaN: not recorded)
    clean_std: float = math.nan  #: their sample standard deviation (ddof=1; 0 for one seed)
    clean_wilson_low: float = math.nan  #: Wilson 95 % interval of the pooled clean captures
    clean_wilson_high: float = math.nan
    pursuers_lost_mean: float = math.nan  #: pooled pursuers lost per episode, all causes
    uav_lost_mean: float = math.nan  #: pooled pursuers lost per episode by hitting another UAV
    obstacle_lost_mean: float = math.nan  #: ... an obstacle
    wall_lost_mean: float = math.nan  #: ... the site wall

    def as_dict(self) -> dict[str, float | int]:
        return asdict(self)


def mean_std(values: Sequence[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof=1; 0.0 for a single value) of ``values``."""
    arr = np.asarray(values, dtype=np.float64)
    if arr.size == 0:
        raise ValueError("mean_std: values is empty")
    return float(arr.mean()), float(arr.std(ddof=1)) if arr.size > 1 else 0.0


def summarize_seeds(cells: Sequence[CellMetrics]) -> SeedSummary:
    """Combine the same grid point's :class:`CellMetrics` from several pipeline seeds."""
    if not cells:
        raise ValueError("summarize_seeds: cells is empty")
    mean, std = mean_std([c.success_rate for c in cells])
    n = sum(c.episodes for c in cells)
    k = sum(c.successes for c in cells)
    low, high = wilson_interval(k, n)
    # Time to capture is weighted by the number of captures, so a seed with few captures counts little.
    ttc = [(c.mean_time_to_capture_s, c.successes) for c in cells if c.successes]
    mean_ttc = sum(t * w for t, w in ttc) / sum(w for _, w in ttc) if ttc else math.nan
    return SeedSummary(
        seeds=len(cells),
        episodes=n,
        successes=k,
        success_mean=mean,
        success_std=std,
        pooled_wilson_low=low,
        pooled_wilson_high=high,
        mean_time_to_capture_s=mean_ttc,
        collision_rate=sum(c.collision_rate * c.episodes for c in cells) / n,
        timeout_rate=sum(c.timeout_rate * c.episodes for c in cells) / n,
        uav_collision_rate=sum(float(c.uav_collision_rate) * c.episodes for c in cells) / n,
        obstacle_collision_rate=sum(float(c.obstacle_collision_rate) * c.episodes for c in cells) / n,
        wall_collision_rate=sum(float(c.wall_collision_rate) * c.episodes for c in cells) / n,
        **_clean_summary(cells, n),
    )


def _clean_summary(cells: Sequence[CellMetrics], n: int) -> dict[str, float]:
    """The clean-capture and loss fields of :class:`SeedSummary` (NaN when any cell lacks them)."""
    if any(c.clean_captures < 0 for c in cells):
        return {}
    mean, std = mean_std([c.clean_capture_rate for c in cells])
    low, high = wilson_interval(sum(c.clean_captures for c in cells), n)
    out = {"clean_mean": mean, "clean_std": std, "clean_wilson_low": low, "clean_wilson_high": high}
    for name in ("pursuers_lost_mean", *(f"{kind}_lost_mean" for kind in CRASH_CAUSES)):
        out[name] = sum(float(getattr(c, name)) * c.episodes for c in cells) / n
    return out
