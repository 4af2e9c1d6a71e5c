"""Specifications of mmots.eval.metrics on hand-made outcomes."""

import math

import pytest

from mmots.eval.metrics import EpisodeOutcome, cell_metrics, mean_std, summarize_seeds, wilson_interval


def _outcome(success=True, steps=10, crashed=0, timeout=False, sep=7.0, n=2, evader_crashed=False):
    return EpisodeOutcome(
        seed=0,
        n_pursuers=n,
        success=success,
        steps=steps,
        dt_s=0.5,
        pursuers_crashed=crashed,
        timeout=timeout,
        min_separation_m=sep,
        evader_crashed=evader_crashed,
    )


@pytest.mark.parametrize(
    ("k", "n", "low", "high"),
    [
        # Published 95 % Wilson score intervals (e.g. Newcombe 1998, Table I; statsmodels proportion_confint).
        (8, 10, 0.4902, 0.9433),
        (50, 100, 0.4038, 0.5962),
        (0, 10, 0.0, 0.2775),
        (10, 10, 0.7225, 1.0),
        (81, 263, 0.2553, 0.3662),
    ],
)
def test_wilson_interval_matches_published_values(k, n, low, high):
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(low, abs=5e-5)
    assert hi == pytest.approx(high, abs=5e-5)


def test_wilson_interval_without_trials_is_uninformative():
    assert wilson_interval(0, 0) == (0.0, 1.0)


@pytest.mark.parametrize(("k", "n"), [(-1, 10), (11, 10), (0, -1)])
def test_wilson_interval_rejects_impossible_counts(k, n):
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(k, n)


def test_cell_metrics_counts_successes_timeouts_and_crashes():
    outcomes = [
        _outcome(success=True, steps=10, sep=8.0),
        _outcome(success=True, steps=30, crashed=1, sep=2.0),
        _outcome(success=False, steps=100, timeout=True, sep=9.0),
        _outcome(success=False, steps=50, crashed=2, sep=0.5),
        _outcome(success=False, steps=5, evader_crashed=True, sep=30.0),
    ]
    m = cell_metrics(outcomes)
    assert (m.episodes, m.successes, m.success_rate) == (5, 2, 0.4)
    assert (m.wilson_low, m.wilson_high) == wilson_interval(2, 5)
    assert m.mean_steps_to_capture == 20.0
    assert m.mean_time_to_capture_s == 10.0  # 20 steps x 0.5 s
    assert m.collision_rate == 0.4  # two of five episodes lost a pursuer
    assert m.crashed_pursuer_rate == 3 / 10
    assert (m.timeout_rate, m.all_crashed_rate, m.evader_crash_rate) == (0.2, 0.2, 0.2)
    assert m.mean_min_separation_m == pytest.approx((8.0 + 2.0 + 9.0 + 0.5 + 30.0) / 5)
    assert m.min_separation_m == 0.5


def test_cell_metrics_crash_cause_rates_count_episodes_not_pursuers():
    causes = [{"uav": 2, "obstacle": 0, "wall": 0}, {"uav": 1, "obstacle": 1, "wall": 0}, {}, {}]
    outcomes = [EpisodeOutcome(0, 2, False, 10, 0.5, 2, False, 9.0, crash_causes=c) for c in causes[:2]] + [
        EpisodeOutcome(0, 2, True, 10, 0.5, 0, False, 5.0, crash_causes=c) for c in causes[2:]
    ]
    m = cell_metrics(outcomes)
    assert (m.uav_collision_rate, m.obstacle_collision_rate, m.wall_collision_rate) == (0.5, 0.25, 0.0)
    pooled = summarize_seeds([m, cell_metrics(outcomes[2:])])
    assert pooled.uav_collision_rate == pytest.approx(2 / 6)


def test_cell_metrics_crash_causes_not_recorded_are_nan_not_zero():
    m = cell_metrics([_outcome(success=False, crashed=2)])  # an outcome saved before causes were recorded
    assert math.isnan(m.uav_collision_rate) and math.isnan(m.wall_collision_rate)
    assert math.isnan(summarize_seeds([m]).uav_collision_rate)


def test_cell_metrics_time_to_capture_is_nan_without_captures():
    m = cell_metrics([_outcome(success=False, timeout=True)] * 3)
    assert m.success_rate == 0.0
    assert math.isnan(m.mean_time_to_capture_s)


