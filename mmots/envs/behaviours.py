"""Scripted behaviours as :class:`~mmots.policy.Policy` objects: evaders and the scripted pursuer.

The evader behaviours are registered by name in :data:`mmots.registry.EVADER_BEHAVIOURS` (a new one is a
``Policy`` subclass plus one ``EVADER_BEHAVIOURS.register(name, cls)``); the scripted pursuer is the
``scripted`` kind of :data:`mmots.registry.POLICY_KINDS`, and with its detours the ``scripted-detour`` kind.

All of them steer the same way: a desired direction in the body frame is turned into a yaw-rate set point,
and a proportional controller on the yaw rate gives the angular-acceleration action. They read the
28-value observation (lidar in ``obs[:24]``, target distance ``obs[24]``, heading ``obs[26]``, bearing
to target ``obs[27]``), and the evaders also the ``info`` dicts the environment gives them. ``static`` and
``avoid`` also have ``act_many(policies, obs [K, n, 28], speed, yaw_rate)``: the same computation for the
evaders of ``K`` episodes (one instance each) in one call, which the batched arena uses without building
info dicts.

``static``
    brakes and stays (the stage-1 evaders).
``avoid``
    smooth wandering (a seeded random walk of the desired heading) at a cruise speed of half the speed
    limit, steering away from whatever the lidar sees within 30 m: obstacles, walls and pursuers alike.
    This is the literal reading of the paper's eq. (23): the evader only knows it must not collide.
``flee``
    knows the pursuers' positions (the paper's radar: ``info["pursuer_positions"]``), flies at full speed
    away from them, weighted by 1/distance, while steering away from obstacles within 30 m.
``scripted``
    the scripted pursuer (a Table 2 baseline): turns toward the bearing of its target and away from lidar
    returns within 25 m (ignoring the returns of the target itself), full throttle when the way ahead is
    clear, braking when an obstacle is close ahead. It uses the observation only; its yaw rate is estimated
    from the change of heading between calls (one stateful estimate per slot). In front of a wall across
    the way the two pulls cancel and it stops there.
``scripted-detour``
    the same with ``detour=True`` (for the cluttered rows): when the way to the target is blocked
    (a beam next to its bearing sees something short of the target within ``look_ahead`` = 40 m, and so
    does a neighbour of that beam: a lone return, such as a teammate's body, is left to the repulsion) it
    aims instead at the open gap nearest the bearing (three neighbouring beams that see nothing that close:
    at 25 m, more than 13 m wide), keeping to the side it chose (left or right of the obstacle) until the
    way is clear again, so that a wall across the way is flown around. Where the way is clear it flies as
    ``scripted`` does. A kind of its own rather than a change of ``scripted``, so that Table 2's baseline
    and the trajectories pinned in ``tests/test_batched_arena.py`` stay as they were (on the default layout
    the detour does engage, e.g. against the ``flee`` evader).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numba import njit

from mmots.envs.lidar import BEAM_ANGLES, np_clip, np_sum
from mmots.policy import Policy
from mmots.registry import EVADER_BEHAVIOURS

_COS, _SIN = np.cos(BEAM_ANGLES), np.sin(BEAM_ANGLES)
_FRONT = np.cos(BEAM_ANGLES) > np.cos(np.deg2rad(50.0))  # beams within +-45 deg of straight ahead
_STEP = 2.0 * np.pi / len(BEAM_ANGLES)  # angle between neighbouring beams (rad)


def _clip(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    # np.clip's Python-level dispatch costs more than the arithmetic on these few-element arrays
    return np.minimum(np.maximum(x, lo), hi)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@njit(cache=True)
def _repulsion_k(lidar, radius, ignore):  # pragma: no cover
    """:meth:`_Steering._repulsion` compiled (the same floats: a few numpy calls on a handful of rows cost
    more than the arithmetic); ``ignore`` is ``[0, 0]`` for none."""
    k_n, nb = lidar.shape
    rx, ry = np.empty(k_n), np.empty(k_n)
    wc, ws = np.empty(nb), np.empty(nb)
    for k in range(k_n):
        for b in range(nb):
            x = np_clip((radius - lidar[k, b]) / radius, 0.0, 1.0)
            w = 0.0 if ignore.shape[0] and ignore[k, b] else x * x
            wc[b], ws[b] = w * _COS[b], w * _SIN[b]
        rx[k], ry[k] = -np_sum(wc), -np_sum(ws)
    return rx, ry


@njit(cache=True)
def _clip_ratio(a, b, scale):  # pragma: no cover
    """``_clip((a - b) / scale, -1, 1)`` of float64 arrays, compiled (the same floats)."""
    out = np.empty(a.shape[0])
    for k in range(a.shape[0]):
        out[k] = np_clip((a[k] - b[k]) / scale, -1.0, 1.0)
    return out


@njit(cache=True)
def _steer_k(turn, omega, gain, wmax, scale):  # pragma: no cover
    """:meth:`_Steering._steer` compiled (the same floats)."""
    out = np.empty(turn.shape[0])
    for k in range(turn.shape[0]):
        out[k] = np_clip((np_clip(gain * turn[k], -wmax, wmax) - omega[k]) / scale, -1.0, 1.0)
    return out


_NO_IGNORE = np.zeros((0, 0), dtype=bool)


class _Steering(Policy):
    """Shared steering: desired body-frame direction -> ``[accel, yaw-accel]`` fractions."""

    def __init__(
        self,
        dt: float = 0.5,
        max_yaw_rate: float = 1.5,
        max_yaw_accel: float = 3.0,
        max_accel: float = 5.0,
        max_speed: float = 6.0,
        heading_gain: float = 1.0,
    ):
        self.dt, self.max_yaw_rate, self.max_yaw_accel = dt, max_yaw_rate, max_yaw_accel
        self.max_accel, self.max_speed, self.heading_gain = max_accel, max_speed, heading_gain
        self._last_heading: np.ndarray | None = None

    def reset(self, agent_ids: Sequence[str], rng: np.random.Generator | None = None) -> None:
        super().reset(agent_ids, rng)
        self._last_heading = None

    def _yaw_rates(self, obs: np.ndarray, infos: Sequence[Mapping[str, Any]] | None) -> np.ndarray:
        if infos is not None and len(infos) == len(obs) and all("yaw_rate" in i for i in infos):
            return np.array([i["yaw_rate"] for i in infos], dtype=np.float64)
        heading = obs[:, 26].astype(np.float64)
        if self._last_heading is None or len(self._last_heading) != len(heading):
            omega = np.zeros(len(obs))
        else:
            omega = _clip(
                _wrap(heading - self._last_heading) / self.dt, -self.max_yaw_rate, self.max_yaw_rate
            )
        self._last_heading = heading
        return omega

    def _steer(self, turn: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """Angular-acceleration fraction that drives the yaw rate toward ``gain * turn``."""
        return _steer_k(turn, omega, self.heading_gain, self.max_yaw_rate, self.max_yaw_accel * self.dt)

    @staticmethod
    def _speeds(infos: Sequence[Mapping[str, Any]] | None) -> np.ndarray | None:
        """The speeds (m/s) the environment reported, or ``None`` without them."""
        if infos is None or not all("speed" in i for i in infos):
            return None
        return np.array([i["speed"] for i in infos])

    def _throttle(self, speed_target: np.ndarray, speed: np.ndarray | None) -> np.ndarray:
        if speed is None:
            return np.where(speed_target > 0.0, 1.0, -1.0)
        return _clip_ratio(speed_target, speed, self.max_accel * self.dt)

    @staticmethod
    def _repulsion(
        lidar: np.ndarray, radius: float, ignore: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Body-frame push ``(x, y)`` away from returns closer than ``radius`` (stronger when closer)."""
        return _repulsion_k(lidar, float(radius), _NO_IGNORE if ignore is None else ignore)


