"""The collision shield (mmots.safety): constructed scenes, exactness, bounds, determinism, batching."""

from __future__ import annotations

import numpy as np
import pytest

from mmots.envs import ArenaConfig
from mmots.policy import ConstantPolicy, FunctionPolicy, RandomPolicy
from mmots.registry import load_policy
from mmots.rollout import run_episodes
from mmots.safety import ShieldConfig, Shielded

SCENE = dict(mode="game", n_pursuers=2, obstacles="empty", evader="static", max_steps=60)
FULL_AHEAD = (1.0, 0.0)


def _fly(policy, start, **arena):
    return run_episodes({**SCENE, **arena}, policy, [0], options={"start": start})[0]


def _separation(rec):
    p0, p1 = rec.positions["pursuer_0"], rec.positions["pursuer_1"]
    n = min(len(p0), len(p1))
    return float(np.hypot(*(p0[:n] - p1[:n]).T).min())


HEAD_ON = {"pursuer_0": [0.0, 0.0, 0.0], "pursuer_1": [40.0, 0.0, np.pi], "evader_0": [0.0, 150.0, 0.0]}


def test_head_on_pursuers_collide_unshielded():
    rec = _fly(ConstantPolicy(FULL_AHEAD), HEAD_ON)
    assert rec.collided["pursuer_0"] and rec.collided["pursuer_1"]
    assert rec.collided_with["pursuer_0"] == "uav"


@pytest.mark.parametrize("mode", ["search", "backup"])
def test_head_on_pursuers_do_not_collide_shielded(mode):
    shield = Shielded(ConstantPolicy(FULL_AHEAD), ShieldConfig(mode=mode))
    rec = _fly(shield, HEAD_ON)
    assert not rec.collided["pursuer_0"] and not rec.collided["pursuer_1"]
    assert rec.outcome == "timeout"
    assert _separation(rec) - 0.5 >= ArenaConfig().safe_distance
    assert shield.interventions > 0


def test_head_on_at_an_angle_and_from_speed():
    # crossing courses at 90 degrees, meeting 30 m ahead of both
    start = {"pursuer_0": [-30.0, 0.0, 0.0], "pursuer_1": [0.0, -30.0, np.pi / 2], "evader_0": [0, 150, 0]}
    assert _fly(ConstantPolicy(FULL_AHEAD), start).collided["pursuer_0"]
    rec = _fly(Shielded(ConstantPolicy(FULL_AHEAD)), start)
    assert not any(rec.collided.values())


@pytest.mark.parametrize("mode", ["search", "backup"])
def test_full_speed_at_a_wall_stops_or_turns_in_time(mode):
    start = {
        "pursuer_0": [250.0, 0.0, 0.0],
        "pursuer_1": [-250.0, 100.0, np.pi / 2],
        "evader_0": [-250, -150, 0],
    }
    unshielded = _fly(ConstantPolicy(FULL_AHEAD), start)
    assert unshielded.collided_with["pursuer_0"] == "wall"
    rec = _fly(Shielded(ConstantPolicy(FULL_AHEAD), ShieldConfig(mode=mode)), start)
    assert not any(rec.collided.values())
    x = rec.positions["pursuer_0"][:, 0]
    assert x.max() > 290.0  # it got close (it was not stopped early), but kept the safe distance
    assert 305.0 - x.max() >= ArenaConfig().safe_distance


def test_full_speed_at_an_obstacle_stops_or_turns_in_time():
    rock = [{"type": "circle", "center": [0.0, 60.0], "radius": 10.0}]
    start = {"pursuer_0": [0.0, 0.0, np.pi / 2], "pursuer_1": [-200.0, 0.0, 0.0], "evader_0": [200, 0, 0]}
    unshielded = _fly(ConstantPolicy(FULL_AHEAD), start, obstacles=rock)
    assert unshielded.collided_with["pursuer_0"] == "obstacle"
    rec = _fly(Shielded(ConstantPolicy(FULL_AHEAD)), start, obstacles=rock)
    assert not any(rec.collided.values())
    clear = np.hypot(*(rec.positions["pursuer_0"] - [0.0, 60.0]).T) - 10.0
    assert clear.min() >= ArenaConfig().safe_distance


