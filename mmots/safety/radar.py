"""A teammate-aware safety filter: each pursuer's action is changed, minimally and only when needed, so that
no two pursuers, and no pursuer and lidar return, come closer than the paper's ``l_min`` (its constraint (10)).

**What each UAV knows (the assumptions).** Its own state (position, heading, speed, yaw rate) and, by radar,
the positions, headings and speeds of its living teammates: the ``teammates`` info of
:mod:`mmots.envs.pursuit_evasion_v0`, the paper's "with the help of radar, UAVs know the specific locations of
each other". ``radar_range_m`` limits how far the radar sees (default: the whole site). Obstacles and walls
are known only through the UAV's own 24 lidar beams: the map stays unknown, as in the paper. The lidar-only
alternative, which infers teammates from the beams, is :class:`mmots.safety.Shielded` (``shielded:SPEC``).

**The barrier.** For pursuers ``i`` and ``j`` at centroid distance ``D``, with braking distances
``b(v) = v**2 / (2 a_max)``::

    h_ij = D - D_s - b(v_i) - b(v_j),      D_s = l_min + r_uav + margin

While ``h_ij >= 0`` both UAVs can brake to rest before their clearance falls below ``l_min``. Each UAV takes
half of the responsibility for each pair, as reciprocal velocity obstacles (ORCA) and the Robotarium's
decentralised barrier certificates do: with ``n = (p_i - p_j) / D`` and ``delta_i(u)``, ``v_i'(u)`` the
displacement and speed after one step of action ``u`` (the arena's exact substep kinematics:
:func:`mmots.envs.lidar.kinematics`), UAV ``i`` admits ``u`` only if::

    c_i(u) = delta_i(u) . n + b(v_i) - b(v_i'(u))  >=  -alpha * h_ij / 2

Since ``|p_i' - p_j'| >= (p_i' - p_j') . n`` (a projection), ``h_ij' >= h_ij + c_i + c_j >= (1 - alpha) h_ij``:
a discrete-time control barrier function, so ``h >= 0`` holds at every step once it holds at the start and
every pursuer is filtered. Full braking always satisfies ``c_i >= 0`` (the path flown while braking is no
longer than the braking distance it uses up; drag only shortens it), so an admissible action exists at every
step. A lidar return ``k`` at range ``r_k`` that is not a known UAV (a teammate by radar, the target by the
observation's distance and bearing) is a static point: ``h_k = r_k cos(s/2) - l_min - margin - b(v_i)`` (``s``
the 15-degree beam spacing: on a flat surface the nearest point lies within half a spacing of some beam) and
the UAV takes all of it, ``c_k(u) >= -alpha * h_k``.

**Memory of the beams (``memory_steps``, off by default).** Obstacles are static, so a surface point a beam
returned once stays where it was. With ``memory_steps = m > 0`` each slot keeps the static returns of its last
``m`` steps as world points ``q`` and adds for each a point barrier ``h_q = |p_i - q| - l_min - margin - b(v_i)``
with normal ``(p_i - q) / |p_i - q|`` (exact for that point: the distance after a step is at least its
projection, ``|p_i' - q| >= |p_i - q| + delta_i . n``): a corner that falls between today's beams stays known
if an earlier step's beam hit it. :meth:`RadarFilterConfig.memory_steps_from_kinematics` gives the horizon the
kinematics suggest (the steps a UAV needs to cross its lidar range at top speed); the map is still learned
only through the UAV's own beams.

**Corners between the beams (``corners``, off by default).** The bound above holds for flat faces; a corner
of a polygon that falls between two beams can be nearer than every return, by up to a good part of the beam
gap (0.26 m per metre of range), and with the barrier rate at 1 a UAV that rides the barrier past such a
corner grazes it. With ``corners`` each face that two neighbouring beams ``k - 1``, ``k`` hit is extended
beyond the return ``q_k``, along the line through both returns, up to where that line crosses beam ``k + 1``
(both ways round): if the face ends in a corner before the next beam, the corner lies on that segment,
because the face cannot cross the next beam's free part and no beam lies between. Each segment is a barrier
``h = dist(p_i, segment) - l_min - margin - b(v_i)`` with the normal from its nearest point (exact: the
distance to a convex set is convex in ``p``, so ``dist' >= dist + delta_i . n``); on a flat face the
segment lies on the face, so it costs nothing there. Two returns of different obstacles give a segment
through free space, which only makes the filter more careful.

**Which action.** The policy's action, bit for bit, when it is admissible. Otherwise the admissible action
closest to it (Euclidean, in the action box) among a ``grid x grid`` lattice over ``[-1, 1]^2`` (it holds
full braking), then moved towards the policy's action by bisection along the segment between them while it
stays admissible. When no candidate is admissible (only possible when some ``h < 0`` already: a start
closer than the barrier allows, a lidar return that appears inside the margin, an unfiltered teammate), the
least-bad one: the largest worst-case slack, counted in :attr:`RadarFiltered.infeasible`. With
``teammates_first`` the least-bad one keeps every teammate barrier (full braking does, whenever the pairs
started apart) and maximises the worst slack of the rest: an obstacle return inside the margin then never
costs a teammate collision.

**Parameters.** Every one follows from the arena (:meth:`RadarFilterConfig.from_arena`): ``l_min``, the UAV
radius, the acceleration, speed and yaw limits, drag, the step and its substeps, the beam spacing.
``alpha = 1`` is the least conservative rate that keeps the barrier; ``margin_m`` covers float rounding of
the reported states. None is fitted to episodes.

**What it guarantees, and what not.** With every pursuer filtered, exact radar and all ``h_ij >= 0`` at the
start (the Fig. 6 starts are 30 m apart at rest), no two pursuers are ever closer than ``l_min`` at a step's
end, which is where the environment judges collisions. Obstacles are seen only at the beams: the bound
holds for flat faces; a corner that points between two beams can be nearer than the beams say.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mmots.envs.config import ArenaConfig
from mmots.envs.lidar import BEAM_COS, BEAM_SIN, N_BEAMS, kinematics
from mmots.policy import ACT_DIM, OBS_DIM, Policy
from mmots.safety.shield import arena_fields

#: half the angle between neighbouring lidar beams (rad)
HALF_SPACING = math.pi / N_BEAMS
#: the info keys the filter reads of every slot (see :mod:`mmots.envs.pursuit_evasion_v0`)
RADAR_INFOS = ("position", "heading", "speed", "yaw_rate", "teammates")
#: a lidar return this close to a known UAV's body surface is that UAV, not an obstacle (m)
_BODY_TOLERANCE_M = 0.05
#: bisection steps from the chosen lattice action towards the policy's
_BISECTIONS = 8


@dataclass(frozen=True)
class RadarFilterConfig:
    """Parameters of :class:`RadarFiltered` (lengths in m, times in s, speeds in m/s, angles in rad).

    The kinematic fields must match the arena it flies in: :meth:`from_arena` copies them from an
    :class:`~mmots.envs.ArenaConfig` (the defaults are ``ArenaConfig()``'s, the paper's).
    """

    safe_distance_m: float = 6.0
    """l_min: the clearance below which the environment counts a collision (``ArenaConfig.safe_distance``)"""
    uav_radius_m: float = 0.5
    """a UAV body's radius: a teammate's clearance is measured to its surface"""
    margin_m: float = 0.01
    """added to every barrier distance; covers float rounding of reported positions and speeds"""
    alpha: float = 1.0
    """barrier rate in ``(0, 1]``: ``h' >= (1 - alpha) h``; 1 is the least conservative that keeps ``h >= 0``"""
    radar_range_m: float = math.inf
    """teammates farther than this are unknown to the radar (then only the lidar sees them)"""
    obstacles: bool = True
    """keep clear of lidar returns too (walls and obstacles), not only of teammates"""
    memory_steps: int = 0
    """remember each slot's static lidar returns of this many past steps as point barriers (0: none; see the
    module docstring; reset with the episode)"""
    corners: bool = False
    """guard the corners that can hide between two beams: each face that two neighbouring beams hit is
    extended, as a segment barrier, up to the next beam on either side (see the module docstring)"""
    teammates_first: bool = False
    """when no action is admissible, keep the teammates' barriers first (full braking does, whenever every
    pair started apart) and fly the least-bad action for the rest among those; else the least-bad of all"""
    grid: int = 11
    """candidate actions per action axis when the policy's action is not admissible (odd: holds 0 and -1);
    the bisection towards the policy's action refines the lattice's choice"""
    dt_s: float = 0.5
    substeps: int = 6
    max_speed_mps: float = 6.0
    max_accel_mps2: float = 5.0
    max_yaw_rate_radps: float = 1.5
    max_yaw_accel_radps2: float = 3.0
    drag_per_m: float = 0.0139
    lidar_range_m: float = 50.0

    def __post_init__(self) -> None:
        for name in (
            "dt_s",
            "max_speed_mps",
            "max_accel_mps2",
            "max_yaw_rate_radps",
            "max_yaw_accel_radps2",
            "lidar_range_m",
            "alpha",
            "radar_range_m",
        ):
            _check(self, name, positive=True, finite=name != "radar_range_m")
        for name in ("safe_distance_m", "uav_radius_m", "margin_m", "drag_per_m"):
            _check(self, name, positive=False, finite=True)
        if self.alpha > 1.0:
            raise ValueError(f"alpha: expected a number in (0, 1], got {self.alpha!r}")
        for name, lo in (("substeps", 1), ("grid", 3), ("memory_steps", 0)):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < lo:
                raise ValueError(f"{name}: expected an integer >= {lo}, got {v!r}")
        if self.grid % 2 == 0:
            raise ValueError(
                f"grid: expected an odd integer (the lattice must hold 0 and -1), got {self.grid}"
            )
        for name in ("obstacles", "corners", "teammates_first"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}: expected a bool, got {getattr(self, name)!r}")

    @property
    def pair_distance_m(self) -> float:
        """``D_s``: the centroid distance between two pursuers below which one of them collides (m)."""
        return self.safe_distance_m + self.uav_radius_m + self.margin_m

    def braking_m(self, speed: np.ndarray) -> np.ndarray:
        """Braking distance ``v**2 / (2 a_max)`` (m) from ``speed`` (m/s): an upper bound of the arena's."""
        return np.square(speed) / (2.0 * self.max_accel_mps2)

    def memory_steps_from_kinematics(self) -> int:
        """The steps a UAV at top speed needs to cross its lidar range, ``ceil(range / (v_max dt))``: the
        horizon over which a remembered return can still be near enough to matter."""
        return math.ceil(self.lidar_range_m / (self.max_speed_mps * self.dt_s))

    @classmethod
    def from_arena(cls, arena: ArenaConfig | None = None, **changes: Any) -> RadarFilterConfig:
        """The kinematics, lidar and safe distance of ``arena`` (default ``ArenaConfig()``), plus ``changes``."""
        return cls(**{**arena_fields(arena if arena is not None else ArenaConfig()), **changes})

    def replace(self, **changes: Any) -> RadarFilterConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _away(pos: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distances ``[n, K]`` from each slot's ``pos [n, 2]`` to its ``points [n, K, 2]`` and the unit normals
    ``[n, K, 2]`` pointing from the points to the slot (``(1, 0)`` where they coincide)."""
    rel = pos[:, None, :] - points
    dist = np.hypot(rel[..., 0], rel[..., 1])
    return dist, np.where(dist[..., None] > 0.0, rel / np.maximum(dist, 1e-12)[..., None], [1.0, 0.0])


def _nearest_on_segments(pos: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The point of each segment ``a [n, K, 2]`` to ``b [n, K, 2]`` nearest to its slot's ``pos [n, 2]``."""
    ab = b - a
    t = np.einsum("nkd,nkd->nk", pos[:, None, :] - a, ab) / np.maximum(
        np.einsum("nkd,nkd->nk", ab, ab), 1e-12
    )
    return a + np.clip(t, 0.0, 1.0)[..., None] * ab


def _corner_segments(
    pos: np.ndarray, q: np.ndarray, static: np.ndarray, beam: np.ndarray, reach_m: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where a corner can hide beside each face two neighbouring beams hit: segments ``[n, 48, 2]`` (ends
    ``a``, ``b``) and their validity ``[n, 48]``. For beams ``k - 1`` and ``k`` hitting static points
    ``q_{k-1}``, ``q_k``, the line through them is extended beyond ``q_k`` up to where it crosses beam
    ``k + 1`` (or ``reach_m`` along it when it does not cross ahead), and the same the other way round: a
    convex obstacle's face through both points can end, at a corner, only on that segment, since the face
    cannot cross the free part of beam ``k + 1`` and no beam lies between."""
    ends_a, ends_b, ok = [], [], []
    for step in (1, -1):  # extend towards beam k + 1 (from k - 1, k), then towards beam k - 1 (from k + 1, k)
        prev = np.roll(q, step, axis=1)  # q_{k - step}
        u = q - prev
        norm = np.hypot(u[..., 0], u[..., 1])
        u = u / np.maximum(norm, 1e-12)[..., None]
        d = np.roll(beam, -step, axis=1)  # the direction of beam k + step
        w = q - pos[:, None, :]
        det = d[..., 1] * u[..., 0] - d[..., 0] * u[..., 1]
        safe = np.where(np.abs(det) > 1e-9, det, 1.0)
        s = (w[..., 1] * u[..., 0] - w[..., 0] * u[..., 1]) / safe  # range along beam k + step
        t = (d[..., 0] * w[..., 1] - d[..., 1] * w[..., 0]) / safe  # length along the face
        crosses = (np.abs(det) > 1e-9) & (s > 0.0) & (t > 0.0)
        length = np.where(crosses, np.minimum(t, reach_m), reach_m)
        ends_a.append(q)
        ends_b.append(q + length[..., None] * u)
        ok.append(static & np.roll(static, step, axis=1) & (norm > 1e-6))
    return np.concatenate(ends_a, 1), np.concatenate(ends_b, 1), np.concatenate(ok, 1)


def _worst(margins: np.ndarray) -> np.ndarray:
    """``[b, C]``: the smallest of each candidate's ``margins [b, C, K]`` (``+inf`` where ``K`` is 0)."""
    return margins.min(axis=2) if margins.shape[2] else np.full(margins.shape[:2], np.inf)


def cfg_reach(cfg: RadarFilterConfig) -> float:
    """An upper bound (m) of ``-c(u)`` over all actions and states: a step's displacement ``v_max * dt``
    plus the braking distance ``b(v_max)`` it can add, and a metre to spare."""
    return cfg.max_speed_mps * cfg.dt_s + float(cfg.braking_m(np.array(cfg.max_speed_mps))) + 1.0


def _check(cfg: RadarFilterConfig, name: str, positive: bool, finite: bool) -> None:
    v = getattr(cfg, name)
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and not math.isnan(v)
    if ok and finite:
        ok = math.isfinite(v)
    if not ok or (v <= 0 if positive else v < 0):
        what = "a finite number" if finite else "a number"
        raise ValueError(f"{name}: expected {what} {'> 0' if positive else '>= 0'}, got {v!r}")
    object.__setattr__(cfg, name, float(v))


@dataclass
class _Constraints:
    """Per-slot barrier constraints ``c(u) >= rhs``: ``normal [n, K, 2]``, ``rhs [n, K]``, ``valid [n, K]``;
    ``mate [n, K]``: the constraint keeps a teammate away (the others keep obstacles and walls away)."""

    normal: np.ndarray
    rhs: np.ndarray
    valid: np.ndarray
    mate: np.ndarray

    def take(self, idx: np.ndarray) -> _Constraints:
        return _Constraints(self.normal[idx], self.rhs[idx], self.valid[idx], self.mate[idx])

    def reachable(self, reach_m: float) -> _Constraints:
        """Only the constraints one step can violate (``rhs > -reach_m``, where ``reach_m`` bounds
        ``-c(u)`` for every action), packed to the left; a slot with none keeps no column."""
        valid = self.valid & (self.rhs > -reach_m)
        k = int(valid.sum(axis=1).max()) if valid.size else 0
        order = np.argsort(~valid, axis=1, kind="stable")[:, :k]
        rows = np.arange(len(valid))[:, None]
        return _Constraints(
            self.normal[rows, order], self.rhs[rows, order], valid[rows, order], self.mate[rows, order]
        )


class RadarFiltered(Policy):
    """``policy`` behind the teammate-aware safety filter (see the module docstring).

    ``RadarFiltered(load_policy("team:DIR"))`` or ``load_policy("radar:team:DIR")``. Counters since
    construction: :attr:`decisions` (slot decisions), :attr:`interventions` (actions changed) and
    :attr:`infeasible` (decisions where no candidate was admissible and the least-bad one flew).
    """

    needs_path = True
    requires_infos = RADAR_INFOS

    @classmethod
    def from_spec(cls, path: str, **kwargs: Any) -> Policy:
        """``radar:SPEC``: the policy of ``SPEC`` (any :func:`mmots.registry.load_policy` spec) behind the filter
        configured by :meth:`spec_config`."""
        from mmots.registry import load_policy

        return cls(load_policy(path, **kwargs), cls.spec_config())

    @classmethod
    def spec_config(cls) -> RadarFilterConfig:
        """The configuration the kind's spec flies with: here the defaults (no memory, no corner guards)."""
        return RadarFilterConfig()

    def __init__(self, policy: Policy, config: RadarFilterConfig | None = None):
        if not isinstance(policy, Policy):
            raise ValueError(f"policy: expected a Policy, got {policy!r}")
        self.inner = policy
        self.config = config if config is not None else RadarFilterConfig()
        if not isinstance(self.config, RadarFilterConfig):
            raise ValueError(f"config: expected a RadarFilterConfig, got {self.config!r}")
        self.name = f"radar-{policy.name}"
        g = np.linspace(-1.0, 1.0, self.config.grid)
        self._lattice = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, ACT_DIM)
        self.decisions = 0
        self.interventions = 0
        self.infeasible = 0
        #: each slot's remembered static returns: ``[n, m * 24, 2]`` world points, ``[n, m * 24]`` validity
        self._memory: tuple[np.ndarray, np.ndarray] | None = None
        self._memory_next = 0

    # -- the Policy interface --------------------------------------------------------------------------
    def reset(self, agent_ids: Sequence[str], rng: np.random.Generator | None = None) -> None:
        super().reset(agent_ids, rng)
        self.inner.reset(agent_ids, rng)
        self._memory = None
        self._memory_next = 0

    def observe(self, rewards: np.ndarray, dones: np.ndarray) -> None:
        self.inner.observe(rewards, dones)

    def act(self, obs: np.ndarray, infos: Sequence[Mapping[str, Any]] | None = None) -> np.ndarray:
        obs = np.asarray(obs)
        proposed = np.asarray(self.inner.act(obs, infos), dtype=np.float32).reshape(len(obs), ACT_DIM)
        return self.filter(obs, proposed, infos)

    # -- the filter ------------------------------------------------------------------------------------
    def filter(
        self, obs: np.ndarray, proposed: np.ndarray, infos: Sequence[Mapping[str, Any]] | None
    ) -> np.ndarray:
        """``float32 [n, 2]``: ``proposed`` where admissible, else the closest admissible action (see the
        module docstring); ``obs [n, 28]`` and the slots' ``infos`` describe the current step."""
        obs64 = np.asarray(obs, dtype=np.float64).reshape(-1, OBS_DIM)
        n = len(obs64)
        out = np.asarray(proposed, dtype=np.float32).reshape(n, ACT_DIM).copy()
        if n == 0:
            return out
        state = self._state(infos, n)
        # one step moves a UAV at most v_max * dt and frees at most b(v_max) of braking distance: a constraint
        # whose rhs is below minus that cannot be violated by any action (most of them, most of the time)
        reach = cfg_reach(self.config)
        cons = self._constraints(obs64, state).reachable(reach)
        u_ref = out.astype(np.float64)
        finite = np.isfinite(u_ref).all(axis=1)
        u_safe = np.where(finite[:, None], np.clip(u_ref, -1.0, 1.0), 0.0)
        ok = finite.copy()
        watch = np.flatnonzero(cons.valid.any(axis=1) & finite)  # slots some constraint can bind
        if watch.size:
            sub = {k: v[watch] for k, v in state.items()}
            ok[watch] = self._slack(sub, cons.take(watch), u_safe[watch, None, :])[:, 0] >= 0.0
        self.decisions += n
        bad = np.flatnonzero(~ok)
        if bad.size:
            out[bad] = self._repair(
                {k: v[bad] for k, v in state.items()}, cons.take(bad), u_safe[bad]
            ).astype(np.float32)
            self.interventions += int(bad.size)
        return out

    def _repair(self, state: dict[str, np.ndarray], cons: _Constraints, u_ref: np.ndarray) -> np.ndarray:
        """The admissible action closest to each ``u_ref [b, 2]`` (or the least-bad one)."""
        b = len(u_ref)
        cands = np.concatenate(
            [u_ref[:, None, :], np.broadcast_to(self._lattice, (b, *self._lattice.shape))], 1
        )
        margins = self._margins(state, cons, cands)  # [b, C, K]
        slack = _worst(margins)
        feasible = slack >= 0.0
        dist = np.square(cands - u_ref[:, None, :]).sum(axis=2)
        has = feasible.any(axis=1)
        best = np.argmin(np.where(feasible, dist, np.inf), axis=1)
        # least-bad: the largest worst-case slack, ties to the closest; with teammates_first, among the
        # candidates that keep every teammate barrier (full braking does whenever the pairs started apart),
        # the largest worst-case slack of the rest
        key = slack
        if self.config.teammates_first:
            mates = cons.mate[:, None, :]
            mates_ok = _worst(np.where(mates, margins, np.inf)) >= 0.0
            rest = _worst(np.where(mates, np.inf, margins))
            key = np.where(np.any(mates_ok, axis=1, keepdims=True), np.where(mates_ok, rest, -np.inf), slack)
        worst = np.lexsort((dist, -key), axis=1)[:, 0] if b else np.zeros(0, dtype=np.int64)
        pick = np.where(has, best, worst)
        chosen = cands[np.arange(b), pick]
        self.infeasible += int((~has).sum())
        rows = np.flatnonzero(has)
        if rows.size:  # move back towards the policy's action while admissible
            sub = {k: v[rows] for k, v in state.items()}
            sub_cons = cons.take(rows)
            lo = np.zeros(rows.size)  # u_ref end: inadmissible
            hi = np.ones(rows.size)  # lattice end: admissible
            start, end = u_ref[rows], chosen[rows]
            for _ in range(_BISECTIONS):
                mid = 0.5 * (lo + hi)
                u_mid = start + mid[:, None] * (end - start)
                good = self._slack(sub, sub_cons, u_mid[:, None, :])[:, 0] >= 0.0
                hi = np.where(good, mid, hi)
                lo = np.where(good, lo, mid)
            chosen[rows] = start + hi[:, None] * (end - start)
        return chosen

    def _state(self, infos: Sequence[Mapping[str, Any]] | None, n: int) -> dict[str, np.ndarray]:
        """Own and teammates' states from the slots' infos (refused, naming the key, when one is missing)."""
        fast = getattr(infos, "radar_states", None)
        if callable(fast) and infos is not None and len(infos) == n:  # mmots.rollout's batched infos
            return self._clean_state(fast())
        if infos is None or len(infos) != n:
            raise ValueError(
                f"infos: the radar filter needs the per-slot infos {RADAR_INFOS} of every slot "
                f"(got {'none' if infos is None else f'{len(infos)} for {n} slots'})"
            )
        pos, psi, v, w = np.zeros((n, 2)), np.zeros(n), np.zeros(n), np.zeros(n)
        mates: list[np.ndarray] = []
        for k in range(n):
            info = infos[k]
            for key in RADAR_INFOS:
                if key not in info:
                    raise ValueError(f"infos[{k}]: has no {key!r} (the radar filter needs {RADAR_INFOS})")
            pos[k] = info["position"]
            psi[k], v[k], w[k] = info["heading"], info["speed"], info["yaw_rate"]
            mates.append(np.asarray(info["teammates"], dtype=np.float64).reshape(-1, 4))
        j = max((len(m) for m in mates), default=0)
        team = np.zeros((n, j, 4))
        known = np.zeros((n, j), dtype=bool)
        for k, m in enumerate(mates):
            team[k, : len(m)] = m
            known[k, : len(m)] = True
        return self._clean_state({"pos": pos, "psi": psi, "v": v, "w": w, "team": team, "known": known})

    def _clean_state(self, state: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The state checked (finite), clipped to the limits, with teammates beyond the radar's range unknown."""
        cfg = self.config
        pos, psi, v, w, team, known = (state[k] for k in ("pos", "psi", "v", "w", "team", "known"))
        if team.shape[1] and math.isfinite(cfg.radar_range_m):
            known &= np.hypot(*(team[:, :, :2] - pos[:, None, :]).transpose(2, 0, 1)) <= cfg.radar_range_m
        bad = ~(np.isfinite(pos).all(axis=1) & np.isfinite(psi) & np.isfinite(v) & np.isfinite(w))
        if bad.any() or not np.isfinite(team[known]).all():
            raise ValueError("infos: a position, heading, speed, yaw rate or teammate state is not finite")
        v = np.clip(v, 0.0, cfg.max_speed_mps)
        w = np.clip(w, -cfg.max_yaw_rate_radps, cfg.max_yaw_rate_radps)
        return {"pos": pos, "psi": psi, "v": v, "w": w, "team": team, "known": known}

    def _constraints(self, obs64: np.ndarray, state: dict[str, np.ndarray]) -> _Constraints:
        """The barrier constraints of every slot: one per known teammate, then one per lidar return."""
        cfg = self.config
        pos, psi, v = state["pos"], state["psi"], state["v"]
        team, known = state["team"], state["known"]
        b_own = cfg.braking_m(v)
        # teammates: half of h_ij each
        dist, normal_t = _away(pos, team[:, :, :2])
        h_t = dist - cfg.pair_distance_m - b_own[:, None] - cfg.braking_m(np.clip(team[..., 3], 0.0, None))
        rhs_t = -0.5 * cfg.alpha * h_t
        if not cfg.obstacles:
            return _Constraints(normal_t, rhs_t, known, np.ones(known.shape, dtype=bool))
        # lidar returns that are neither a known teammate nor the target: static points
        lid = obs64[:, :N_BEAMS]
        ang_c, ang_s = np.cos(psi)[:, None], np.sin(psi)[:, None]
        dx = ang_c * BEAM_COS[None, :] - ang_s * BEAM_SIN[None, :]  # world-frame beam directions [n, 24]
        dy = ang_s * BEAM_COS[None, :] + ang_c * BEAM_SIN[None, :]
        hit = np.isfinite(lid) & (lid < cfg.lidar_range_m - 1e-6)
        qx, qy = pos[:, :1] + lid * dx, pos[:, 1:2] + lid * dy  # [n, 24]
        body = cfg.uav_radius_m + _BODY_TOLERANCE_M
        near = np.zeros_like(hit)
        if team.shape[1]:
            gap = np.hypot(qx[:, :, None] - team[:, None, :, 0], qy[:, :, None] - team[:, None, :, 1])
            near |= ((gap <= body) & known[:, None, :]).any(axis=2)
        bearing = psi + obs64[:, 27]
        tx = pos[:, 0] + obs64[:, 24] * np.cos(bearing)
        ty = pos[:, 1] + obs64[:, 24] * np.sin(bearing)
        near |= np.hypot(qx - tx[:, None], qy - ty[:, None]) <= body
        static = hit & ~near
        lid_safe = np.where(static, lid, cfg.lidar_range_m)
        h_o = lid_safe * math.cos(HALF_SPACING) - cfg.safe_distance_m - cfg.margin_m - b_own[:, None]
        normal_o = -np.stack([dx, dy], axis=-1)
        normals, rhs, valid = [normal_t, normal_o], [rhs_t, -cfg.alpha * h_o], [known, static]
        if cfg.corners:
            beam = np.stack([dx, dy], axis=-1)
            a, b, ok = _corner_segments(pos, np.stack([qx, qy], axis=-1), static, beam, cfg.lidar_range_m)
            dist_c, normal_c = _away(pos, _nearest_on_segments(pos, a, b))
            normals.append(normal_c)
            rhs.append(-cfg.alpha * (dist_c - cfg.safe_distance_m - cfg.margin_m - b_own[:, None]))
            valid.append(ok)
        if cfg.memory_steps:
            points, seen = self._remembered(len(pos))
            dist_m, normal_m = _away(pos, points)
            normals.append(normal_m)
            rhs.append(-cfg.alpha * (dist_m - cfg.safe_distance_m - cfg.margin_m - b_own[:, None]))
            valid.append(seen.copy())  # a copy: this step's returns are remembered below, in place
            self._remember(np.stack([qx, qy], axis=-1), static)
        valid_all = np.concatenate(valid, axis=1)
        mate = np.zeros(valid_all.shape, dtype=bool)
        mate[:, : known.shape[1]] = True
        return _Constraints(np.concatenate(normals, axis=1), np.concatenate(rhs, axis=1), valid_all, mate)

    def _remembered(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Every slot's remembered static returns: ``[n, m * 24, 2]`` world points and ``[n, m * 24]`` validity,
        step ``k``'s in columns ``24 k`` to ``24 k + 23`` (a ring over the last ``m`` steps)."""
        if self._memory is None or len(self._memory[0]) != n:
            size = self.config.memory_steps * N_BEAMS
            self._memory = (np.zeros((n, size, 2)), np.zeros((n, size), dtype=bool))
            self._memory_next = 0
        return self._memory

    def _remember(self, points: np.ndarray, static: np.ndarray) -> None:
        """Keep this step's static returns ``points [n, 24, 2]`` (where ``static``), dropping the oldest step's."""
        assert self._memory is not None
        cols = slice((k := self._memory_next % self.config.memory_steps) * N_BEAMS, (k + 1) * N_BEAMS)
        self._memory[0][:, cols] = points
        self._memory[1][:, cols] = static
        self._memory_next += 1

    def _slack(self, state: dict[str, np.ndarray], cons: _Constraints, cands: np.ndarray) -> np.ndarray:
        """``[b, C]``: the worst ``c(u) - rhs`` over each slot's constraints for candidates ``cands [b, C, 2]``
        (``+inf`` where a slot has none); ``>= 0`` is admissible."""
        return _worst(self._margins(state, cons, cands))

    def _margins(self, state: dict[str, np.ndarray], cons: _Constraints, cands: np.ndarray) -> np.ndarray:
        """``[b, C, K]``: ``c(u) - rhs`` of each constraint for candidates ``cands [b, C, 2]`` (``+inf`` where
        not valid)."""
        cfg = self.config
        b, c = cands.shape[:2]
        if b == 0:
            return np.zeros((0, c, cons.valid.shape[1]))
        h = cfg.dt_s / cfg.substeps
        rep = lambda x: np.repeat(x, c)  # noqa: E731 - slot-major, as cands.reshape(-1, 2)
        flat = cands.reshape(-1, ACT_DIM)
        vx, vy, vs, _, _ = kinematics(
            rep(state["v"]),
            rep(state["w"]),
            rep(state["psi"]),
            flat[:, 0] * (cfg.max_accel_mps2 * h),
            flat[:, 1] * (cfg.max_yaw_accel_radps2 * h),
            np.full(b * c, cfg.max_speed_mps),
            cfg.max_yaw_rate_radps,
            cfg.drag_per_m * h,
            h,
            cfg.substeps,
            0,
        )
        delta = np.stack([vx.sum(axis=0), vy.sum(axis=0)], axis=-1).reshape(b, c, 2) * h
        gain = (cfg.braking_m(state["v"])[:, None] - cfg.braking_m(vs[-1]).reshape(b, c))[:, :, None]
        normal = cons.normal[:, None, :, :]  # [b, 1, K, 2]
        contrib = (
            delta[:, :, None, 0] * normal[..., 0] + delta[:, :, None, 1] * normal[..., 1] + gain
        )  # [b, C, K]
        return np.where(cons.valid[:, None, :], contrib - cons.rhs[:, None, :], np.inf)


class RadarCornersFiltered(RadarFiltered):
    """``radar-corners:SPEC``: :class:`RadarFiltered` with its memory (as ``radar-memory``), its corner
    guards (``corners``) and teammates first when no action is admissible (``teammates_first``; see the
    module docstring)."""

    @classmethod
    def spec_config(cls) -> RadarFilterConfig:
        return RadarMemoryFiltered.spec_config().replace(corners=True, teammates_first=True)


class RadarMemoryFiltered(RadarFiltered):
    """``radar-memory:SPEC``: :class:`RadarFiltered` that remembers its static lidar returns for
    :meth:`RadarFilterConfig.memory_steps_from_kinematics` steps (see the module docstring)."""

    @classmethod
    def spec_config(cls) -> RadarFilterConfig:
        base = RadarFilterConfig()
        return base.replace(memory_steps=base.memory_steps_from_kinematics())