class StaticBehaviour(Policy):
    """Brakes to a standstill and stays (speed 0 is the lower speed limit)."""

    name = "static"

    def act(self, obs, infos=None):
        out = np.zeros((len(obs), 2), dtype=np.float32)
        out[:, 0] = -1.0
        return out

    @classmethod
    def act_many(cls, policies, obs, speed, yaw_rate):
        """``act`` for the evader slots ``obs [K, n, 28]`` of ``K`` episodes, one instance each: ``[K, n, 2]``."""
        return policies[0].act(obs.reshape(-1, obs.shape[-1])).reshape(obs.shape[0], obs.shape[1], 2)


class AvoidBehaviour(_Steering):
    """Smooth seeded wandering at ``cruise_fraction * v_max`` that steers away from all lidar returns."""

    name = "avoid"

    def __init__(
        self, cruise_fraction: float = 0.5, avoid_radius: float = 30.0, wander_rate: float = 0.3, **kw: Any
    ):
        super().__init__(**kw)
        if not 0.0 <= cruise_fraction <= 1.0:
            raise ValueError(f"cruise_fraction: expected a number in [0, 1], got {cruise_fraction!r}")
        self.cruise_fraction, self.avoid_radius, self.wander_rate = cruise_fraction, avoid_radius, wander_rate
        self._wander: np.ndarray | None = None

    def reset(self, agent_ids, rng=None):
        super().reset(agent_ids, rng)
        self._wander = None

    def act(self, obs, infos=None):
        wander = self._advance(len(obs))
        return self._command(obs, wander, self._yaw_rates(obs, infos), self._speeds(infos))

    @classmethod
    def act_many(cls, policies, obs, speed, yaw_rate):
        """``act`` for the evader slots ``obs [K, n, 28]`` of ``K`` episodes, one instance (and random walk)
        each, from their speeds and yaw rates ``[K, n]``: ``[K, n, 2]``; the instances share their settings."""
        k, n = obs.shape[0], obs.shape[1]
        wander = np.concatenate([p._advance(n) for p in policies])
        out = policies[0]._command(obs.reshape(k * n, -1), wander, yaw_rate.reshape(-1), speed.reshape(-1))
        return out.reshape(k, n, 2)

    def _advance(self, n: int) -> np.ndarray:
        """One step of the mean-reverting random walk of the desired heading offsets (rad) of ``n`` slots."""
        rng = getattr(self, "rng", None)
        if rng is None:  # used outside an environment: a fixed, documented stream
            rng = self.rng = np.random.default_rng(0)
        if self._wander is None or len(self._wander) != n:
            self._wander = np.zeros(n)
        self._wander = 0.9 * self._wander + self.wander_rate * rng.standard_normal(n)
        return self._wander

    def _command(
        self, obs: np.ndarray, wander: np.ndarray, omega: np.ndarray, speed: np.ndarray | None
    ) -> np.ndarray:
        rx, ry = self._repulsion(obs[:, :24].astype(np.float64), self.avoid_radius)
        gx = np.cos(wander) + 3.0 * rx
        gy = np.sin(wander) + 3.0 * ry
        turn = np.arctan2(gy, gx)
        target = np.full(len(obs), self.cruise_fraction * self.max_speed)
        out = np.empty((len(obs), 2), dtype=np.float32)  # cast on assignment: np.stack(...).astype's floats
        out[:, 0], out[:, 1] = self._throttle(target, speed), self._steer(turn, omega)
        return out