def test_the_target_is_not_an_obstacle():
    # flying straight at the (static) evader must still capture it, at the smallest capture distance
    start = {"pursuer_0": [0.0, 0.0, 0.0], "pursuer_1": [-200.0, 100.0, 0.0], "evader_0": [40.0, 0.0, 0.0]}
    rec = _fly(Shielded(ConstantPolicy(FULL_AHEAD)), start, capture_distance=6.0)
    assert rec.success


def _obs(n, rng, lidar=50.0):
    obs = np.zeros((n, 28), dtype=np.float32)
    obs[:, :24] = lidar
    obs[:, 24] = 200.0
    obs[:, 25] = obs[:, :24].min(axis=1)
    obs[:, 26] = rng.uniform(-np.pi, np.pi, n)
    obs[:, 27] = rng.uniform(-np.pi, np.pi, n)
    return obs


def _infos(n, rng):
    return [
        {"speed": float(v), "yaw_rate": float(w)}
        for v, w in zip(rng.uniform(0, 6, n), rng.uniform(-1.5, 1.5, n))
    ]


def test_a_safe_action_is_returned_bit_exactly():
    rng = np.random.default_rng(0)
    n = 64
    proposed = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
    shield = Shielded(FunctionPolicy(lambda o, i: proposed))
    shield.reset([f"pursuer_{k % 4}" for k in range(n)])
    obs = _obs(n, rng, lidar=50.0)  # nothing within the lidar's range
    out = shield.act(obs, _infos(n, rng))
    assert out.dtype == np.float32
    assert out.tobytes() == proposed.tobytes()
    # something seen, but behind and far enough for every path: still unchanged
    obs[:, 12] = 25.0
    obs2 = obs.copy()
    obs2[:, 11] = obs2[:, 13] = 25.0  # a wall-like (static) return, not an isolated one
    shield.reset([f"pursuer_{k % 4}" for k in range(n)])
    assert shield.act(obs2, _infos(n, rng)).tobytes() == proposed.tobytes()
    assert shield.interventions == 0


def test_an_unsafe_action_is_replaced_by_an_admissible_one():
    shield = Shielded(ConstantPolicy(FULL_AHEAD))
    shield.reset(["pursuer_0"])
    obs = _obs(1, np.random.default_rng(0))
    obs[0, 22:24] = obs[0, 0:3] = 9.0  # a wall 9 m ahead, flying at full speed
    out = shield.act(obs, [{"speed": 6.0, "yaw_rate": 0.0}])
    assert out[0, 0] < 0.0  # it brakes
    assert shield.interventions == 1


ADVERSARIAL = [
    np.nan,
    np.inf,
    -np.inf,
    -5.0,
    0.0,
    1e30,
]


