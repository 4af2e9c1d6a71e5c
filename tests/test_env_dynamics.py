"""Kinematic limits, walls, and the motion model of the arena."""

import math

import numpy as np
import pytest

from mmots.envs import pursuit_evasion_v0

# capture_distance just above 2 * uav_radius (the smallest ArenaConfig accepts): the pursuer never captures
EMPTY = dict(obstacles="empty", evader="static", capture_distance=1.01)


def _one(heading=0.0, x=0.0, y=0.0, **kw):
    env = pursuit_evasion_v0.parallel_env(n_pursuers=1, mode="game", **{**EMPTY, **kw})
    env.reset(seed=0, options={"start": {"pursuer_0": [x, y, heading], "evader_0": [-250.0, -180.0, 0.0]}})
    return env


@pytest.mark.parametrize("policy", ["random", "bang-bang"])
def test_speed_and_yaw_rate_stay_within_the_uav_limits(policy):
    env = pursuit_evasion_v0.parallel_env(n_pursuers=3, mode="game", safe_distance=0.0, max_steps=1500)
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    speeds, rates = [], []
    while env.agents:
        if policy == "random":
            acts = {a: rng.uniform(-1, 1, 2) for a in env.agents if a.startswith("pursuer")}
        else:
            acts = {a: rng.choice([-1.0, 1.0], 2) for a in env.agents if a.startswith("pursuer")}
        _, _, _, _, infos = env.step(acts)
        speeds += [i["speed"] for i in infos.values()]
        rates += [i["yaw_rate"] for i in infos.values()]
    assert 0.0 <= min(speeds) and max(speeds) <= 6.0 + 1e-12
    assert max(abs(r) for r in rates) <= 1.5 + 1e-12
    assert max(speeds) > 5.9 and max(abs(r) for r in rates) > 1.49  # the limits are reached, not avoided


def test_full_throttle_accelerates_at_a_max_until_drag_and_the_cap():
    env = _one()
    _, _, _, _, infos = env.step({"pursuer_0": [1.0, 0.0]})
    # 0.5 s at 5 m/s^2 minus a little quadratic drag
    assert 2.45 < infos["pursuer_0"]["speed"] < 2.5
    for _ in range(10):
        _, _, _, _, infos = env.step({"pursuer_0": [1.0, 0.0]})
    assert infos["pursuer_0"]["speed"] == pytest.approx(6.0)
    assert infos["pursuer_0"]["heading"] == pytest.approx(0.0)
    assert infos["pursuer_0"]["position"][1] == pytest.approx(0.0, abs=1e-9)  # no side-slip, straight line


def test_velocity_follows_the_heading_no_side_slip():
    env = _one(heading=0.0)
    prev = np.zeros(2)
    for _ in range(20):
        _, _, _, _, infos = env.step({"pursuer_0": [1.0, 1.0]})
        pos = infos["pursuer_0"]["position"]
        step = pos - prev
        prev = pos.copy()
    # turning at the yaw-rate limit (1.5 rad/s) at 6 m/s: a circle of radius v / omega = 4 m
    assert infos["pursuer_0"]["yaw_rate"] == pytest.approx(1.5)
    # one step covers an arc of 3 m and 0.75 rad: its chord is 2 R sin(0.375)
    assert np.linalg.norm(step) == pytest.approx(2 * 4.0 * math.sin(0.375), rel=0.01)


def test_out_of_range_actions_are_clipped():
    a, b = _one(), _one()
    _, _, _, _, ia = a.step({"pursuer_0": [7.0, -9.0]})
    _, _, _, _, ib = b.step({"pursuer_0": [1.0, -1.0]})
    np.testing.assert_array_equal(ia["pursuer_0"]["position"], ib["pursuer_0"]["position"])
    np.testing.assert_array_equal(ia["pursuer_0"]["action"], [1.0, -1.0])


@pytest.mark.parametrize("heading", [0.0, math.pi / 2, math.pi, -math.pi / 2, math.pi / 4])
def test_full_speed_into_a_wall_never_leaves_the_site(heading):
    # safe_distance 0: no collision ends the episode, so the body really presses into the wall
    env = _one(
        heading=heading,
        x=250.0 * math.cos(heading) * 0.5,
        y=150.0 * math.sin(heading) * 0.5,
        safe_distance=0.0,
        max_steps=400,
    )
    cfg = env.config
    while env.agents:
        _, _, _, _, infos = env.step({"pursuer_0": [1.0, 0.0]})
        x, y = infos["pursuer_0"]["position"]
        assert -cfg.half_width <= x <= cfg.half_width and -cfg.half_height <= y <= cfg.half_height
    assert infos["pursuer_0"]["clearance"] < 0.6  # it did reach the wall


def test_bang_bang_into_every_obstacle_never_passes_through():
    env = pursuit_evasion_v0.parallel_env(
        n_pursuers=4, mode="game", safe_distance=0.0, capture_distance=1.01, evader="static", max_steps=3000
    )
    env.reset(seed=2)
    rng = np.random.default_rng(2)
    worst = np.inf
    while env.agents:
        acts = {
            p: np.array([1.0, rng.choice([-1.0, 0.0, 1.0]) * float(rng.uniform() < 0.1)])
            for p in env.agents
            if p.startswith("pursuer")
        }
        _, _, _, _, infos = env.step(acts)
        worst = min(worst, min(i["clearance"] for i in infos.values()))
    assert 0.0 < worst < 0.6  # bodies touched obstacles and walls, their centres never got inside


def test_no_nan_leaves_the_environment_under_extreme_but_valid_use():
    env = pursuit_evasion_v0.parallel_env(
        n_pursuers=4, mode="game", safe_distance=0.0, max_steps=300, capture_distance=1.01, evader="flee"
    )
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    while env.agents:
        acts = {a: rng.choice([-1e6, 1e6], 2) for a in env.agents if a.startswith("pursuer")}
        obs, rew, _, _, infos = env.step(acts)
        for a in obs:
            assert np.all(np.isfinite(obs[a])) and np.isfinite(rew[a])
            assert np.all(np.isfinite(infos[a]["position"]))
