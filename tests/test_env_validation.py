"""Bad configuration and bad actions raise ValueError naming the field (or agent) and the value."""

import math

import numpy as np
import pytest

from mmots.envs import ArenaConfig, pursuit_evasion_v0


@pytest.mark.parametrize(
    "field,value",
    [  # the checks across fields (types and ranges: tests/test_configs.py)
        ("evader", "teleport"),
        ("substeps", 1),
        ("respawn_distance", (60.0, 20.0)),
        ("obstacles", "maze"),
        ("n_evaders", 2),  # game mode has one evader
    ],
)
def test_bad_configuration_names_the_field_and_the_value(field, value):
    with pytest.raises(ValueError) as err:
        ArenaConfig(**{field: value})
    msg = str(err.value)
    assert msg.startswith(field) and (repr(value) in msg or str(value) in msg or field == "substeps")


@pytest.mark.parametrize(
    "obstacle,where",
    [
        ({"type": "circle", "center": [400.0, 0.0], "radius": 5.0}, "outside the site"),
        ({"type": "circle", "center": [0.0, 0.0], "radius": -5.0}, "radius"),
        ({"type": "circle", "center": [math.nan, 0.0], "radius": 5.0}, "center"),
        ({"type": "polygon", "vertices": [[0, 0], [10, 0]]}, "vertices"),
        ({"type": "polygon", "vertices": [[0, 0], [10, 0], [5, 2], [10, 10], [0, 10]]}, "convex"),
        ({"type": "hexagon"}, "type"),
    ],
)
def test_bad_obstacles_are_refused(obstacle, where):
    with pytest.raises(ValueError, match=r"obstacles\[0\]") as err:
        ArenaConfig(obstacles=[obstacle])
    assert where in str(err.value)


def test_starts_inside_obstacles_or_overlapping_them_are_refused():
    obstacles = [{"type": "circle", "center": [0.0, 0.0], "radius": 10.0}]
    env = pursuit_evasion_v0.parallel_env(n_pursuers=1, obstacles=obstacles)
    start = {"pursuer_0": [0.0, 0.0, 0.0], "evader_0": [100.0, 0.0, 0.0]}
    with pytest.raises(ValueError, match=r"start: pursuer_0 at \[0.0, 0.0\] is inside an obstacle"):
        env.reset(seed=0, options={"start": start})
    start["pursuer_0"] = [13.0, 0.0, 0.0]  # 3 m from the surface: closer than the safe distance
    with pytest.raises(ValueError, match=r"pursuer_0 .* only 3 m"):
        env.reset(seed=0, options={"start": start})
    start["pursuer_0"] = [400.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="outside the site"):
        env.reset(seed=0, options={"start": start})
    with pytest.raises(ValueError, match="no start state for 'evader_0'"):
        env.reset(seed=0, options={"start": {"pursuer_0": [50.0, 50.0, 0.0]}})
    with pytest.raises(ValueError, match="unknown agent 'pursuer_9'"):
        env.reset(seed=0, options={"start": {**start, "pursuer_9": [0, 0, 0]}})


def test_obstacles_overlapping_the_fig6_starts_are_refused_at_reset():
    env = pursuit_evasion_v0.parallel_env(
        n_pursuers=2, start="fig6", obstacles=[{"type": "circle", "center": [280.0, 80.0], "radius": 4.0}]
    )
    with pytest.raises(ValueError, match="pursuer_0"):
        env.reset(seed=0)


@pytest.fixture
def env():
    e = pursuit_evasion_v0.parallel_env(n_pursuers=2)
    e.reset(seed=0)
    return e


@pytest.mark.parametrize(
    "action,match",
    [
        (np.zeros(3), r"actions\['pursuer_1'\]: expected shape \(2,\)"),
        (np.array([np.nan, 0.0]), r"actions\['pursuer_1'\]: not finite"),
        (np.array([np.inf, 0.0]), r"actions\['pursuer_1'\]: not finite"),
        ("fast", r"actions\['pursuer_1'\]"),
    ],
)
def test_bad_actions_name_the_agent(env, action, match):
    with pytest.raises(ValueError, match=match):
        env.step({"pursuer_0": np.zeros(2), "pursuer_1": action})