class FleeBehaviour(_Steering):
    """Full speed away from the pursuers (known positions), steering away from obstacles."""

    name = "flee"

    def __init__(self, avoid_radius: float = 30.0, **kw: Any):
        super().__init__(**kw)
        self.avoid_radius = avoid_radius

    def act(self, obs, infos=None):
        n = len(obs)
        gx, gy = np.zeros(n), np.zeros(n)
        for k in range(n):
            info = infos[k] if infos is not None else {}
            pos = np.asarray(info.get("position", (0.0, 0.0)), dtype=np.float64)
            threats = np.asarray(info.get("pursuer_positions", np.zeros((0, 2))), dtype=np.float64).reshape(
                -1, 2
            )
            if len(threats):
                away = pos - threats
                d = np.maximum(np.linalg.norm(away, axis=1, keepdims=True), 1e-6)
                v = (away / d**2).sum(axis=0)  # unit vectors weighted by 1/distance
                psi = float(obs[k, 26])
                c, s = np.cos(psi), np.sin(psi)  # world -> body frame
                bx, by = c * v[0] + s * v[1], -s * v[0] + c * v[1]
                norm = max(np.hypot(bx, by), 1e-9)
                gx[k], gy[k] = bx / norm, by / norm
            else:
                gx[k] = 1.0
        rx, ry = self._repulsion(obs[:, :24].astype(np.float64), self.avoid_radius)
        turn = np.arctan2(gy + 3.0 * ry, gx + 3.0 * rx)
        speed = np.full(n, self.max_speed)
        out = np.stack(
            [self._throttle(speed, self._speeds(infos)), self._steer(turn, self._yaw_rates(obs, infos))],
            axis=1,
        )
        return out.astype(np.float32)


