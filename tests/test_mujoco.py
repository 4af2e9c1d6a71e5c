"""Specifications of the 3-D backend (mmots.envs.mujoco): it flies the 2-D arena's game with quadrotors.

Stated tolerances, with wind off and the default controller (which tracks the 2-D motion closely):
- lidar: the beams cast with MuJoCo equal the 2-D lidar at the same pose within 1e-4 m where the body sits
  exactly at the altitude (a reset) and within 5e-3 m in flight (a body a few cm off the altitude sees
  another UAV's sphere a little nearer than its 2-D circle);
- kinematics: fed the same actions as the 2-D arena, the bodies stay within 0.15 m (median over steps;
  0.6 m at worst) of the 2-D positions, within 0.05 rad (median; 0.3 rad at worst) of its headings, and
  within 0.1 m of the altitude.
"""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip(
    "mujoco", reason="the mujoco extra is not installed (pip install 'mmots[mujoco]')"
)

from mmots.envs.batched import BatchedArena  # noqa: E402
from mmots.envs.config import ArenaConfig  # noqa: E402
from mmots.envs.lidar import lidar_rows  # noqa: E402
from mmots.envs.mujoco import MujocoConfig  # noqa: E402
from mmots.envs.mujoco.arena import MujocoArena  # noqa: E402
from mmots.eval.protocol import EpisodeSpec, Protocol  # noqa: E402
from mmots.registry import load_policy  # noqa: E402
from mmots.rollout import _Infos, run_episodes  # noqa: E402


def _cell(
    n_pursuers: int = 3, episodes: int = 2, max_steps: int = 60
) -> tuple[ArenaConfig, list[EpisodeSpec]]:
    p = Protocol(episodes=episodes, max_steps=max_steps)
    return p.arena_config(8.0, n_pursuers), p.episode_specs(n_pursuers)


def _lidar_2d_at(arena: MujocoArena) -> np.ndarray:
    """The 2-D lidar ``[N, M, 24]`` at the 3-D bodies' horizontal poses."""
    cfg, m = arena.config, arena.m
    rows = []
    for e in range(arena.n):
        world = arena.worlds[e]
        assert world is not None
        rows.append(
            lidar_rows(
                world.stack,
                arena.pos[e : e + 1],
                arena.heading[e : e + 1],
                arena.alive[e : e + 1],
                np.zeros(m, dtype=np.int64),
                np.arange(m),
                cfg.lidar_range,
                cfg.uav_radius,
            )
        )
    return np.stack(rows)


def test_lidar_at_reset_equals_the_2d_lidar() -> None:
    cfg, specs = _cell()
    a2, a3 = BatchedArena(cfg, len(specs)), MujocoArena(cfg, len(specs))
    for e, s in enumerate(specs):
        a2.reset(e, seed=s.seed, options=s.options)
        a3.reset(e, seed=s.seed, options=s.options)
    np.testing.assert_array_equal(a3.pos, a2.pos)
    assert np.abs(a3.last_obs[..., :24] - a2.last_obs[..., :24]).max() < 1e-4
    assert (a3.last_obs[..., :24] < cfg.lidar_range).any()  # something is in reach (the test sees a wall)
    np.testing.assert_array_equal(a3.last_obs[..., 24:], a2.last_obs[..., 24:])


def test_polygons_and_circles_are_seen_where_the_2d_lidar_sees_them() -> None:
    cfg, _ = _cell(n_pursuers=1, episodes=1)
    obstacles = [
        {"type": "circle", "center": [20.0, 0.0], "radius": 5.0},
        {
            "type": "polygon",
            "vertices": [[-30.0, -10.0], [-20.0, -10.0], [-15.0, 0.0], [-20.0, 10.0], [-30.0, 10.0]],
        },
    ]
    start = {"pursuer_0": [0.0, 0.0, 0.3], "evader_0": [0.0, 100.0, 0.0]}
    a2, a3 = BatchedArena(cfg, 1), MujocoArena(cfg, 1)
    for a in (a2, a3):
        a.reset(0, seed=1, options={"start": start, "obstacles": obstacles})
    d2, d3 = a2.last_obs[0, 0, :24], a3.last_obs[0, 0, :24]
    assert (d2 < 40.0).sum() >= 4  # beams on both obstacles
    assert np.abs(d3 - d2).max() < 1e-4


