"""Rewards (eqs. 22, 23), captures, respawns, collisions and terminations, on constructed scenes."""

import math

import numpy as np
import pytest

from mmots.envs import pursuit_evasion_v0
from mmots.envs.pursuit_evasion_v0 import evader_rewards, pursuer_rewards

HOLD = [-1.0, 0.0]  # brake: stay at rest


def _env(start, **kw):
    kw.setdefault("obstacles", "empty")
    env = pursuit_evasion_v0.parallel_env(**kw)
    obs, infos = env.reset(seed=0, options={"start": start})
    return env, obs, infos


def test_reward_function_precedence_collision_then_capture_then_approach():
    collided = np.array([True, False, False, False, False])
    captured = np.array([True, True, False, False, False])
    before = np.array([10.0, 10.0, 10.0, 10.0, 10.0])
    after = np.array([5.0, 5.0, 9.0, 11.0, 10.0])
    np.testing.assert_array_equal(pursuer_rewards(collided, captured, before, after), [-500, 80, 2, -2, 0])
    np.testing.assert_array_equal(
        evader_rewards(np.array([True, False, False]), np.array([False, True, False])), [-500, -500, 0]
    )


def test_approaching_gives_plus_two_retreating_minus_two_standing_zero():
    start = {"pursuer_0": [0.0, 0.0, 0.0], "evader_0": [100.0, 0.0, 0.0]}
    env, *_ = _env(start, n_pursuers=1, evader="static")
    _, r, *_ = env.step({"pursuer_0": [1.0, 0.0]})
    assert r["pursuer_0"] == 2.0 and r["evader_0"] == 0.0
    env, *_ = _env(
        {"pursuer_0": [0.0, 0.0, math.pi], "evader_0": [100.0, 0.0, 0.0]}, n_pursuers=1, evader="static"
    )
    _, r, *_ = env.step({"pursuer_0": [1.0, 0.0]})
    assert r["pursuer_0"] == -2.0
    env, *_ = _env(start, n_pursuers=1, evader="static")
    _, r, *_ = env.step({"pursuer_0": HOLD})
    assert r["pursuer_0"] == 0.0


def test_game_mode_capture_ends_the_episode_with_plus_80_and_minus_500():
    start = {"pursuer_0": [0.0, 0.0, 0.0], "pursuer_1": [-60.0, 0.0, 0.0], "evader_0": [8.4, 0.0, 0.0]}
    env, *_ = _env(start, n_pursuers=2, evader="static", capture_distance=8.0)
    _, r, term, trunc, infos = env.step({"pursuer_0": [1.0, 0.0], "pursuer_1": HOLD})
    assert infos["pursuer_0"]["captured"] and infos["evader_0"]["captured"]
    assert not infos["pursuer_1"]["captured"]
    assert r["pursuer_0"] == 80.0 and r["evader_0"] == -500.0 and r["pursuer_1"] == 0.0
    assert all(term.values()) and not any(trunc.values()) and env.agents == []


@pytest.mark.parametrize("capture_distance", [6.0, 7.0, 8.0])
def test_capture_happens_exactly_within_the_capture_distance(capture_distance):
    start = {"pursuer_0": [0.0, 0.0, 0.0], "evader_0": [capture_distance + 0.05, 0.0, 0.0]}
    env, *_ = _env(start, n_pursuers=1, evader="static", capture_distance=capture_distance)
    _, r, term, _, _ = env.step({"pursuer_0": HOLD})
    assert not term["pursuer_0"]
    start["evader_0"][0] = capture_distance - 0.05
    env, *_ = _env(start, n_pursuers=1, evader="static", capture_distance=capture_distance)
    _, r, term, _, _ = env.step({"pursuer_0": HOLD})
    assert term["pursuer_0"] and r["pursuer_0"] == 80.0


