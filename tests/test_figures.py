"""The figures a reader looks at: fig6 zoomed with a marker legend and the outcome, fig7's legend off the
data, fig8's Wilson intervals and legend order, the GIF's timing, loop, axes and title."""

from __future__ import annotations

import matplotlib.figure
import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from PIL import Image

from mmots.envs import ArenaConfig
from mmots.eval import figures
from mmots.eval.grid import Grid, evaluate_grid
from mmots.eval.protocol import Protocol
from mmots.registry import load_policy
from mmots.rollout import run_episodes

ARENA = ArenaConfig(n_pursuers=3, mode="game", evader="avoid", start="fig6", start_jitter=5.0, max_steps=80)


@pytest.fixture(scope="module")
def record():
    (rec,) = run_episodes(ARENA, load_policy("scripted"), [0])
    return rec


@pytest.fixture
def drawn(monkeypatch):
    """The matplotlib figures drawn during a test (each is closed once written), to read their axes back."""
    closed: list[matplotlib.figure.Figure] = []
    original = plt.close

    def close(fig=None):
        if isinstance(fig, matplotlib.figure.Figure):
            closed.append(fig)
        return original(fig)

    monkeypatch.setattr(plt, "close", close)
    return closed


def _legend_texts(legend) -> list[str]:
    return [t.get_text() for t in legend.get_texts()]


def test_fig6_is_zoomed_to_the_tracks(tmp_path, record, drawn):
    figures.fig6_trajectory(record, ARENA, tmp_path / "fig6.png")
    ax = drawn[-1].axes[0]
    xy = np.concatenate(list(record.positions.values()))
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    assert x0 <= xy[:, 0].min() and x1 >= xy[:, 0].max() and y0 <= xy[:, 1].min() and y1 >= xy[:, 1].max()
    assert (x1 - x0) < ARENA.site_width / 2 and (y1 - y0) < ARENA.site_height / 2  # not the whole site
    span = np.ptp(xy, axis=0)
    assert (x1 - x0) <= span[0] + 2 * figures.TRACK_MARGIN_M + 1e-6 or (x1 - x0) <= 80 + 1e-6


def test_fig6_legend_names_every_uav_and_the_markers_and_the_title_the_outcome(tmp_path, record, drawn):
    figures.fig6_trajectory(record, ARENA, tmp_path / "fig6.png", title="Fig. 6 — test")
    ax = drawn[-1].axes[0]
    assert set(_legend_texts(ax.get_legend())) == {*record.agent_ids, "start", "end"}
    title = ax.get_title()
    assert title.startswith("Fig. 6 — test\n") and figures.outcome_text(record, ARENA.dt) in title
    with Image.open(tmp_path / "fig6.png") as img:
        assert img.format == "PNG"


def test_the_outcome_in_words(record):
    assert record.outcome == "captured"  # the scripted team catches `avoid` from these starts
    t = record.time_to_capture
    assert figures.outcome_text(record, 0.5) == f"captured after {t * 0.5:.0f} s ({t} steps)"
    timeout = type(record)(
        **{**vars(record), "outcome": "timeout", "success": False, "time_to_capture": None, "length": 80}
    )
    assert figures.outcome_text(timeout, 0.5).startswith("not caught: time ran out after 40 s (80 steps)")


def test_fig7_legend_is_outside_the_data(tmp_path, drawn):
    returns = [{"pursuer_0": 10.0 * i, "pursuer_1": -5.0 * i, "evader_0": 1.0} for i in range(30)]
    figures.fig7_per_uav_returns(returns, tmp_path / "fig7.png")
    fig = drawn[-1]
    ax = fig.axes[0]
    canvas = FigureCanvasAgg(fig)  # the figure was closed: draw it again to measure it
    canvas.draw()
    renderer = canvas.get_renderer()
    legend_box = ax.get_legend().get_window_extent(renderer)
    assert not legend_box.overlaps(ax.get_window_extent(renderer))
    assert _legend_texts(ax.get_legend())[0].startswith("pursuer_0 (mean ")


@pytest.fixture(scope="module")
def rows():
    grid = Grid((8.0,), (2, 3), Protocol(episodes=3, max_steps=60))
    return evaluate_grid("scripted", grid, name="scripted", progress=False).rows()


def test_fig8_bars_carry_the_pooled_wilson_interval(tmp_path, rows, drawn):
    figures.fig8_success_bars(rows, tmp_path / "fig8.png")
    fig = drawn[-1]
    ax = fig.axes[0]
    containers = [c for c in ax.containers if isinstance(c, matplotlib.container.BarContainer)]
    bars = [c for c in containers if c.errorbar is not None]
    assert len(bars) == 2
    for bar, row in zip(bars, sorted(rows, key=lambda r: r["n_pursuers"])):
        (segments,) = [c for c in bar.errorbar.lines[2]]  # the vertical whisker of the one bar
        (low, high) = sorted(segments.get_segments()[0][:, 1])
        assert low == pytest.approx(100 * row["wilson_low"]) and high == pytest.approx(
            100 * row["wilson_high"]
        )


def test_fig8_legend_lists_team_sizes_in_order_then_the_paper(tmp_path, rows, drawn):
    figures.fig8_success_bars(rows, tmp_path / "fig8.png")
    (legend,) = drawn[-1].legends
    assert _legend_texts(legend) == [
        "2 pursuers",
        "3 pursuers",
        "clean capture (hatched)",
        "paper MMOTS (± as printed)",
    ]


def test_fig8_hatched_bars_are_the_clean_capture_rate(tmp_path, rows, drawn):
    figures.fig8_success_bars(rows, tmp_path / "fig8.png")
    ax = drawn[-1].axes[0]
    hatched = [
        c for c in ax.containers if isinstance(c, matplotlib.container.BarContainer) and c.errorbar is None
    ]
    assert len(hatched) == 2
    for bar, row in zip(hatched, sorted(rows, key=lambda r: r["n_pursuers"])):
        (patch,) = bar.patches
        assert patch.get_hatch() == "////"
        assert patch.get_height() == pytest.approx(100 * row["clean_capture_rate"])


def test_gif_has_real_frame_timing_loops_and_shows_axes_and_a_clock(tmp_path, record, drawn):
    path = figures.trajectory_gif(
        record, ARENA, tmp_path / "ep.gif", title="demo", max_frames=10, frame_ms=120
    )
    with Image.open(path) as gif:
        assert gif.format == "GIF" and gif.info["loop"] == 0
        durations, sizes = [], set()
        for i in range(gif.n_frames):
            gif.seek(i)
            durations.append(gif.info["duration"])
            sizes.add(gif.size)
    assert 2 <= len(durations) <= 11 and len(sizes) == 1
    assert set(durations[:-1]) == {120} and durations[-1] == 1000  # ms; the last frame holds a second
    first, last = drawn[0].axes[0], drawn[-1].axes[0]
    assert first.get_xlabel() == "x (m)" and first.get_ylabel() == "y (m)"
    assert first.get_title().startswith("demo\nt = 0 s (step 0/")
    assert figures.outcome_text(record, ARENA.dt) in last.get_title()
    assert first.get_xlim() == last.get_xlim()  # the view does not jump while the tracks grow


def test_gif_refuses_a_zero_frame_duration(tmp_path, record):
    with pytest.raises(ValueError, match="frame_ms >= 10"):
        figures.trajectory_gif(record, ARENA, tmp_path / "ep.gif", frame_ms=0)