@pytest.mark.parametrize("value", ADVERSARIAL)
def test_outputs_are_finite_and_in_the_box_for_adversarial_inputs(value):
    rng = np.random.default_rng(1)
    n = 40
    bad_action = np.array([[value, -value]] * n, dtype=np.float32)
    for inner in (RandomPolicy(seed=0), FunctionPolicy(lambda o, i: bad_action)):
        shield = Shielded(inner)
        shield.reset(["pursuer_0"] * n, np.random.default_rng(0))
        for _ in range(3):
            obs = rng.uniform(-10, 60, (n, 28)).astype(np.float32)
            obs[rng.uniform(size=obs.shape) < 0.3] = value
            infos = [{"speed": value, "yaw_rate": value}] * (n // 2) + _infos(n - n // 2, rng)
            out = shield.act(obs, infos)
            assert out.shape == (n, 2) and out.dtype == np.float32
            assert np.isfinite(out).all() and (np.abs(out) <= 1.0).all()


def test_random_observations_give_bounded_actions():
    rng = np.random.default_rng(2)
    shield = Shielded(RandomPolicy(seed=3))
    shield.reset(["pursuer_0"] * 200, np.random.default_rng(0))
    for _ in range(5):
        obs = _obs(200, rng)
        obs[:, :24] = rng.uniform(0.0, 50.0, (200, 24))
        out = shield.act(obs, _infos(200, rng))
        assert np.isfinite(out).all() and (np.abs(out) <= 1.0).all()
    assert shield.interventions > 0


def _episode_stream(n, steps, seed):
    """A reproducible stream of (obs, infos) with close returns, so that the shield acts."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        obs = _obs(n, rng)
        obs[:, :24] = np.where(rng.uniform(size=(n, 24)) < 0.3, rng.uniform(3.0, 30.0, (n, 24)), 50.0)
        obs[:, 24] = rng.uniform(5.0, 60.0, n)
        out.append((obs, _infos(n, rng)))
    return out


def test_the_shield_is_deterministic():
    stream = _episode_stream(16, 6, seed=4)
    runs = []
    for _ in range(2):
        shield = Shielded(RandomPolicy())
        shield.reset(["pursuer_0"] * 16, np.random.default_rng(7))
        runs.append(np.stack([shield.act(o, i) for o, i in stream]))
    assert runs[0].tobytes() == runs[1].tobytes()


@pytest.mark.parametrize("infos", [True, False])
def test_batched_equals_slot_by_slot(infos):
    n = 12
    stream = _episode_stream(n, 8, seed=5)
    proposals = np.random.default_rng(6).uniform(-1, 1, (len(stream), n, 2)).astype(np.float32)

    def inner(k=None):
        step = {"t": 0}

        def fn(obs, _infos):
            a = proposals[step["t"]] if k is None else proposals[step["t"], k : k + 1]
            step["t"] += 1
            return a

        return FunctionPolicy(fn)

    batched = Shielded(inner())
    batched.reset(["pursuer_0"] * n)
    together = np.stack([batched.act(o, i if infos else None) for o, i in stream])
    assert batched.interventions > 0
    alone = np.zeros_like(together)
    for k in range(n):
        single = Shielded(inner(k))
        single.reset(["pursuer_0"])
        for t, (o, i) in enumerate(stream):
            alone[t, k] = single.act(o[k : k + 1], [i[k]] if infos else None)[0]
    assert together.tobytes() == alone.tobytes()


def test_reset_and_observe_reach_the_inner_policy():
    calls = []

    class Inner(ConstantPolicy):
        def reset(self, agent_ids, rng=None):
            calls.append(("reset", list(agent_ids)))

        def observe(self, rewards, dones):
            calls.append(("observe", len(rewards)))

    shield = Shielded(Inner())
    shield.reset(["pursuer_0", "pursuer_1"])
    shield.observe(np.zeros(2, np.float32), np.zeros(2, bool))
    assert calls == [("reset", ["pursuer_0", "pursuer_1"]), ("observe", 2)]


def test_load_policy_builds_a_shielded_spec():
    pol = load_policy("shielded:hover")
    assert isinstance(pol, Shielded) and pol.inner.name == "hover"
    with pytest.raises(ValueError, match="needs a path"):
        load_policy("shielded")


@pytest.mark.parametrize(
    "field, value",
    [
        ("horizon_s", 0.0),
        ("margin_m", -1.0),
        ("mode", "pray"),
        ("grid", 1),
        ("check_every_s", 0.01),
        ("dt_s", np.nan),
    ],
)
def test_config_rejects_bad_values_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        ShieldConfig(**{field: value})


def test_config_from_arena_copies_the_kinematics():
    cfg = ShieldConfig.from_arena(ArenaConfig(safe_distance=4.0, max_speed=5.0), margin_m=2.0)
    assert (cfg.safe_distance_m, cfg.max_speed_mps, cfg.margin_m, cfg.required_m) == (4.0, 5.0, 2.0, 6.0)
    assert ShieldConfig.from_arena() == ShieldConfig()


@pytest.mark.slow  # the evaluate command end to end
def test_evaluate_shield_flag_flies_the_shielded_spec(tmp_path):
    import json

    from mmots.cli import main

    args = ["evaluate", "--quiet", "--shield", "--policy", "hover", "--episodes", "1", "--max-steps", "5"]
    args += ["--capture-distance", "8", "--pursuers", "2", "--out", str(tmp_path)]
    assert main(args) == 0
    assert json.loads((tmp_path / "cells.json").read_text())["policy"] == "hover+shield"