def _fly_side_by_side(settings: MujocoConfig, steps: int) -> dict[str, list[float]]:
    """Scripted pursuers and the avoid evader flown on the 2-D arena; the 3-D arena gets the same actions."""
    cfg, specs = _cell()
    e_n = len(specs)
    a2, a3 = BatchedArena(cfg, e_n), MujocoArena(cfg, e_n, settings)
    for e, s in enumerate(specs):
        a2.reset(e, seed=s.seed, options=s.options)
        a3.reset(e, seed=s.seed, options=s.options)
    names, n_p, m = cfg.agents, cfg.n_pursuers, a2.m
    pol, ev = load_policy("scripted"), load_policy("avoid")
    pol.reset([a for _ in range(e_n) for a in names[:n_p]], np.random.default_rng(0))
    ev.reset([a for _ in range(e_n) for a in names[n_p:]], np.random.default_rng(0))
    out: dict[str, list[float]] = {"pos": [], "heading": [], "lidar": [], "altitude": []}
    for _ in range(steps):
        if not (a2.live.all() and a3.live.all()):
            break
        obs = a2.last_obs
        p_slots = [(e, i) for e in range(e_n) for i in range(n_p)]
        e_slots = [(e, i) for e in range(e_n) for i in range(n_p, m)]
        pa = np.asarray(pol.act(obs[:, :n_p].reshape(-1, 28), _Infos(a2, p_slots))).reshape(e_n, n_p, 2)
        ea = np.asarray(ev.act(obs[:, n_p:].reshape(-1, 28), _Infos(a2, e_slots))).reshape(e_n, m - n_p, 2)
        act = np.clip(np.concatenate([pa, ea], axis=1), -1, 1).astype(np.float32)
        a2.step(act, np.ones((e_n, m), dtype=bool))
        a3.step(act, np.ones((e_n, m), dtype=bool))
        out["pos"].append(float(np.linalg.norm(a2.pos - a3.pos, axis=2).max()))
        dpsi = (a2.heading - a3.heading + np.pi) % (2 * np.pi) - np.pi
        out["heading"].append(float(np.abs(dpsi).max()))
        out["lidar"].append(float(np.abs(_lidar_2d_at(a3) - a3.last_obs[..., :24]).max()))
        out["altitude"].append(float(np.abs(a3.body_state[0][..., 2] - settings.altitude_m).max()))
    assert len(out["pos"]) >= 20, "the episodes ended before the comparison could see the UAVs fly"
    return out


def test_kinematics_and_lidar_track_the_2d_arena_without_wind() -> None:
    err = _fly_side_by_side(MujocoConfig(), steps=30)
    assert np.median(err["pos"]) < 0.15 and max(err["pos"]) < 0.6, err["pos"]
    assert np.median(err["heading"]) < 0.05 and max(err["heading"]) < 0.3, err["heading"]
    assert max(err["lidar"]) < 5e-3, err["lidar"]
    assert max(err["altitude"]) < 0.1, err["altitude"]


def test_wind_pushes_the_bodies_off_the_2d_motion_without_losing_them() -> None:
    err = _fly_side_by_side(MujocoConfig(wind_speed=6.0, wind_gust=2.0), steps=30)
    calm = _fly_side_by_side(MujocoConfig(), steps=30)
    assert np.median(err["pos"]) > np.median(calm["pos"])
    assert max(err["altitude"]) < 1.0  # still holding its altitude


