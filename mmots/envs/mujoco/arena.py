"""The batched 3-D arena: :class:`MujocoArena` (see :mod:`mmots.envs.mujoco` for what it models).

It is a :class:`~mmots.envs.batched.BatchedArena` whose two physics hooks are replaced: ``_advance`` (one
environment step of the bodies: the 2-D unicycle setpoint from the actions, then ``dt / timestep_s``
MuJoCo steps, each after one call of the cascaded controller :func:`_control` for every body of the batch)
and ``_sense`` (the lidar, cast with ``mj_multiRay``). Everything the step judges (collisions, captures,
rewards, ends) and everything reset draws (layouts, starts, evaders) is the 2-D arena's code.

The arena's state arrays (``pos``, ``heading``, ``speed``, ``yaw_rate``) hold the bodies' measured state
after each step. A body placed by the shared code (a reset, a respawn) is put into the MuJoCo model at
the next physics call: at rest, level, at the altitude, its setpoint at the placed state.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numba import njit

from mmots.envs.batched import BatchedArena
from mmots.envs.config import ArenaConfig
from mmots.envs.lidar import BEAM_COS, BEAM_SIN, SceneStack, kinematics
from mmots.envs.mujoco.config import GRAVITY, QUADROTOR, MujocoConfig, Quadrotor, require_mujoco
from mmots.envs.mujoco.model import PARKED_Z, dynamics_xml, scene_xml

#: a stream of the episode seed of its own for the wind (the episode's np_random is the 2-D arena's)
WIND_STREAM = 0x57E7D


class MujocoArena(BatchedArena):
    """``n_episodes`` episodes of ``config`` flown by quadrotors in MuJoCo (``settings``: a
    :class:`MujocoConfig`, default: no wind)."""

    def __init__(
        self,
        config: ArenaConfig | Mapping[str, Any] | None,
        n_episodes: int,
        settings: MujocoConfig | None = None,
        quadrotor: Quadrotor = QUADROTOR,
    ):
        mujoco = require_mujoco()
        super().__init__(config, n_episodes)
        self.settings = s = settings if settings is not None else MujocoConfig()
        self.quad = quadrotor
        cfg = self.config
        reach = self._fastest * cfg.dt + cfg.uav_radius
        if cfg.safe_distance < reach:
            raise ValueError(
                f"safe_distance: the mujoco backend has no contact physics, so it needs a safe_distance of at "
                f"least uav_radius + max_speed * dt = {reach:g} m (a UAV then never reaches a surface before the "
                f"collision rule ends its game), got {cfg.safe_distance:g} m"
            )
        ticks = cfg.dt / s.timestep_s
        if abs(ticks - round(ticks)) > 1e-6 or round(ticks) < 1:
            raise ValueError(
                f"timestep_s: {s.timestep_s:g} s does not divide the environment step dt = {cfg.dt:g} s"
            )
        self.n_ticks = int(round(ticks))
        self._mj = mujoco
        b = self.n * self.m
        self.model = mujoco.MjModel.from_xml_string(dynamics_xml(b, quadrotor, s.timestep_s, s.altitude_m))
        self.data = mujoco.MjData(self.model)
        self._qpos = self.data.qpos.reshape(b, 7)
        self._qvel = self.data.qvel.reshape(b, 6)
        #: the four rotor thrusts (N) of every body at the last controller period
        self.rotor_thrust = np.zeros((b, 4))
        self._xfrc = self.data.xfrc_applied[1:]
        # the setpoint (the 2-D unicycle the actions drive) and the controller's state, per body
        self.ref_pos = np.zeros((self.n, self.m, 2))
        self.ref_speed = np.zeros((self.n, self.m))
        self.ref_yaw_rate = np.zeros((self.n, self.m))
        self.ref_heading = np.zeros((self.n, self.m))
        self._integ = np.zeros((b, 3))
        self._rotor = np.full((b, 4), quadrotor.hover_rotor_speed)
        self.altitude = np.full((self.n, self.m), s.altitude_m)
        #: the horizontal wind (m/s) each episode's UAVs fly in, and its gust part
        self.wind = np.zeros((self.n, 2))
        self._wind_mean = np.zeros((self.n, 2))
        self._wind_rngs: list[np.random.Generator] = [np.random.default_rng([0, WIND_STREAM])] * self.n
        self._known_pos = np.full((self.n, self.m, 2), np.nan)
        self._known_alive = np.zeros((self.n, self.m), dtype=bool)
        self._fresh = np.zeros(self.n, dtype=bool)
        self._scenes: dict[str, tuple[Any, Any]] = {}
        self._scene_of: list[tuple[Any, Any] | None] = [None] * self.n
        self._params = _controller_params(s, quadrotor, cfg)
        self._beam_rows = np.arange(b).reshape(self.n, self.m)

    # -- reset ---------------------------------------------------------------------------------------
    def reset(self, e: int, seed: int | None = None, options: Mapping[str, Any] | None = None) -> None:
        """As :meth:`BatchedArena.reset`; also draws the episode's wind from its seed (its own stream)."""
        self._fresh[e] = True
        super().reset(e, seed, options)
        s = self.settings
        rng = self._wind_rngs[e] = np.random.default_rng([int(self.rng_seeds[e] or 0), WIND_STREAM])
        theta = rng.uniform(0.0, 2.0 * math.pi)
        self._wind_mean[e] = s.wind_speed * np.array([math.cos(theta), math.sin(theta)])
        self.wind[e] = self._wind_mean[e] + s.wind_gust * rng.standard_normal(2)

    def _sync(self, es: np.ndarray) -> None:
        """Put into MuJoCo every body of episodes ``es`` the shared code placed since the last physics call."""
        alive = self.alive[es]
        moved = (self._known_pos[es] != self.pos[es]).any(axis=2) | ~self._known_alive[es]
        moved = alive & (moved | self._fresh[es][:, None])
        self._known_alive[es] &= alive
        for k, i in zip(*np.nonzero(moved)):
            self._place(int(es[k]), int(i))
        for e in es[self._fresh[es]].tolist():
            if self._fresh[e]:
                self._fresh[e] = False
                key = json.dumps([dict(o) for o in self.obstacles[e]], sort_keys=True)
                if key not in self._scenes:
                    cfg = self.config
                    xml = scene_xml(
                        self.obstacles[e],
                        cfg.half_width,
                        cfg.half_height,
                        self.settings.obstacle_height_m,
                        self.m,
                        cfg.uav_radius,
                    )
                    model = self._mj.MjModel.from_xml_string(xml)
                    self._scenes[key] = (model, self._mj.MjData(model))
                self._scene_of[e] = self._scenes[key]

    def _place(self, e: int, i: int) -> None:
        """Body ``i`` of episode ``e`` at rest, level, at the altitude, where the arena's state has it."""
        b = e * self.m + i
        x, y = self.pos[e, i]
        psi = float(self.heading[e, i])
        self._qpos[b] = (x, y, self.settings.altitude_m, math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2))
        self._qvel[b] = 0.0
        self._integ[b] = 0.0
        self._rotor[b] = self.quad.hover_rotor_speed
        self.altitude[e, i] = self.settings.altitude_m
        self.ref_pos[e, i] = (x, y)
        self.ref_speed[e, i] = self.ref_yaw_rate[e, i] = 0.0
        self.ref_heading[e, i] = psi
        self.speed[e, i] = self.yaw_rate[e, i] = 0.0
        self._known_pos[e, i] = self.pos[e, i]
        self._known_alive[e, i] = True

    # -- physics -------------------------------------------------------------------------------------
    def _advance(self, es: np.ndarray, act: np.ndarray, stack: SceneStack, sids: np.ndarray) -> None:
        self._sync(es)
        cfg, s = self.config, self.settings
        n, m = self.n, self.m
        h = cfg.dt / cfg.substeps
        # the setpoint: the 2-D arena's unicycle model driven by the actions (bodies not flown hold still)
        flown = np.zeros((n, m), dtype=bool)
        flown[es] = self.alive[es]
        acc = np.zeros((n, m))
        yacc = np.zeros((n, m))
        acc[es] = np.where(flown[es], act[:, :, 0].astype(np.float64) * (cfg.max_accel * h), 0.0)
        yacc[es] = np.where(flown[es], act[:, :, 1].astype(np.float64) * (cfg.max_yaw_accel * h), 0.0)
        v0 = np.where(flown, self.ref_speed, 0.0).reshape(-1)
        w0 = np.where(flown, self.ref_yaw_rate, 0.0).reshape(-1)
        psi0 = self.ref_heading.reshape(-1).copy()
        vmax = np.broadcast_to(np.asarray(self.max_speeds, dtype=np.float64), (n, m)).reshape(-1).copy()
        sub = kinematics(
            v0.copy(),
            w0.copy(),
            psi0.copy(),
            acc.reshape(-1),
            yacc.reshape(-1),
            vmax,
            cfg.max_yaw_rate,
            cfg.drag_coefficient * h,
            h,
            cfg.substeps,
            0,
        )
        vx, vy, vs, ws, ps = sub
        p0 = self.ref_pos.reshape(-1, 2).copy()
        alt = self.altitude.reshape(-1)
        wind = np.repeat(self.wind, m, axis=0)
        mj, model, data = self._mj, self.model, self.data
        for t in range(self.n_ticks):
            _control(
                self._qpos,
                self._qvel,
                self.rotor_thrust,
                self._xfrc,
                self._integ,
                self._rotor,
                vx,
                vy,
                vs,
                ws,
                ps,
                v0,
                psi0,
                p0,
                alt,
                wind,
                t * s.timestep_s,
                h,
                self._params,
            )
            mj.mj_step(model, data)
        # the setpoint's state at the end of the step, and the bodies' measured state
        self.ref_speed.reshape(-1)[:] = vs[-1]
        self.ref_yaw_rate.reshape(-1)[:] = ws[-1]
        self.ref_heading.reshape(-1)[:] = ps[-1]
        self.ref_pos.reshape(-1, 2)[:] = p0 + h * np.stack([vx.sum(axis=0), vy.sum(axis=0)], axis=1)
        _measure(self._qpos, self._qvel, flown.reshape(-1), self.pos, self.heading, self.speed, self.yaw_rate)
        if not np.isfinite(self._qpos).all():
            raise RuntimeError("mujoco: a body's state is not finite (the controller diverged)")
        self._known_pos[flown] = self.pos[flown]
        self._advance_wind(es)

    def _advance_wind(self, es: np.ndarray) -> None:
        s = self.settings
        if s.wind_gust == 0.0:
            return
        a = math.exp(-self.config.dt / s.wind_tau_s)
        b = s.wind_gust * math.sqrt(1.0 - a * a)
        for e in es.tolist():
            gust = self.wind[e] - self._wind_mean[e]
            self.wind[e] = self._wind_mean[e] + a * gust + b * self._wind_rngs[e].standard_normal(2)

    @property
    def body_state(self) -> tuple[np.ndarray, np.ndarray]:
        """``(qpos [N, M, 7], qvel [N, M, 6])`` of every body (position m, quaternion w x y z; velocity m/s
        in the world frame, angular velocity rad/s in the body frame): a copy."""
        return self._qpos.reshape(self.n, self.m, 7).copy(), self._qvel.reshape(self.n, self.m, 6).copy()

    # -- lidar ---------------------------------------------------------------------------------------
    def _sense(self, es: np.ndarray, rows: np.ndarray, mat: np.ndarray) -> None:
        self._sync(es)
        mj, cfg = self._mj, self.config
        rng = cfg.lidar_range
        nb = BEAM_COS.shape[0]
        level = self.settings.lidar_mount == "level"
        qpos = self._qpos
        geomid = np.zeros(nb, dtype=np.int32)
        # every observed body's beam directions at once, then one mj_multiRay per body
        obs_k, obs_i = np.nonzero(rows)
        bodies = es[obs_k] * self.m + obs_i
        vecs = _beam_directions(qpos[bodies, 3:7], level)
        origins = qpos[bodies, :3].copy()
        parked = np.zeros((self.m, 3))
        parked[:, 2] = PARKED_Z - 10.0 * np.arange(self.m)
        dist = np.full((len(bodies), nb), rng)
        cast = self.alive[es[obs_k], obs_i]
        alive_l, rows_l = self.alive.tolist(), rows.tolist()
        r = 0
        for k, e in enumerate(es.tolist()):
            scene = self._scene_of[e]
            assert scene is not None
            model, data = scene
            base = e * self.m
            data.mocap_pos[:] = np.where(self.alive[e][:, None], qpos[base : base + self.m, :3], parked)
            mj.mj_kinematics(model, data)
            for i in range(self.m):
                if not rows_l[k][i]:
                    continue
                if alive_l[e][i]:
                    mj.mj_multiRay(
                        model, data, origins[r], vecs[r], None, 1, i + 1, geomid, dist[r], None, nb, rng
                    )
                r += 1
        dist = np.where((dist < 0.0) | (dist > rng), rng, dist)
        mat[cast, :nb] = dist[cast]
        mat[cast, 25] = dist[cast].min(axis=1)


