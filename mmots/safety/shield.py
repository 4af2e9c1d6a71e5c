"""A decentralised collision shield: a :class:`~mmots.policy.Policy` wrapper that overrides unsafe actions.

Each slot (one UAV) is shielded from its **own** observation only: the 24 lidar distances, the distance and
bearing of its target (so that the evader it is meant to catch is not mistaken for an obstacle), its
heading, and its own speed and yaw rate as the environment reports them (``infos[k]["speed"]``,
``infos[k]["yaw_rate"]``; without infos they are predicted from the shield's previous action with the known
kinematics). It never reads a teammate's state.

**What is safe.** An action is *admissible* when, flown for one environment step and followed by a backup
manoeuvre (full braking with the yaw acceleration at -1, 0 or +1: three backups), the UAV's predicted
centroid stays at least ``safe_distance_m + margin_m`` from every lidar return over ``horizon_s``, checked
every ``check_every_s``. The motion is predicted with the arena's exact substep model (unicycle, speed in
``[0, v_max]``, yaw-rate limit, quadratic drag; ``mmots.envs.arena``), in the body frame of the current step.
Braking ends at rest, so a UAV whose braking path is clear of static returns stays clear: checking one
step plus a backup is enough for walls and obstacles.

**Moving returns.** Teammates are UAV bodies (0.5 m radius) that the beams hit like obstacles, and they
move. A return that neither neighbouring beam continues (an *isolated* return, as a UAV body beyond the
safe distance always is: it subtends less than one beam spacing) is treated as something that may fly
straight at us: its reach after ``t`` seconds is ``other_speed_mps * t`` for ``other_reaction_s``, then
braking at ``other_brake_mps2``. Returns that adjacent beams continue (walls, obstacles) are static. The
isolated returns of the previous step are kept, carried into the current body frame by dead reckoning
(the exact kinematics of the action this shield returned), and aged by one step, because a UAV body falls
between the 15-degree beams as often as not. This is conservative but decentralised: nothing is known of
a teammate except where the beams saw it.

**Which action.** The policy's action is returned bit-exactly unchanged when it is admissible (always, when
nothing is within reach). Otherwise, in ``mode="search"``, the admissible action closest to it (Euclidean
in the action box) among ``grid x grid`` actions spread over ``[-1, 1]^2`` is returned; when none is
admissible, the one with the largest worst-case clearance (ties: the closest to the policy's). In
``mode="backup"`` the candidates are only the three backup manoeuvres themselves.
The choice between the two is measured in ``results/shield/README.md``.

Every computation is per slot and vectorised with numpy over slots; no step couples two slots, so a batch
gives the same actions as each slot flown alone. Non-finite observations are read as returns at 0 m
(unsafe), a non-finite policy action as unsafe; the output is always finite and inside ``[-1, 1]^2``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mmots.envs.config import ArenaConfig
from mmots.envs.lidar import BEAM_ANGLES, N_BEAMS
from mmots.policy import ACT_DIM, Policy

_COS_B, _SIN_B = np.cos(BEAM_ANGLES), np.sin(BEAM_ANGLES)
#: yaw-acceleration fraction of each backup manoeuvre (all brake at full deceleration)
_BACKUP_YAW = np.array([0.0, -1.0, 1.0])
MODES = ("search", "backup")
#: distance used for "no point" padding (m)
_FAR = 1e6


def arena_fields(a: ArenaConfig) -> dict[str, Any]:
    """The safety layers' config fields that copy the arena: safe distance, body radius, step, kinematic
    limits, drag and lidar range (SI units, the fields' names)."""
    return {
        "safe_distance_m": a.safe_distance,
        "uav_radius_m": a.uav_radius,
        "dt_s": a.dt,
        "substeps": a.substeps,
        "max_speed_mps": a.max_speed,
        "max_accel_mps2": a.max_accel,
        "max_yaw_rate_radps": a.max_yaw_rate,
        "max_yaw_accel_radps2": a.max_yaw_accel,
        "drag_per_m": a.drag_coefficient,
        "lidar_range_m": a.lidar_range,
    }


@dataclass(frozen=True)
class ShieldConfig:
    """Parameters of :class:`Shielded` (lengths in m, times in s, speeds in m/s).

    The kinematic fields must match the arena the shield flies in; :meth:`from_arena` copies them from an
    :class:`~mmots.envs.ArenaConfig` (the defaults are the paper's, as in ``ArenaConfig()``).
    """

    safe_distance_m: float = 6.0
    """l_min: the clearance below which the environment counts a collision (``ArenaConfig.safe_distance``)"""
    margin_m: float = 1.0
    """extra clearance kept on top of ``safe_distance_m`` (covers the 15-degree beam spacing and the
    check interval)"""
    horizon_s: float = 2.0
    """how far ahead the motion is predicted: one step of the action, then the backup until at rest"""
    check_every_s: float = 0.25
    """interval of the clearance checks along the predicted path (a multiple of the physics substep)"""
    other_speed_mps: float = 6.0
    """assumed speed at which an isolated return (possibly a teammate) may approach"""
    other_reaction_s: float = 0.5
    """how long an isolated return may keep approaching before it brakes (one step: it may not see us)"""
    other_brake_mps2: float = 5.0
    """deceleration of an isolated return once it brakes"""
    isolation_gap_m: float = 2.0
    """a return whose neighbouring beams both read more than this much differently (or nothing) is isolated"""
    target_tolerance_m: float = 1.5
    """a return within this distance of where the target's body should be is the target (not an obstacle)"""
    memory: bool = True
    """keep the previous step's isolated returns (dead-reckoned into the current frame, aged one step)"""
    mode: str = "search"
    """``"search"``: the admissible grid action closest to the policy's; ``"backup"``: only the backups"""
    grid: int = 7
    """candidate actions per action axis in ``"search"`` mode (``grid**2`` candidates)"""
    dt_s: float = 0.5
    substeps: int = 6
    max_speed_mps: float = 6.0
    max_accel_mps2: float = 5.0
    max_yaw_rate_radps: float = 1.5
    max_yaw_accel_radps2: float = 3.0
    drag_per_m: float = 0.0139
    uav_radius_m: float = 0.5
    lidar_range_m: float = 50.0

    def __post_init__(self) -> None:
        for name in (
            "horizon_s",
            "check_every_s",
            "dt_s",
            "max_speed_mps",
            "max_accel_mps2",
            "max_yaw_rate_radps",
            "max_yaw_accel_radps2",
            "lidar_range_m",
            "other_brake_mps2",
        ):
            _check(self, name, positive=True)
        for name in (
            "safe_distance_m",
            "margin_m",
            "other_speed_mps",
            "other_reaction_s",
            "isolation_gap_m",
            "target_tolerance_m",
            "drag_per_m",
            "uav_radius_m",
        ):
            _check(self, name, positive=False)
        for name, lo in (("substeps", 1), ("grid", 2)):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < lo:
                raise ValueError(f"{name}: expected an integer >= {lo}, got {v!r}")
        if self.mode not in MODES:
            raise ValueError(f"mode: expected one of {MODES}, got {self.mode!r}")
        if self.horizon_s < self.dt_s:
            raise ValueError(f"horizon_s: must cover at least one step ({self.dt_s} s), got {self.horizon_s}")
        if self.check_stride < 1:
            raise ValueError(f"check_every_s: shorter than one physics substep: {self.check_every_s}")

    @property
    def substep_s(self) -> float:
        return self.dt_s / self.substeps

    @property
    def horizon_substeps(self) -> int:
        return int(math.ceil(self.horizon_s / self.substep_s - 1e-9))

    @property
    def check_stride(self) -> int:
        return int(round(self.check_every_s / self.substep_s))

    @property
    def required_m(self) -> float:
        """The clearance every predicted position must keep (m)."""
        return self.safe_distance_m + self.margin_m

    @classmethod
    def from_arena(cls, arena: ArenaConfig | None = None, **changes: Any) -> ShieldConfig:
        """The kinematics and safe distance of ``arena`` (default ``ArenaConfig()``), plus ``changes``."""
        a = arena if arena is not None else ArenaConfig()
        fields = {**arena_fields(a), "other_speed_mps": a.max_speed, "other_brake_mps2": a.max_accel}
        return cls(**{**fields, **changes})

    def replace(self, **changes: Any) -> ShieldConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _check(cfg: ShieldConfig, name: str, positive: bool) -> None:
    v = getattr(cfg, name)
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    if not ok or (v <= 0 if positive else v < 0):
        raise ValueError(f"{name}: expected a finite number {'> 0' if positive else '>= 0'}, got {v!r}")
    object.__setattr__(cfg, name, float(v))


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


class Shielded(Policy):
    """``policy`` behind the decentralised collision shield (see the module docstring).

    ``Shielded(load_policy("dt:DIR"))`` or ``load_policy("shielded:dt:DIR")``. :attr:`interventions`
    counts the slots whose action was changed, :attr:`decisions` all slot decisions (since construction).
    """

    needs_path = True

    @classmethod
    def from_spec(cls, path: str, **kwargs: Any) -> Policy:
        """``shielded:SPEC``: the policy of ``SPEC`` (any :func:`mmots.registry.load_policy` spec) behind the shield."""
        from mmots.registry import load_policy

        return cls(load_policy(path, **kwargs))

    def __init__(self, policy: Policy, config: ShieldConfig | None = None):
        if not isinstance(policy, Policy):
            raise ValueError(f"policy: expected a Policy, got {policy!r}")
        self.inner = policy
        self.config = config if config is not None else ShieldConfig()
        if not isinstance(self.config, ShieldConfig):
            raise ValueError(f"config: expected a ShieldConfig, got {self.config!r}")
        self.name = f"shielded-{policy.name}"
        self.interventions = 0
        self.decisions = 0
        cfg = self.config
        if cfg.mode == "search":
            g = np.linspace(-1.0, 1.0, cfg.grid)
            self._grid = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)
        else:
            self._grid = np.stack([np.full(3, -1.0), _BACKUP_YAW], axis=1)
        self._state: dict[str, np.ndarray] | None = None

    # -- the Policy interface --------------------------------------------------------------------------
    def reset(self, agent_ids: Sequence[str], rng: np.random.Generator | None = None) -> None:
        super().reset(agent_ids, rng)
        self.inner.reset(agent_ids, rng)
        self._state = None

    def observe(self, rewards: np.ndarray, dones: np.ndarray) -> None:
        self.inner.observe(rewards, dones)

    def act(self, obs: np.ndarray, infos: Sequence[Mapping[str, Any]] | None = None) -> np.ndarray:
        obs = np.asarray(obs)
        proposed = np.asarray(self.inner.act(obs, infos), dtype=np.float32).reshape(len(obs), ACT_DIM)
        return self.filter(obs, proposed, infos)

    # -- the shield ------------------------------------------------------------------------------------
    def filter(
        self, obs: np.ndarray, proposed: np.ndarray, infos: Sequence[Mapping[str, Any]] | None = None
    ) -> np.ndarray:
        """``float32 [n, 2]`` actions: ``proposed`` where admissible, else the closest admissible one.

        Updates the per-slot memory (previous isolated returns, dead-reckoned pose); call once per step.
        """
        cfg = self.config
        obs64 = np.nan_to_num(
            np.asarray(obs, dtype=np.float64).reshape(-1, 28), nan=0.0, posinf=0.0, neginf=0.0
        )
        n = len(obs64)
        out = np.array(proposed, dtype=np.float32, copy=True).reshape(n, ACT_DIM)
        st = self._state if self._state is not None and len(self._state["v"]) == n else None
        speed, yaw_rate = self._own_motion(n, infos, st)
        heading = obs64[:, 26]

        pts, reach_age, moving = self._returns(obs64, heading, st)
        # per slot: could anything be reached within the horizon? (exact screen: no path can be longer)
        own_reach = cfg.max_speed_mps * cfg.dt_s + cfg.max_speed_mps**2 / (2.0 * cfg.max_accel_mps2)
        dist = np.hypot(pts[..., 0], pts[..., 1])
        gap_now = dist - np.where(moving, self._reach(cfg.horizon_s + reach_age), 0.0)
        relevant = gap_now < cfg.required_m + own_reach + 1e-6
        near = relevant.any(axis=1)
        finite = np.asarray(np.isfinite(out).all(axis=1))
        ok_box: np.ndarray = finite & (np.abs(out) <= 1.0).all(axis=1)
        rows = np.nonzero(near | ~ok_box)[0]
        if len(rows):
            # only the returns some path could reach (the rest cannot lower a margin); rows padded far away
            k = max(int(relevant[rows].sum(axis=1).max()), 1)
            sel = np.argsort(~relevant[rows], axis=1, kind="stable")[:, :k]
            sub = np.arange(len(rows))[:, None]
            keep = relevant[rows][sub, sel]
            p_r = np.where(keep[..., None], pts[rows][sub, sel], _FAR)
            a_r, m_r = reach_age[rows][sub, sel], moving[rows][sub, sel] & keep
            prop = np.where(np.isfinite(out[rows]), out[rows], 0.0).astype(np.float64)
            prop = np.minimum(np.maximum(prop, -1.0), 1.0)
            margin0 = self._margins(prop[:, None, :], speed[rows], yaw_rate[rows], p_r, a_r, m_r)[:, 0]
            clipped = rows[(margin0 >= 0.0) & finite[rows] & ~ok_box[rows]]
            out[clipped] = prop[(margin0 >= 0.0) & finite[rows] & ~ok_box[rows]].astype(np.float32)
            bad = (margin0 < 0.0) | ~finite[rows]
            fix = rows[bad]
            if len(fix):
                p_r, a_r, m_r = p_r[bad], a_r[bad], m_r[bad]
                cand = np.broadcast_to(self._grid, (len(fix), *self._grid.shape))
                margins = self._margins(cand, speed[fix], yaw_rate[fix], p_r, a_r, m_r)
                gap = np.hypot(cand[..., 0] - prop[bad, None, 0], cand[..., 1] - prop[bad, None, 1])
                safe = margins >= 0.0
                # closest admissible; with none, the largest worst-case clearance, then the closest
                key_safe = np.where(safe, gap, np.inf)
                best_safe = key_safe.argmin(axis=1)
                order = np.lexsort((gap, -margins), axis=1)[:, 0]
                pick = np.where(safe.any(axis=1), best_safe, order)
                out[fix] = cand[np.arange(len(fix)), pick].astype(np.float32)
                self.interventions += len(fix)
        self.decisions += n
        self._remember(obs64, out, speed, yaw_rate, heading, pts, moving, st)
        return out

    def _own_motion(
        self, n: int, infos: Sequence[Mapping[str, Any]] | None, st: dict[str, np.ndarray] | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Own speed (m/s) and yaw rate (rad/s): the env's report, else the prediction of the last step."""
        cfg = self.config
        if st is not None:
            speed, yaw = st["v"].copy(), st["w"].copy()
        else:
            speed, yaw = np.zeros(n), np.zeros(n)  # episodes start at rest
        if infos is not None and len(infos) == n:
            for k, info in enumerate(infos):
                if "speed" in info:
                    speed[k] = float(info["speed"])
                if "yaw_rate" in info:
                    yaw[k] = float(info["yaw_rate"])
        speed = np.nan_to_num(speed, nan=cfg.max_speed_mps)
        yaw = np.nan_to_num(yaw, nan=0.0)
        return (
            np.minimum(np.maximum(speed, 0.0), cfg.max_speed_mps),
            np.minimum(np.maximum(yaw, -cfg.max_yaw_rate_radps), cfg.max_yaw_rate_radps),
        )

    def _returns(
        self, obs64: np.ndarray, heading: np.ndarray, st: dict[str, np.ndarray] | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Lidar returns in the body frame ``[n, P, 2]``, their age (s) ``[n, P]`` and moving flags ``[n, P]``."""
        cfg = self.config
        lid = np.minimum(np.maximum(obs64[:, :N_BEAMS], 0.0), cfg.lidar_range_m)
        dist_t, bearing = obs64[:, 24:25], obs64[:, 27:28]
        hit = lid < cfg.lidar_range_m - 1e-3
        # the target's own body is not an obstacle: a return near its bearing at about its distance
        r = cfg.uav_radius_m
        off = np.abs(_wrap(BEAM_ANGLES[None, :] - bearing))
        half = np.arcsin(
            np.minimum(1.0, (r + cfg.target_tolerance_m) / np.maximum(dist_t, r + cfg.target_tolerance_m))
        )
        target = (off <= half) & (np.abs(lid - (dist_t - r)) < cfg.target_tolerance_m)
        hit &= ~target
        left, right = np.roll(lid, 1, axis=1), np.roll(lid, -1, axis=1)
        hl, hr = np.roll(hit, 1, axis=1), np.roll(hit, -1, axis=1)
        gap = cfg.isolation_gap_m
        isolated = hit & (~hl | (np.abs(lid - left) > gap)) & (~hr | (np.abs(lid - right) > gap))
        px = np.where(hit, lid * _COS_B, _FAR)
        py = np.where(hit, lid * _SIN_B, _FAR)
        pts = np.stack([px, py], axis=-1)
        age = np.zeros(pts.shape[:2])
        moving = isolated
        if cfg.memory and st is not None:
            # last step's isolated returns, from the dead-reckoned world frame into this body frame
            c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
            dx = st["mem"][..., 0] - st["pos"][:, None, 0]
            dy = st["mem"][..., 1] - st["pos"][:, None, 1]
            valid = st["mem_valid"]
            mx = np.where(valid, c * dx + s * dy, _FAR)
            my = np.where(valid, -s * dx + c * dy, _FAR)
            pts = np.concatenate([pts, np.stack([mx, my], axis=-1)], axis=1)
            age = np.concatenate([age, np.full(valid.shape, cfg.dt_s)], axis=1)
            moving = np.concatenate([moving, valid], axis=1)
        return pts, age, moving

    def _reach(self, t: np.ndarray) -> np.ndarray:
        """How far (m) an isolated return may have approached after ``t`` s (any shape)."""
        cfg = self.config
        v, tr, b = cfg.other_speed_mps, cfg.other_reaction_s, cfg.other_brake_mps2
        s = np.minimum(np.maximum(t - tr, 0.0), v / b)
        return v * np.minimum(t, tr) + v * s - 0.5 * b * s * s

    def _margins(
        self,
        actions: np.ndarray,
        speed: np.ndarray,
        yaw_rate: np.ndarray,
        pts: np.ndarray,
        age: np.ndarray,
        moving: np.ndarray,
    ) -> np.ndarray:
        """Worst-case clearance minus the required one ``[m, C]`` of ``actions [m, C, 2]``, best backup."""
        cfg = self.config
        m, C = actions.shape[:2]
        B = len(_BACKUP_YAW)
        h = cfg.substep_s
        shape = (m, C, B)
        v = np.broadcast_to(speed[:, None, None], shape).copy()
        w = np.broadcast_to(yaw_rate[:, None, None], shape).copy()
        psi = np.zeros(shape)
        x, y = np.zeros(shape), np.zeros(shape)
        acc = np.broadcast_to(actions[:, :, None, 0], shape) * (cfg.max_accel_mps2 * h)
        yacc = np.broadcast_to(actions[:, :, None, 1], shape) * (cfg.max_yaw_accel_radps2 * h)
        b_acc = -cfg.max_accel_mps2 * h
        b_yacc = np.broadcast_to(_BACKUP_YAW[None, None, :], shape) * (cfg.max_yaw_accel_radps2 * h)
        drag_h, vmax, wmax = cfg.drag_per_m * h, cfg.max_speed_mps, cfg.max_yaw_rate_radps
        times, xs, ys = [], [], []
        for t in range(1, cfg.horizon_substeps + 1):
            first = t <= cfg.substeps
            v = v + (acc if first else b_acc) - drag_h * v * v
            v = np.minimum(np.maximum(v, 0.0), vmax)
            w = np.minimum(np.maximum(w + (yacc if first else b_yacc), -wmax), wmax)
            psi = psi + w * h
            x = x + v * np.cos(psi) * h
            y = y + v * np.sin(psi) * h
            if t % cfg.check_stride == 0 or t == cfg.horizon_substeps:
                times.append(t * h)
                xs.append(x)
                ys.append(y)
        X = np.stack(xs, axis=-1)  # [m, C, B, T]
        Y = np.stack(ys, axis=-1)
        tt = np.asarray(times)
        reach = np.where(
            moving[:, :, None], self._reach(tt[None, None, :] + age[:, :, None]), 0.0
        )  # [m, P, T]
        dx = X[:, :, :, :, None] - pts[:, None, None, None, :, 0]  # [m, C, B, T, P]
        dy = Y[:, :, :, :, None] - pts[:, None, None, None, :, 1]
        clear = np.hypot(dx, dy) - np.swapaxes(reach, 1, 2)[:, None, None, :, :]
        worst = clear.min(axis=(3, 4))  # [m, C, B]
        return worst.max(axis=2) - cfg.required_m

    def _remember(
        self,
        obs64: np.ndarray,
        actions: np.ndarray,
        speed: np.ndarray,
        yaw_rate: np.ndarray,
        heading: np.ndarray,
        pts: np.ndarray,
        moving: np.ndarray,
        st: dict[str, np.ndarray] | None,
    ) -> None:
        """Predict this step's motion under ``actions`` (exact kinematics) and keep this step's isolated returns."""
        cfg = self.config
        n = len(obs64)
        pos = st["pos"].copy() if st is not None else np.zeros((n, 2))
        a = np.where(np.isfinite(actions), actions, 0.0).astype(np.float64)
        a = np.minimum(np.maximum(a, -1.0), 1.0)
        # this step's isolated returns in the dead-reckoned world frame (current returns only)
        cur = pts[:, :N_BEAMS]
        c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
        mem = np.stack(
            [
                pos[:, None, 0] + c * cur[..., 0] - s * cur[..., 1],
                pos[:, None, 1] + s * cur[..., 0] + c * cur[..., 1],
            ],
            axis=-1,
        )
        h = cfg.substep_s
        v, w, psi = speed.copy(), yaw_rate.copy(), heading.copy()
        for _ in range(cfg.substeps):
            v = np.minimum(
                np.maximum(v + a[:, 0] * cfg.max_accel_mps2 * h - cfg.drag_per_m * h * v * v, 0.0),
                cfg.max_speed_mps,
            )
            w = np.minimum(
                np.maximum(w + a[:, 1] * cfg.max_yaw_accel_radps2 * h, -cfg.max_yaw_rate_radps),
                cfg.max_yaw_rate_radps,
            )
            psi = psi + w * h
            pos = pos + np.stack([v * np.cos(psi), v * np.sin(psi)], axis=1) * h
        self._state = {
            "pos": pos,
            "v": v,
            "w": w,
            "mem": mem,
            "mem_valid": moving[:, :N_BEAMS].copy(),
        }


__all__ = ["MODES", "ShieldConfig", "Shielded"]