def test_cell_metrics_rejects_empty_cell():
    with pytest.raises(ValueError, match="outcomes"):
        cell_metrics([])


def test_summarize_seeds_reports_mean_std_and_pooled_wilson():
    # Per-seed rates 0.6, 0.7, 0.8 over 10 episodes each: mean 0.7, sample std 0.1, pooled 21/30.
    cells = [
        cell_metrics([_outcome(success=i < k, timeout=i >= k, steps=k) for i in range(10)]) for k in (6, 7, 8)
    ]
    s = summarize_seeds(cells)
    assert s.seeds == 3 and s.episodes == 30 and s.successes == 21
    assert s.success_mean == pytest.approx(0.7)
    assert s.success_std == pytest.approx(0.1)
    assert (s.pooled_wilson_low, s.pooled_wilson_high) == wilson_interval(21, 30)
    # Capture times weighted by captures: (6*6 + 7*7 + 8*8) / 21 steps, 0.5 s each.
    assert s.mean_time_to_capture_s == pytest.approx((36 + 49 + 64) / 21 * 0.5)
    assert s.timeout_rate == pytest.approx(9 / 30)


def test_mean_std_of_one_seed_has_zero_std():
    assert mean_std([0.4]) == (0.4, 0.0)


# ------------------------------------------------------------------ losses: clean capture, pursuers lost
def _lossy(success, causes, n=4):
    return EpisodeOutcome(
        seed=0,
        n_pursuers=n,
        success=success,
        steps=10,
        dt_s=0.5,
        pursuers_crashed=sum(causes.values()),
        timeout=not success,
        min_separation_m=3.0,
        evader_crashed=False,
        crash_causes={"uav": 0, "obstacle": 0, "wall": 0, **causes},
    )


def test_a_capture_that_cost_uavs_is_not_a_clean_capture():
    cell = cell_metrics(
        [
            _lossy(True, {}),  # clean
            _lossy(True, {"uav": 2}),  # captured, two pursuers lost to each other
            _lossy(True, {"obstacle": 1}),
            _lossy(False, {"wall": 1, "uav": 2}),
        ]
    )
    assert cell.successes == 3 and cell.clean_captures == 1 and cell.clean_capture_rate == 0.25
    assert (cell.clean_wilson_low, cell.clean_wilson_high) == pytest.approx(wilson_interval(1, 4))
    assert cell.collision_rate == 0.75  # episodes losing at least one pursuer
    assert cell.pursuers_lost_mean == pytest.approx(6 / 4)
    assert (cell.uav_lost_mean, cell.obstacle_lost_mean, cell.wall_lost_mean) == pytest.approx(
        (1.0, 0.25, 0.25)
    )


def test_losses_without_recorded_causes_keep_the_total_and_leave_the_split_nan():
    cell = cell_metrics([_outcome(success=True, crashed=1), _outcome(success=True)])
    assert cell.clean_captures == 1 and cell.pursuers_lost_mean == 0.5
    assert math.isnan(cell.uav_lost_mean) and math.isnan(cell.wall_lost_mean)


def test_seed_summary_pools_clean_captures_and_losses():
    a = cell_metrics([_lossy(True, {}), _lossy(True, {"uav": 2})])  # 50 % clean, 1 lost per episode
    b = cell_metrics([_lossy(True, {}), _lossy(True, {}), _lossy(True, {}), _lossy(False, {"uav": 4})])
    s = summarize_seeds([a, b])
    assert s.clean_mean == pytest.approx(0.625) and s.clean_std == pytest.approx(math.sqrt(0.03125))
    assert (s.clean_wilson_low, s.clean_wilson_high) == pytest.approx(wilson_interval(4, 6))
    assert s.pursuers_lost_mean == pytest.approx(6 / 6) and s.uav_lost_mean == pytest.approx(1.0)


def test_rows_written_before_the_loss_fields_summarise_with_nan_clean_capture():
    old = cell_metrics([_outcome()]).as_dict()
    for k in ("clean_captures", "clean_capture_rate", "clean_wilson_low", "clean_wilson_high"):
        old.pop(k)
    from mmots.eval.metrics import CellMetrics

    s = summarize_seeds([CellMetrics(**old), cell_metrics([_outcome()])])
    assert s.success_mean == 1.0 and math.isnan(s.clean_mean) and math.isnan(s.pursuers_lost_mean)