def test_missing_and_unknown_agents_are_refused(env):
    with pytest.raises(ValueError, match="missing action for 'pursuer_1'"):
        env.step({"pursuer_0": np.zeros(2)})
    with pytest.raises(ValueError, match="unknown agent 'pursuer_7'"):
        env.step({"pursuer_0": np.zeros(2), "pursuer_1": np.zeros(2), "pursuer_7": np.zeros(2)})
    with pytest.raises(ValueError, match="expected a dict"):
        env.step([np.zeros(2), np.zeros(2)])


def test_a_bad_action_changes_nothing(env):
    before = env.world.pos.copy()
    with pytest.raises(ValueError):
        env.step({"pursuer_0": np.zeros(2), "pursuer_1": np.array([np.nan, 0.0])})
    np.testing.assert_array_equal(env.world.pos, before)
    assert env.num_steps == 0


def _pentagram(cx=100.0, cy=0.0, r=20.0):
    return [
        [
            cx + r * math.cos(math.pi / 2 + 4 * math.pi * k / 5),
            cy + r * math.sin(math.pi / 2 + 4 * math.pi * k / 5),
        ]
        for k in range(5)
    ]


@pytest.mark.parametrize(
    "vertices,where",
    [
        (_pentagram(), "self-intersecting"),  # every turn has one sign: it passed the convexity check
        ([[0, 0], [10, 0], [10, 10], [0, 10], [0, 0]], "repeated vertex [0, 0] (positions 0 and 4"),
        ([[0, 0], [10, 0], [10, 0], [10, 10], [0, 10]], "repeated vertex [10, 0] (positions 1 and 2"),
        ([[0, 0], [10, 0], [10, 10], [10, 0], [0, 10]], "repeated vertex [10, 0] (positions 1 and 3"),
    ],
)
def test_stars_and_repeated_vertices_are_refused_at_construction(vertices, where):
    with pytest.raises(ValueError, match=r"obstacles\[1\]\.vertices") as err:
        ArenaConfig(
            obstacles=[
                {"type": "circle", "center": [-100.0, 0.0], "radius": 5.0},
                {"type": "polygon", "vertices": vertices},
            ]
        )
    assert where in str(err.value)


def test_a_simple_convex_polygon_in_either_orientation_is_accepted():
    square = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]
    for vertices in (square, square[::-1]):
        (o,) = ArenaConfig(obstacles=[{"type": "polygon", "vertices": vertices}]).obstacles
        assert len(o["vertices"]) == 4


@pytest.mark.parametrize(
    "action,what",
    [
        (["0.5", "0.1"], "strings"),
        (np.array(["0.5", "0.1"]), "strings"),
        ([0.5 + 1j, 0.1], "complex numbers"),
        (np.array([0.5, 0.1], dtype=np.complex128), "complex numbers"),
        ([b"1", b"0"], "bytes"),
    ],
)
def test_actions_that_are_not_real_numbers_are_refused(env, action, what):
    before = env.world.pos.copy()
    with pytest.raises(ValueError, match=rf"actions\['pursuer_1'\]: expected real numbers, got {what}"):
        env.step({"pursuer_0": np.zeros(2, dtype=np.float32), "pursuer_1": action})
    np.testing.assert_array_equal(env.world.pos, before)
    assert env.num_steps == 0


def test_integer_and_float_actions_of_any_width_are_accepted(env):
    env.step({"pursuer_0": [1, 0], "pursuer_1": np.array([0.5, -0.5], dtype=np.float16)})
    assert env.num_steps == 1


def test_an_obstacle_checked_again_comes_back_equal_and_as_a_fresh_dict():
    """Layouts are resolved at every reset, so a valid obstacle's checks are remembered; what
    comes back must still be the normalised obstacle, a new object each time, and a bad one must still fail."""
    from mmots.envs.layouts import _normalise, _normalise_checked

    clockwise = {"type": "polygon", "vertices": [[0, 0], [0, 10], [10, 10], [10, 0]]}
    first, again = _normalise(clockwise, 0), _normalise(clockwise, 3)
    assert first == again == _normalise_checked(clockwise, 0)
    assert again["vertices"] == [[10.0, 0.0], [10.0, 10.0], [0.0, 10.0], [0.0, 0.0]]  # counter-clockwise
    again["vertices"].append([99.0, 99.0])
    assert _normalise(clockwise, 0) == first  # mutating a result does not reach the next one
    star = {"type": "polygon", "vertices": [[0, 10], [6, -8], [-9, 3], [9, 3], [-6, -8]]}
    for i in (0, 5):  # refused every time, naming the index it was given
        with pytest.raises(ValueError, match=rf"obstacles\[{i}\]\.vertices"):
            _normalise(star, i)
