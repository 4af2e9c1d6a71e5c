"""Arena settings that cannot work are refused at construction with a ValueError naming the field."""

from __future__ import annotations

import pytest

from mmots.envs.config import MAX_SUBSTEPS, ArenaConfig, max_random_obstacles


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"capture_distance": 0.9}, "capture_distance"),  # below 2 * uav_radius: bodies never get that close
        ({"capture_distance": 2.0, "uav_radius": 1.0}, "capture_distance"),
        ({"substeps": 10**7}, "substeps"),
        (
            {"safe_distance": 300.0},
            "safe_distance",
        ),  # no point of the 610 x 430 m site is that far from a wall
        ({"n_random_obstacles": 10000}, "n_random_obstacles"),
    ],
)
def test_impossible_arena_settings_are_refused_naming_the_field(changes, field):
    with pytest.raises(ValueError, match=rf"^{field}: "):
        ArenaConfig(**changes)


def test_the_bounds_admit_the_settings_in_use():
    ArenaConfig(capture_distance=1.01, substeps=MAX_SUBSTEPS, safe_distance=0.0)
    ArenaConfig(obstacles="random", n_random_obstacles=max_random_obstacles(ArenaConfig()))
    for cd in (6.0, 7.0, 8.0):
        ArenaConfig(capture_distance=cd)


def test_two_uavs_may_not_start_at_one_point():
    from mmots.envs import pursuit_evasion_v0

    env = pursuit_evasion_v0.parallel_env(n_pursuers=2, obstacles="empty")
    start = {"pursuer_0": [0.0, 0.0, 0.0], "pursuer_1": [0.5, 0.0, 0.0], "evader_0": [100.0, 0.0, 0.0]}
    with pytest.raises(ValueError, match=r"^start: pursuer_0 and pursuer_1 start 0\.5 m apart"):
        env.reset(seed=0, options={"start": start})
    start["pursuer_1"] = [1.5, 0.0, 0.0]  # bodies 0.5 m apart
    env.reset(seed=0, options={"start": start})


# ------------------------------------------------------------------------------------------------ episode caps
def test_an_evaluation_that_would_not_fit_memory_is_refused_with_its_estimate():
    from mmots.eval.grid import Grid
    from mmots.eval.protocol import Protocol

    with pytest.raises(ValueError, match=r"^episodes: 1000000000000 would hold about .* GiB") as e:
        Protocol(episodes=10**12)
    assert "\n" not in str(e.value)
    Protocol(episodes=200_000)  # fits with one pursuer ...
    with pytest.raises(ValueError, match=r"^episodes: 200000 .* 5 UAVs"):
        Grid(
            (8.0,), (2, 4), Protocol(episodes=200_000)
        )  # ... not with four: the grid checks its largest team
    Grid((6.0, 7.0, 8.0), (2, 3, 4), Protocol(episodes=1000))


def test_a_collection_that_would_not_fit_memory_is_refused_before_any_episode():
    from mmots.data.config import CollectConfig

    with pytest.raises(ValueError, match=r"^episodes: 1000000000000 would hold about .* GiB"):
        CollectConfig(episodes=10**12)
    with pytest.raises(ValueError, match=r"^episodes: 20000 .* 3000 steps"):
        CollectConfig(episodes=20000)
    CollectConfig(episodes=20000, arena={"max_steps": 500})  # the estimate follows the step limit
    with pytest.raises(ValueError, match=r"^episodes: 5000 .*\(15000 episodes"):
        CollectConfig(episodes=5000, mode="game", evaders=("avoid", "flee", "static"))
    CollectConfig(episodes=300, mode="game", evaders=("avoid", "flee"))


def test_evaluate_refuses_a_huge_episode_count_in_one_line_before_claiming_out(tmp_path, capsys):
    from mmots import cli

    out = tmp_path / "ev"
    rc = cli.main(["evaluate", "--policy", "scripted", "--episodes", str(10**12), "--out", str(out)])
    err = capsys.readouterr().err
    assert (
        rc == 2 and err.startswith("mmots evaluate: error: episodes: 1000000000000") and err.count("\n") == 1
    )
    assert not out.exists()


# ------------------------------------------------------------------------------------------------ safe_distance=0
@pytest.mark.parametrize("substeps", [6, 24])
def test_without_the_collision_rule_bodies_overlap_at_most_one_substeps_travel(substeps):
    """safe_distance=0: pursuers ram walls and obstacles at full speed; the bound ArenaConfig.safe_distance
    states holds: overlap <= max_speed * dt / substeps, no step longer than max_speed * dt."""
    import numpy as np

    from mmots.envs import pursuit_evasion_v0
    from mmots.envs.lidar import BEAM_ANGLES

    worst_clearance, longest = np.inf, 0.0
    for seed in range(2):
        env = pursuit_evasion_v0.parallel_env(
            n_pursuers=1, mode="game", safe_distance=0.0, capture_distance=1.01, evader="static",
            max_steps=250, substeps=substeps,
        )  # fmt: skip
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        last = None
        while env.agents:
            o = obs["pursuer_0"]
            toward = (BEAM_ANGLES[int(np.argmin(o[:24]))] + np.pi) % (2 * np.pi) - np.pi
            turn = np.sign(toward) if rng.uniform() < 0.7 else rng.choice([-1.0, 1.0])
            obs, _, _, _, infos = env.step({"pursuer_0": np.array([1.0, turn], np.float32)})
            info = infos["pursuer_0"]
            worst_clearance = min(worst_clearance, float(info["clearance"]))
            pos = np.asarray(info["position"], dtype=float)
            if last is not None:
                longest = max(longest, float(np.linalg.norm(pos - last)))
            last = pos
    cfg = env.config
    overlap = cfg.uav_radius - worst_clearance
    assert 0.0 < overlap <= cfg.max_speed * cfg.dt / substeps + 1e-9  # it did touch; within the stated bound
    assert worst_clearance > 0.0  # the centre never got inside
    assert longest <= cfg.max_speed * cfg.dt + 1e-9