class ScriptedPursuer(_Steering):
    """Pursuit of the observed bearing with lidar avoidance (and with ``detour``, detours around what blocks
    the way); observation only (module docstring)."""

    name = "scripted"

    def __init__(
        self,
        avoid_radius: float = 25.0,
        brake_distance: float = 14.0,
        detour: bool = False,
        look_ahead: float = 40.0,
        side_penalty: float = 0.6,
        **kw: Any,
    ):
        super().__init__(**kw)
        self.avoid_radius, self.brake_distance = avoid_radius, brake_distance
        self.detour, self.look_ahead, self.side_penalty = bool(detour), look_ahead, side_penalty
        self._side: np.ndarray | None = None

    def reset(self, agent_ids, rng=None):
        super().reset(agent_ids, rng)
        self._side = None

    def _detour(self, seen: np.ndarray, dist: np.ndarray, bearing: np.ndarray) -> np.ndarray:
        """Body-frame direction (rad) to fly: the bearing, or the nearest open gap when the way is blocked.

        ``seen [n, 24]``: lidar with the target's own returns removed; ``dist``, ``bearing`` ``[n]``.
        """
        n = len(seen)
        if self._side is None or len(self._side) != n:
            self._side = np.zeros(n)
        reach = np.minimum(dist - 2.0, self.look_ahead)[:, None]
        k0 = np.floor((bearing % (2.0 * np.pi)) / _STEP).astype(np.intp) % len(BEAM_ANGLES)
        k1 = (k0 + 1) % len(BEAM_ANGLES)
        rows = np.arange(n)
        free = seen >= reach
        # something at least two beams wide: a lone short beam (a UAV body, a thin post) is left to repulsion
        wall = ~free & (~np.roll(free, 1, axis=1) | ~np.roll(free, -1, axis=1))
        blocked = wall[rows, k0] | wall[rows, k1]
        out = bearing.copy()
        if not blocked.any():
            self._side[:] = 0.0
            return out
        wide = free & np.roll(free, 1, axis=1) & np.roll(free, -1, axis=1)
        rel = _wrap(BEAM_ANGLES[None, :] - bearing[:, None])  # beam angle from the bearing (rad)
        side = np.sign(rel)
        cost = np.abs(rel) + self.side_penalty * ((self._side[:, None] != 0) & (side != self._side[:, None]))
        cost = np.where(wide, cost, np.inf)
        best = cost.argmin(axis=1)
        some = blocked & np.isfinite(cost[rows, best])
        out[some] = bearing[some] + rel[rows, best][some]
        self._side = np.where(some, side[rows, best], np.where(blocked, self._side, 0.0))
        return out

    def act(self, obs, infos=None):
        obs64 = obs.astype(np.float64)
        lidar, dist, bearing = obs64[:, :24], obs64[:, 24:25], obs64[:, 27:28]
        # returns that are the target itself (near its bearing, at about its distance) are not obstacles
        # (a return well short of the target distance is something else: another pursuer, an obstacle)
        own = (np.abs(_wrap(BEAM_ANGLES[None, :] - bearing)) < np.deg2rad(25.0)) & (
            np.abs(lidar - dist) < 2.0
        )
        rx, ry = self._repulsion(lidar, self.avoid_radius, ignore=own)
        heading = (
            self._detour(np.where(own, np.inf, lidar), dist[:, 0], bearing[:, 0])
            if self.detour
            else bearing[:, 0]
        )
        gain = 2.5
        gx = np.cos(heading) + gain * rx
        gy = np.sin(heading) + gain * ry
        turn = np.arctan2(gy, gx)
        front = np.where(own | ~_FRONT[None, :], np.inf, lidar).min(axis=1)
        throttle = np.where((front < self.brake_distance) | (np.abs(turn) > 1.2), -0.6, 1.0)
        out = np.stack([throttle, self._steer(turn, self._yaw_rates(obs, None))], axis=1)
        return out.astype(np.float32)


def make_behaviour(name: str, **kwargs: Any) -> Policy:
    """A fresh evader behaviour by its :data:`mmots.registry.EVADER_BEHAVIOURS` name (``static``, ``avoid``, ...)."""
    if not isinstance(name, str) or name not in EVADER_BEHAVIOURS:
        raise ValueError(f"behaviour: unknown name {name!r}; known: {', '.join(EVADER_BEHAVIOURS.names())}")
    return EVADER_BEHAVIOURS.get(name)(**kwargs)


class DetourPursuer(ScriptedPursuer):
    """The scripted pursuer with its detours on (``scripted-detour``, for clutter)."""

    name = "scripted-detour"

    def __init__(self, **kw: Any):
        super().__init__(**{"detour": True, **kw})