def test_wind_is_seeded() -> None:
    cfg, specs = _cell(n_pursuers=2, episodes=1)
    settings = MujocoConfig(wind_speed=4.0, wind_gust=1.5)

    def fly(seed: int) -> np.ndarray:
        arena = MujocoArena(cfg, 1, settings)
        arena.reset(0, seed=seed, options=specs[0].options)
        act = np.zeros((1, arena.m, 2), dtype=np.float32)
        act[..., 0] = 0.5
        track = []
        for _ in range(6):
            arena.step(act, np.ones((1, arena.m), dtype=bool))
            track.append(np.concatenate([arena.pos.ravel(), arena.wind.ravel()]))
        return np.array(track)

    np.testing.assert_array_equal(fly(specs[0].seed), fly(specs[0].seed))
    assert not np.array_equal(fly(specs[0].seed), fly(specs[0].seed + 1))


def test_run_episodes_flies_any_policy_on_the_mujoco_backend_reproducibly() -> None:
    cfg, specs = _cell(n_pursuers=2, episodes=2, max_steps=15)
    kw = {"options": [s.options for s in specs], "backend": "mujoco"}
    first = run_episodes(cfg, load_policy("scripted"), [s.seed for s in specs], **kw)
    again = run_episodes(cfg, load_policy("scripted"), [s.seed for s in specs], **kw)
    for a, b in zip(first, again):
        assert a.outcome in ("captured", "timeout", "pursuers_crashed", "evader_crashed")
        assert a.observations["pursuer_0"].shape == (a.length, 28)
        for agent in a.agent_ids:
            np.testing.assert_array_equal(a.positions[agent], b.positions[agent])
            assert np.isfinite(a.observations[agent]).all()


def test_a_safe_distance_without_room_for_the_missing_contacts_is_refused() -> None:
    cfg, _ = _cell()
    with pytest.raises(ValueError, match=r"^safe_distance: the mujoco backend has no contact physics"):
        MujocoArena(cfg.replace(safe_distance=2.0), 1)


def test_a_body_mounted_lidar_reads_the_level_scan_while_the_body_is_level() -> None:
    cfg, specs = _cell()
    level, body = MujocoArena(cfg, 1), MujocoArena(cfg, 1, MujocoConfig(lidar_mount="body"))
    for a in (level, body):
        a.reset(0, seed=specs[0].seed, options=specs[0].options)
    np.testing.assert_allclose(body.last_obs, level.last_obs, atol=1e-6)


def test_velocity_tracking_drifts_from_the_2d_path_more_than_trajectory_tracking() -> None:
    drift = _fly_side_by_side(MujocoConfig(tracking="velocity"), steps=30)
    held = _fly_side_by_side(MujocoConfig(), steps=30)
    assert np.median(drift["pos"]) > np.median(held["pos"])


def test_pursuers_info_holds_the_other_living_pursuers_3d_states() -> None:
    cfg, specs = _cell(n_pursuers=3, episodes=1)
    arena = MujocoArena(cfg, 1)
    arena.reset(0, seed=specs[0].seed, options=specs[0].options)
    for _ in range(5):
        arena.step(np.tile([[1.0, 0.3]], (arena.n, arena.m, 1)))
    infos = arena.infos(0, range(arena.m))
    mates = infos["pursuer_1"]["teammates"]
    assert mates.dtype == np.float64 and mates.shape == (2, 4)
    state = np.column_stack([arena.pos[0], arena.heading[0], arena.speed[0]])  # the bodies' measured states
    np.testing.assert_allclose(mates, state[[0, 2]])
    radar = _Infos(arena, [(0, 1)]).radar_states()
    np.testing.assert_allclose(radar["team"][0][radar["known"][0]], mates)
    assert "teammates" not in infos["evader_0"]


def test_the_radar_filtered_default_flight_flies_on_the_mujoco_backend() -> None:
    cfg, specs = _cell(n_pursuers=2, episodes=1, max_steps=5)
    (rec,) = run_episodes(
        cfg, load_policy("default"), [specs[0].seed], options=[specs[0].options], backend="mujoco"
    )
    assert rec.length >= 1 and np.isfinite(rec.positions["pursuer_0"]).all()
