"""Specifications of the evaluation protocol and grid (mmots.eval.protocol, mmots.eval.grid)."""

import io
import json

import numpy as np
import pytest

from mmots._util import LineProgress
from mmots.envs import FIG6_EVADER, FIG6_PURSUERS
from mmots.eval.grid import Grid, GridResult, evaluate_grid
from mmots.eval.protocol import Protocol
from mmots.policy import Policy
from mmots.registry import load_policy
from mmots.rollout import run_episodes


def _starts_flown(policy, protocol, n_pursuers):
    """The start positions the environment actually used, per episode and agent."""
    specs = protocol.episode_specs(n_pursuers)
    records = run_episodes(
        protocol.arena_config(8.0, n_pursuers),
        load_policy(policy),
        [s.seed for s in specs],
        options=[s.options for s in specs],
        record=False,
    )
    return [{a: rec.positions[a][0].tolist() for a in rec.agent_ids} for rec in records]


def test_every_policy_meets_the_same_start_states():
    protocol = Protocol(episodes=3, seed=4, max_steps=2)
    a = _starts_flown("scripted", protocol, 3)
    b = _starts_flown("hover", protocol, 3)
    assert a == b
    assert len({tuple(s["evader_0"]) for s in a}) == 3  # the jitter differs between episodes


def test_fig6_starts_are_jittered_paper_positions_shared_by_every_team_size():
    protocol = Protocol(episodes=4, start_jitter_m=5.0)
    four, two = protocol.episode_specs(4), protocol.episode_specs(2)
    assert [s.seed for s in four] == [s.seed for s in two]
    for s4, s2 in zip(four, two):
        start4, start2 = s4.starts(), s2.starts()
        assert set(start2) == {"pursuer_0", "pursuer_1", "evader_0"}
        assert all(start2[a] == start4[a] for a in start2)  # n pursuers = the first n of the same episode
        for i, (x, y) in enumerate(FIG6_PURSUERS):
            px, py, heading = start4[f"pursuer_{i}"]
            assert abs(px - x) <= 5.0 and abs(py - y) <= 5.0 and heading == pytest.approx(np.pi / 2)
        ex, ey, _ = start4["evader_0"]
        assert abs(ex - FIG6_EVADER[0]) <= 5.0 and abs(ey - FIG6_EVADER[1]) <= 5.0


def test_protocol_seeds_are_reproducible_and_distinct_between_protocol_seeds():
    assert Protocol(episodes=5, seed=1).episode_seeds() == Protocol(episodes=5, seed=1).episode_seeds()
    assert not set(Protocol(episodes=5, seed=1).episode_seeds()) & set(
        Protocol(episodes=5, seed=2).episode_seeds()
    )


def test_random_start_variant_leaves_starts_to_the_seeded_environment():
    specs = Protocol(episodes=2, start="random").episode_specs(2)
    assert all(s.options is None for s in specs)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("evader", "dance"),
        ("arena", {"capture_distance": 3.0}),  # set by the grid, not by arena
    ],
)
def test_bad_protocol_field_raises_value_error_naming_it(field, value):
    with pytest.raises(ValueError, match=field):
        Protocol(**{field: value})


def test_policy_that_never_moves_scores_zero():
    # Pursuers that brake in place, a static evader 80 m away, 20 steps: nobody can capture.
    grid = Grid((6.0, 8.0), (2, 4), Protocol(episodes=3, evader="static", max_steps=20))
    result = evaluate_grid("hover", grid, progress=False)
    assert [c.metrics.success_rate for c in result.cells] == [0.0] * 4
    assert all(c.metrics.timeout_rate == 1.0 for c in result.cells)


def test_policy_that_always_captures_scores_one_hundred_percent():
    # A capture distance longer than every Fig. 6 start distance (at most about 100 m): captured at step 1.
    grid = Grid((150.0,), (2, 3), Protocol(episodes=4, evader="static", max_steps=5))
    result = evaluate_grid("hover", grid, progress=False)
    for c in result.cells:
        assert (c.metrics.success_rate, c.metrics.wilson_high, c.metrics.mean_steps_to_capture) == (
            1.0,
            1.0,
            1.0,
        )


def test_grid_rows_are_a_tidy_table_one_row_per_cell():
    grid = Grid((6.0, 7.0), (2, 3), Protocol(episodes=2, max_steps=10))
    rows = evaluate_grid("hover", grid, name="hover", pipeline_seed=3, progress=False).rows()
    assert [(r["capture_distance_m"], r["n_pursuers"]) for r in rows] == [
        (6.0, 2),
        (6.0, 3),
        (7.0, 2),
        (7.0, 3),
    ]
    assert all(r["policy"] == "hover" and r["pipeline_seed"] == 3 and r["evader"] == "avoid" for r in rows)