def _controller_params(s: MujocoConfig, q: Quadrotor, cfg: ArenaConfig) -> np.ndarray:
    """The controller's constants as one float64 array (the layout :func:`_control` reads)."""
    kp_pos = s.kp_position if s.tracking == "trajectory" else 0.0
    return np.array(
        [
            s.timestep_s,  # 0
            kp_pos,
            s.kp_velocity,
            s.ki_velocity,
            s.kp_altitude,
            s.kp_climb,  # 5
            s.ki_climb,
            s.kp_attitude,
            s.kp_rate,
            math.tan(s.max_tilt_rad),
            q.mass_kg,  # 10
            q.inertia_kg_m2[0],
            q.inertia_kg_m2[1],
            q.inertia_kg_m2[2],
            q.arm_m,
            q.motor_constant,  # 15
            q.moment_constant,
            q.max_rotor_speed,
            q.time_constant_up_s,
            q.time_constant_down_s,
            q.rotor_drag_coefficient,  # 20
            cfg.drag_coefficient,
            GRAVITY,
        ]
    )


@njit(cache=True)
def _control(
    qpos, qvel, ctrl, xfrc, integ, rotor, vx, vy, vs, ws, ps, v0, psi0, p0, alt, wind, tau, h, prm
):  # pragma: no cover
    """One controller period for every body: the setpoint at ``tau`` s into the step (from the per-substep
    unicycle states ``vx, vy, vs, ws, ps [n_sub, B]`` and the step's start ``v0, psi0 [B]``, ``p0 [B, 2]``),
    the cascade position -> velocity -> thrust vector -> attitude -> body rates -> torques -> rotor thrusts,
    the rotors' lag (``rotor [B, 4]``, rad/s), and the drag of the air-relative velocity (``wind [B, 2]``).
    Writes ``ctrl [B, 4]`` (the rotor thrusts, N) and ``xfrc [B, 6]`` (the world-frame wrench on the centre
    of mass: the rotors' thrust and moments, and the drag)."""
    dt, kp_p, kp_v, ki_v, kp_z, kp_vz, ki_vz, kp_att, kp_rate, tan_tilt = (
        prm[0],
        prm[1],
        prm[2],
        prm[3],
        prm[4],
        prm[5],
        prm[6],
        prm[7],
        prm[8],
        prm[9],
    )
    mass, jx, jy, jz, arm, kf, km, wmax, tup, tdown = (
        prm[10],
        prm[11],
        prm[12],
        prm[13],
        prm[14],
        prm[15],
        prm[16],
        prm[17],
        prm[18],
        prm[19],
    )
    crd, kdrag, g = prm[20], prm[21], prm[22]
    n_sub = vx.shape[0]
    j = int(math.floor(tau / h + 1e-9))
    if j > n_sub - 1:
        j = n_sub - 1
    frac = tau - j * h
    tmax = kf * wmax * wmax
    a_up = 1.0 - math.exp(-dt / tup)
    a_down = 1.0 - math.exp(-dt / tdown)
    for b in range(qpos.shape[0]):
        # setpoint: 2-D positions exactly (velocity constant over a substep), velocity and yaw interpolated
        px, py = p0[b, 0], p0[b, 1]
        for i in range(j):
            px += vx[i, b] * h
            py += vy[i, b] * h
        px += vx[j, b] * frac
        py += vy[j, b] * frac
        v_prev = v0[b] if j == 0 else vs[j - 1, b]
        psi_prev = psi0[b] if j == 0 else ps[j - 1, b]
        v_now, w_now, psi_now = vs[j, b], ws[j, b], ps[j, b]
        c, s = math.cos(psi_now), math.sin(psi_now)
        a_long = (v_now - v_prev) / h
        v_ref = v_prev + a_long * frac
        rvx, rvy = v_ref * c, v_ref * s
        rax = a_long * c - v_ref * w_now * s
        ray = a_long * s + v_ref * w_now * c
        psi_ref = psi_prev + w_now * frac
        # measured state
        x, y, z = qpos[b, 0], qpos[b, 1], qpos[b, 2]
        qw, qx, qy, qz = qpos[b, 3], qpos[b, 4], qpos[b, 5], qpos[b, 6]
        r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
        r01 = 2.0 * (qx * qy - qw * qz)
        r02 = 2.0 * (qx * qz + qw * qy)
        r10 = 2.0 * (qx * qy + qw * qz)
        r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
        r12 = 2.0 * (qy * qz - qw * qx)
        r20 = 2.0 * (qx * qz - qw * qy)
        r21 = 2.0 * (qy * qz + qw * qx)
        r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
        ux, uy, uz = qvel[b, 0], qvel[b, 1], qvel[b, 2]
        ox, oy, oz = qvel[b, 3], qvel[b, 4], qvel[b, 5]
        # drag of the air-relative velocity: airframe (quadratic) and rotors (linear, in the rotor plane)
        ax_, ay_, az_ = ux - wind[b, 0], uy - wind[b, 1], uz
        speed_air = math.sqrt(ax_ * ax_ + ay_ * ay_ + az_ * az_)
        along = ax_ * r02 + ay_ * r12 + az_ * r22
        px_, py_, pz_ = ax_ - along * r02, ay_ - along * r12, az_ - along * r22
        spin = rotor[b, 0] + rotor[b, 1] + rotor[b, 2] + rotor[b, 3]
        fx = -mass * kdrag * speed_air * ax_ - crd * spin * px_
        fy = -mass * kdrag * speed_air * ay_ - crd * spin * py_
        fz = -mass * kdrag * speed_air * az_ - crd * spin * pz_
        # position and velocity loops (horizontal), altitude and climb-rate loops
        ex, ey = px - x, py - y
        e_norm = math.sqrt(ex * ex + ey * ey)
        if e_norm > 5.0:
            ex, ey = ex * 5.0 / e_norm, ey * 5.0 / e_norm
        evx = rvx + kp_p * ex - ux
        evy = rvy + kp_p * ey - uy
        vz_cmd = kp_z * (alt[b] - z)
        vz_cmd = -3.0 if vz_cmd < -3.0 else (3.0 if vz_cmd > 3.0 else vz_cmd)
        evz = vz_cmd - uz
        for k, ev in ((0, evx), (1, evy), (2, evz)):
            v = integ[b, k] + ev * dt
            lim = 3.0 / ki_v if k < 2 and ki_v > 0.0 else (3.0 / ki_vz if k == 2 and ki_vz > 0.0 else 0.0)
            integ[b, k] = -lim if v < -lim else (lim if v > lim else v)
        # the thrust must give the wanted acceleration and hold off the drag (known, in still air)
        cax = rax + kp_v * evx + ki_v * integ[b, 0] - fx / mass
        cay = ray + kp_v * evy + ki_v * integ[b, 1] - fy / mass
        caz = kp_vz * evz + ki_vz * integ[b, 2] - fz / mass + g
        if caz < 0.3 * g:
            caz = 0.3 * g
        lat = math.sqrt(cax * cax + cay * cay)
        if lat > caz * tan_tilt:
            cax, cay = cax * caz * tan_tilt / lat, cay * caz * tan_tilt / lat
        fnorm = math.sqrt(cax * cax + cay * cay + caz * caz)
        b3x, b3y, b3z = cax / fnorm, cay / fnorm, caz / fnorm
        # desired attitude: body z along the thrust, body x towards the setpoint's heading
        cx_, cy_ = math.cos(psi_ref), math.sin(psi_ref)
        b2x, b2y, b2z = b3y * 0.0 - b3z * cy_, b3z * cx_ - b3x * 0.0, b3x * cy_ - b3y * cx_
        n2 = math.sqrt(b2x * b2x + b2y * b2y + b2z * b2z)
        b2x, b2y, b2z = b2x / n2, b2y / n2, b2z / n2
        b1x, b1y, b1z = b2y * b3z - b2z * b3y, b2z * b3x - b2x * b3z, b2x * b3y - b2y * b3x
        thrust = mass * (cax * r02 + cay * r12 + caz * r22)
        if thrust < 0.0:
            thrust = 0.0
        # attitude error e_R = vee(Rd^T R - R^T Rd) / 2 (Lee, Leok, McClamroch 2010)
        m00 = b1x * r00 + b1y * r10 + b1z * r20
        m01 = b1x * r01 + b1y * r11 + b1z * r21
        m02 = b1x * r02 + b1y * r12 + b1z * r22
        m10 = b2x * r00 + b2y * r10 + b2z * r20
        m11 = b2x * r01 + b2y * r11 + b2z * r21
        m12 = b2x * r02 + b2y * r12 + b2z * r22
        m20 = b3x * r00 + b3y * r10 + b3z * r20
        m21 = b3x * r01 + b3y * r11 + b3z * r21
        # Rd^T R = M; e = vee(M - M^T) / 2
        erx = 0.5 * (m21 - m12)
        ery = 0.5 * (m02 - m20)
        erz = 0.5 * (m10 - m01)
        _ = m00 + m11
        # body-rate setpoint: attitude P plus the setpoint's yaw rate in the body frame
        wrx = -kp_att * erx + r20 * w_now
        wry = -kp_att * ery + r21 * w_now
        wrz = -kp_att * erz + r22 * w_now
        tx = jx * kp_rate * (wrx - ox) + (jz - jy) * oy * oz
        ty = jy * kp_rate * (wry - oy) + (jx - jz) * ox * oz
        tz = jz * kp_rate * (wrz - oz) + (jy - jx) * ox * oy
        # mixer ("+" frame; yaw gets what is left once thrust, roll and pitch are served)
        q4 = thrust / 4.0
        base0 = q4 - ty / (2.0 * arm)
        base1 = q4 + tx / (2.0 * arm)
        base2 = q4 + ty / (2.0 * arm)
        base3 = q4 - tx / (2.0 * arm)
        yw = tz / (4.0 * km)
        lam = 1.0
        for base, sgn in ((base0, -1.0), (base1, 1.0), (base2, -1.0), (base3, 1.0)):
            d = sgn * yw
            if d > 0.0 and base + d > tmax:
                room = (tmax - base) / d
                lam = min(lam, max(room, 0.0))
            elif d < 0.0 and base + d < 0.0:
                room = base / -d
                lam = min(lam, max(room, 0.0))
        cmd = (base0 - lam * yw, base1 + lam * yw, base2 - lam * yw, base3 + lam * yw)
        for k in range(4):
            tk = cmd[k]
            tk = 0.0 if tk < 0.0 else (tmax if tk > tmax else tk)
            w_cmd = math.sqrt(tk / kf)
            w_now_k = rotor[b, k]
            w_now_k += (w_cmd - w_now_k) * (a_up if w_cmd > w_now_k else a_down)
            rotor[b, k] = w_now_k
            ctrl[b, k] = kf * w_now_k * w_now_k
        t0, t1, t2, t3 = ctrl[b, 0], ctrl[b, 1], ctrl[b, 2], ctrl[b, 3]
        total = t0 + t1 + t2 + t3
        mx, my, mz = arm * (t1 - t3), arm * (t2 - t0), km * (-t0 + t1 - t2 + t3)
        xfrc[b, 0] = fx + r02 * total
        xfrc[b, 1] = fy + r12 * total
        xfrc[b, 2] = fz + r22 * total
        xfrc[b, 3] = r00 * mx + r01 * my + r02 * mz
        xfrc[b, 4] = r10 * mx + r11 * my + r12 * mz
        xfrc[b, 5] = r20 * mx + r21 * my + r22 * mz


