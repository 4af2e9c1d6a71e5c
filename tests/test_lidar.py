"""The vectorised lidar and clearance against pymunk segment queries and hand-computed distances."""

import math

import numpy as np
import pymunk
import pytest

from mmots.envs import pursuit_evasion_v0
from mmots.envs.lidar import BEAM_ANGLES, StaticScene, lidar, static_clearance


def pymunk_lidar(env, row):
    """Reference: one pymunk ``segment_query_first`` per beam, excluding the UAV's own shape."""
    w = env.world
    p, psi, rng = w.pos[row], w.heading[row], env.config.lidar_range
    out = []
    for ang in BEAM_ANGLES:
        end = (p[0] + rng * math.cos(psi + ang), p[1] + rng * math.sin(psi + ang))
        hit = w.space.segment_query_first(tuple(p), end, 0.0, pymunk.ShapeFilter(group=row + 1))
        out.append(rng if hit is None else hit.alpha * rng)
    return np.array(out)


@pytest.mark.parametrize("obstacles", ["default", "random"])
def test_lidar_equals_pymunk_segment_queries_within_a_micrometre(obstacles):
    env = pursuit_evasion_v0.parallel_env(n_pursuers=4, mode="game", obstacles=obstacles, max_steps=400)
    rng = np.random.default_rng(1)
    checked = 0
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        for _ in range(60):
            if not env.agents:
                break
            for a in env.agents:
                row = env.possible_agents.index(a)
                ref = pymunk_lidar(env, row)
                np.testing.assert_allclose(obs[a][:24], ref.astype(np.float32), atol=1e-4)  # float32 obs
                ours = env.world.lidar(np.array([row]))[0]
                np.testing.assert_allclose(ours, ref, atol=1e-6, rtol=0)
                checked += int(np.sum(ref < env.config.lidar_range))
            obs, *_ = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents if a.startswith("pursuer")})
    assert checked > 50  # the scenes really had beams that hit something


def test_lidar_hand_computed_wall_circle_and_polygon():
    scene = StaticScene.build(
        [
            {"type": "circle", "center": [20.0, 0.0], "radius": 5.0},
            {"type": "polygon", "vertices": [[-30.0, -5.0], [-20.0, -5.0], [-20.0, 5.0], [-30.0, 5.0]]},
        ],
        half_width=100.0,
        half_height=40.0,
    )
    d = lidar(scene, np.array([[0.0, 0.0]]), np.array([0.0]), 50.0)[0]
    assert d[0] == pytest.approx(15.0)  # straight ahead: circle surface at x = 15
    assert d[6] == pytest.approx(40.0)  # +90 deg: the top wall at y = 40
    assert d[12] == pytest.approx(20.0)  # 180 deg: the box face at x = -20
    assert d[18] == pytest.approx(40.0)  # -90 deg: the bottom wall
    # 45 deg: the ray meets the top wall at 40 * sqrt(2) = 56.6 m, beyond the 50 m range
    assert d[3] == pytest.approx(50.0)


def test_lidar_heading_rotates_the_beams_counter_clockwise():
    scene = StaticScene.build([{"type": "circle", "center": [0.0, 20.0], "radius": 5.0}], 100.0, 100.0)
    facing_east = lidar(scene, np.array([[0.0, 0.0]]), np.array([0.0]), 50.0)[0]
    facing_north = lidar(scene, np.array([[0.0, 0.0]]), np.array([math.pi / 2]), 50.0)[0]
    assert facing_east[6] == pytest.approx(15.0)  # beam 6 = +90 deg sees the circle to the north
    assert facing_north[0] == pytest.approx(15.0)  # straight ahead when facing it


def test_lidar_sees_other_uavs_but_not_itself():
    scene = StaticScene.build([], 100.0, 100.0)
    pos = np.array([[0.0, 0.0], [10.0, 0.0]])
    d = lidar(scene, pos, np.zeros(2), 50.0, uav_positions=pos, uav_radius=0.5, self_index=np.array([0, 1]))
    assert d[0, 0] == pytest.approx(9.5)  # UAV 1's body surface
    assert d[1, 12] == pytest.approx(9.5)  # and UAV 0 seen backwards from UAV 1
    assert d[0, 12] == pytest.approx(50.0)  # nothing behind UAV 0 within range (wall at 100 m)


def test_static_clearance_is_exact_and_negative_inside():
    scene = StaticScene.build(
        [
            {"type": "circle", "center": [20.0, 0.0], "radius": 5.0},
            {"type": "polygon", "vertices": [[-30.0, -5.0], [-20.0, -5.0], [-20.0, 5.0], [-30.0, 5.0]]},
        ],
        half_width=100.0,
        half_height=40.0,
    )
    pts = np.array([[0.0, 0.0], [-25.0, 0.0], [20.0, 2.0], [0.0, 39.0], [-17.0, 9.0]])
    c = static_clearance(scene, pts)
    np.testing.assert_allclose(c, [15.0, -5.0, -3.0, 1.0, 5.0])
