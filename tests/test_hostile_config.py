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