def test_train_mode_capture_respawns_the_evader_20_to_60_m_away_and_goes_on():
    start = {
        "pursuer_0": [0.0, 0.0, 0.0],
        "pursuer_1": [-100.0, 100.0, 0.0],
        "evader_0": [7.0, 0.0, 0.0],
        "evader_1": [-100.0, 150.0, 0.0],
    }
    env, *_ = _env(start, n_pursuers=2, n_evaders=2, mode="train")
    _, r, term, _, infos = env.step({"pursuer_0": HOLD, "pursuer_1": HOLD})
    assert r["pursuer_0"] == 80.0 and r["evader_0"] == -500.0 and r["pursuer_1"] == 0.0
    assert not any(term.values()) and len(env.agents) == 4
    d = np.linalg.norm(infos["evader_0"]["position"] - infos["pursuer_0"]["position"])
    assert 20.0 <= d <= 60.0
    assert infos["pursuer_0"]["captures"] == 1 and infos["evader_0"]["captures"] == 1
    # the observation already points at the respawned evader, and the next step has no spurious shaping
    obs = env._last_obs["pursuer_0"]
    assert obs[24] == pytest.approx(d, rel=1e-5)
    _, r, *_ = env.step({"pursuer_0": HOLD, "pursuer_1": HOLD})
    assert r["pursuer_0"] == 0.0


def test_train_mode_pursuer_i_chases_evader_i():
    env = pursuit_evasion_v0.parallel_env(n_pursuers=2, n_evaders=2, mode="train")
    _, infos = env.reset(seed=0)
    assert infos["pursuer_0"]["target"] == "evader_0" and infos["pursuer_1"]["target"] == "evader_1"


def test_train_mode_any_collision_ends_the_episode_for_everyone():
    start = {
        "pursuer_0": [298.5, 0.0, 0.0],
        "pursuer_1": [0.0, 0.0, 0.0],
        "evader_0": [250.0, 100.0, 0.0],
        "evader_1": [0.0, 100.0, 0.0],
    }
    # pursuer_0 starts 6.5 m from the east wall, facing it
    env, *_ = _env(start, n_pursuers=2, n_evaders=2, mode="train")
    _, r, term, _, infos = env.step({"pursuer_0": [1.0, 0.0], "pursuer_1": HOLD})
    assert infos["pursuer_0"]["collided"] and r["pursuer_0"] == -500.0
    assert all(term.values()) and env.agents == []


def test_game_mode_crashed_pursuer_leaves_and_the_others_go_on():
    start = {
        "pursuer_0": [298.5, 0.0, 0.0],
        "pursuer_1": [0.0, 0.0, 0.0],
        "pursuer_2": [0.0, -50.0, 0.0],
        "evader_0": [-200.0, 100.0, 0.0],
    }
    env, *_ = _env(start, n_pursuers=3, evader="static")
    _, r, term, _, infos = env.step({"pursuer_0": [1.0, 0.0], "pursuer_1": HOLD, "pursuer_2": HOLD})
    assert r["pursuer_0"] == -500.0 and term["pursuer_0"]
    assert not term["pursuer_1"] and not term["evader_0"]
    assert env.agents == ["pursuer_1", "pursuer_2", "evader_0"]
    assert not env.world.alive[0]  # its body is gone: others' lidar no longer sees it
    obs, *_ = env.step({"pursuer_1": HOLD, "pursuer_2": HOLD})
    assert set(obs) == {"pursuer_1", "pursuer_2", "evader_0"}


def test_game_mode_ends_when_every_pursuer_has_crashed():
    start = {"pursuer_0": [298.5, 0.0, 0.0], "evader_0": [0.0, 0.0, 0.0]}
    env, *_ = _env(start, n_pursuers=1, evader="static")
    _, _, term, _, _ = env.step({"pursuer_0": [1.0, 0.0]})
    assert all(term.values()) and env.agents == []


def test_pursuers_too_close_to_each_other_collide():
    start = {"pursuer_0": [0.0, 0.0, 0.0], "pursuer_1": [7.5, 0.0, math.pi], "evader_0": [0.0, 150.0, 0.0]}
    env, *_ = _env(start, n_pursuers=2, evader="static")
    _, r, term, _, infos = env.step({"pursuer_0": [1.0, 0.0], "pursuer_1": [1.0, 0.0]})
    assert infos["pursuer_0"]["collided"] and infos["pursuer_1"]["collided"]
    assert r["pursuer_0"] == -500.0 and all(term.values())  # every pursuer crashed