@njit(cache=True)
def _measure(qpos, qvel, flown, pos, heading, speed, yaw_rate):  # pragma: no cover
    """The arena's 2-D state of the ``flown [B]`` bodies: position, yaw, horizontal speed, world yaw rate."""
    m = pos.shape[1]
    for b in range(qpos.shape[0]):
        if not flown[b]:
            continue
        e, i = b // m, b % m
        qw, qx, qy, qz = qpos[b, 3], qpos[b, 4], qpos[b, 5], qpos[b, 6]
        pos[e, i, 0], pos[e, i, 1] = qpos[b, 0], qpos[b, 1]
        heading[e, i] = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        speed[e, i] = math.sqrt(qvel[b, 0] * qvel[b, 0] + qvel[b, 1] * qvel[b, 1])
        r20 = 2.0 * (qx * qz - qw * qy)
        r21 = 2.0 * (qy * qz + qw * qx)
        r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
        yaw_rate[e, i] = r20 * qvel[b, 3] + r21 * qvel[b, 4] + r22 * qvel[b, 5]


def _beam_directions(quat: np.ndarray, level: bool) -> np.ndarray:
    """Unit directions ``[R, 24 * 3]`` of the beams of bodies with orientations ``quat [R, 4]`` (w, x, y, z):
    beam k at yaw + k * 15 deg in the horizontal plane (``level``), or in the body's x-y plane."""
    qw, qx, qy, qz = (np.ascontiguousarray(quat[:, j]) for j in range(4))
    if level:
        yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        d = np.stack(
            [c * BEAM_COS - s * BEAM_SIN, s * BEAM_COS + c * BEAM_SIN, np.zeros_like(c * BEAM_COS)], axis=2
        )
        return np.ascontiguousarray(d.reshape(len(quat), -1))
    rot = np.stack(
        [
            np.stack([1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)], axis=1),
            np.stack([2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)], axis=1),
            np.stack([2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)], axis=1),
        ],
        axis=1,
    )  # [R, 3, 3]
    local = np.stack([BEAM_COS, BEAM_SIN, np.zeros_like(BEAM_COS)], axis=1)  # [24, 3]
    return np.ascontiguousarray(np.einsum("rij,bj->rbi", rot, local).reshape(len(quat), -1))