def test_grid_result_round_trips_through_its_files(tmp_path):
    grid = Grid((8.0,), (2,), Protocol(episodes=2, max_steps=10))
    result = evaluate_grid("scripted", grid, progress=False, sample_cells=[(8.0, 2)])
    loaded = GridResult.load(result.save(tmp_path))
    assert json.dumps(loaded.rows()) == json.dumps(result.rows())  # NaN-aware: no capture within 10 steps
    assert loaded.cells[0].outcomes == result.cells[0].outcomes
    assert np.array_equal(
        loaded.cells[0].sample.positions["evader_0"], result.cells[0].sample.positions["evader_0"]
    )


def test_grid_in_worker_processes_equals_the_grid_in_process():
    grid = Grid((6.0, 8.0), (2,), Protocol(episodes=2, max_steps=15))
    one = evaluate_grid("scripted", grid, progress=False)
    two = evaluate_grid("scripted", grid, progress=False, workers=2)
    assert [c.outcomes for c in one.cells] == [c.outcomes for c in two.cells]


def test_bad_grid_raises_value_error_naming_the_field():
    with pytest.raises(ValueError, match="n_pursuers"):
        Grid(n_pursuers=(5,))
    with pytest.raises(ValueError, match="capture_distances_m"):
        Grid(capture_distances_m=(0.0,))
    with pytest.raises(ValueError, match="workers"):
        evaluate_grid("hover", Grid(), workers=0)


def test_team_size_is_limited_by_the_start_layout_only():
    with pytest.raises(ValueError, match="n_pursuers.*fig6 start has 4"):
        Grid(n_pursuers=(5,), protocol=Protocol(start="fig6"))
    grid = Grid((8.0,), (6,), Protocol(episodes=1, start="random", max_steps=5))
    (row,) = evaluate_grid("scripted", grid, progress=False).rows()
    assert row["n_pursuers"] == 6 and row["episodes"] == 1


class _CountingHover(Policy):
    """Brakes in place; counts the cells it is flown on (one ``reset`` per cell) and can fail at one."""

    name = "counting"

    def __init__(self, fail_at=None):
        self.resets, self.fail_at = 0, fail_at

    def reset(self, agent_ids, rng=None):
        self.resets += 1
        if self.resets == self.fail_at:
            raise KeyboardInterrupt("interrupted")
        super().reset(agent_ids, rng)

    def act(self, obs, infos=None):
        return np.tile(np.array([-1.0, 0.0], dtype=np.float32), (len(obs), 1))


def test_interrupted_grid_resumes_cell_by_cell_from_its_checkpoints(tmp_path):
    grid = Grid((6.0, 8.0), (2,), Protocol(episodes=2, max_steps=5))
    with pytest.raises(KeyboardInterrupt):
        evaluate_grid(_CountingHover(fail_at=2), grid, progress=False, checkpoint_dir=tmp_path)
    resumed = _CountingHover()
    result = evaluate_grid(resumed, grid, progress=False, checkpoint_dir=tmp_path)
    assert resumed.resets == 1  # only the 8 m cell ran again
    assert [(c.capture_distance_m, c.metrics.episodes) for c in result.cells] == [(6.0, 2), (8.0, 2)]


def test_grid_progress_to_a_log_file_is_one_line_per_cell_naming_policy_evader_and_seed():
    stream = io.StringIO()  # not a terminal: plain lines, no bar redraws
    grid = Grid((6.0, 8.0), (2, 3), Protocol(episodes=2, max_steps=3, evader="flee"))
    evaluate_grid("scripted", grid, pipeline_seed=7, progress=True, progress_file=stream)
    lines = stream.getvalue().splitlines()
    assert len(lines) == len(grid.cells) and "\r" not in stream.getvalue()
    assert all(line.startswith("eval scripted vs flee, seed 7: ") for line in lines)
    assert "4/4 cells" in lines[-1] and "1/4 cells" in lines[0] and "pursuers:" in lines[0]


def test_line_progress_writes_a_bounded_number_of_lines_however_many_updates():
    stream = io.StringIO()
    bar = LineProgress(10_000, "train", "step", stream, max_lines=20)
    for _ in range(10_000):
        bar.update(1)
    lines = stream.getvalue().splitlines()
    assert len(lines) <= 20 and lines[-1].startswith("train: 10000/10000 steps")