def test_collided_with_names_what_each_crashed_uav_came_too_close_to():
    # pursuer_0 drives into the east wall, pursuer_1 and pursuer_2 into each other, pursuer_3 into a circle
    start = {
        "pursuer_0": [298.5, 0.0, 0.0],
        "pursuer_1": [0.0, 0.0, 0.0],
        "pursuer_2": [7.5, 0.0, math.pi],
        "pursuer_3": [-100.0, -100.0, 0.0],
        "evader_0": [0.0, 150.0, 0.0],
    }
    circle = [{"type": "circle", "center": [-88.5, -100.0], "radius": 5.0}]
    env, _, infos = _env(start, n_pursuers=4, evader="static", obstacles=circle)
    assert all(infos[a]["collided_with"] == "" for a in start)
    _, _, _, _, infos = env.step({a: [1.0, 0.0] for a in start if a.startswith("pursuer")})
    causes = {a: infos[a]["collided_with"] for a in start}
    assert causes == {
        "pursuer_0": "wall",
        "pursuer_1": "uav",
        "pursuer_2": "uav",
        "pursuer_3": "obstacle",
        "evader_0": "",
    }
    assert all(infos[a]["collided"] == bool(causes[a]) for a in start)


def test_truncation_at_max_steps():
    env = pursuit_evasion_v0.parallel_env(n_pursuers=2, max_steps=5, evader="static", obstacles="empty")
    env.reset(seed=0)
    for t in range(5):
        _, _, term, trunc, _ = env.step({"pursuer_0": HOLD, "pursuer_1": HOLD})
        assert not any(term.values())
        assert all(trunc.values()) == (t == 4)
    assert env.agents == []


def test_fig6_starts_place_the_paper_positions_with_seeded_jitter():
    env = pursuit_evasion_v0.parallel_env(n_pursuers=4, start="fig6")
    _, infos = env.reset(seed=0)
    np.testing.assert_allclose(infos["pursuer_3"]["position"], [220.0, 84.0])
    np.testing.assert_allclose(infos["evader_0"]["position"], [235.0, 160.0])
    env = pursuit_evasion_v0.parallel_env(n_pursuers=2, start="fig6", start_jitter=5.0)
    _, a = env.reset(seed=1)
    _, b = env.reset(seed=1)
    _, c = env.reset(seed=2)
    np.testing.assert_array_equal(a["pursuer_0"]["position"], b["pursuer_0"]["position"])
    assert np.abs(a["pursuer_0"]["position"] - [280.0, 80.0]).max() <= 5.0
    assert not np.array_equal(a["pursuer_0"]["position"], c["pursuer_0"]["position"])


def test_an_evader_action_overrides_its_behaviour():
    start = {"pursuer_0": [0.0, 0.0, 0.0], "evader_0": [100.0, 0.0, 0.0]}
    env, *_ = _env(start, n_pursuers=1, evader="static")
    _, _, _, _, infos = env.step({"pursuer_0": HOLD, "evader_0": [1.0, 0.0]})
    assert infos["evader_0"]["speed"] > 2.0
    env, *_ = _env(start, n_pursuers=1, evader="static")
    _, _, _, _, infos = env.step({"pursuer_0": HOLD})
    assert infos["evader_0"]["speed"] == 0.0


@pytest.mark.parametrize("behaviour", ["avoid", "flee"])
def test_moving_evaders_move_and_avoid_crashing(behaviour):
    env = pursuit_evasion_v0.parallel_env(n_pursuers=2, evader=behaviour, max_steps=400)
    env.reset(seed=4)
    moved = 0.0
    while env.agents:
        _, _, _, _, infos = env.step({a: HOLD for a in env.agents if a.startswith("pursuer")})
        moved = max(moved, infos["evader_0"]["speed"])
        assert not infos["evader_0"]["collided"]
    assert moved > 2.5
