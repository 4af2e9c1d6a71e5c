"""The paper's figures as PNG files (matplotlib, Agg backend; no display needed).

- Fig. 4 :func:`fig4_sac_returns`: stage-1 episode return per UAV, averaged over pipeline seeds.
- Fig. 5 :func:`fig5_dt_loss`: the Decision Transformer's training (and evaluation) loss.
- Fig. 6 :func:`fig6_trajectory`: the trajectories of one evaluation episode (``mmots.envs.plot_trajectories``).
- Fig. 7 :func:`fig7_per_uav_returns`: each UAV's return over the evaluation episodes of one cell.
- Fig. 8 :func:`fig8_success_bars`: success rate per capture distance and team size, paper beside ours.
- :func:`trajectory_gif`: one episode animated (axes, title with the clock, a real frame duration, looping).

Every function writes its file atomically and returns the path.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # headless: figures are files, never windows
import matplotlib.patches  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from mmots._fs import atomic_file, atomic_write_bytes  # noqa: E402
from mmots.envs.config import DEFAULT_EVADER  # noqa: E402
from mmots.eval.tables import PAPER_TABLE2, policy_label, policy_order, summarize_rows  # noqa: E402

_DPI = 120


def _save(fig: Any, path: str | Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=_DPI, bbox_inches="tight")
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def _moving_average(y: np.ndarray, window: int) -> np.ndarray:
    if window <= 1 or len(y) < window:
        return y
    kernel = np.ones(window) / window
    head = np.cumsum(y[: window - 1]) / np.arange(1, window)  # no lag at the start
    return np.concatenate([head, np.convolve(y, kernel, mode="valid")])


def read_episode_returns(csv_path: str | Path) -> dict[str, np.ndarray]:
    """Per-agent episode returns from a stage-1 ``episodes.csv``: ``{agent: float [episodes]}``.

    The file (``mmots.marl``'s ``EpisodeCSVLogger``) has one row per episode, in order, with a
    ``return_<agent_id>`` column per agent.
    """
    with open(csv_path, newline="") as f:
        rows = list(csv.DictReader(f))
    cols = [c for c in (rows[0].keys() if rows else []) if c.startswith("return_")]
    if rows and not cols:
        raise ValueError(
            f"episodes_csv: {csv_path} has no return_<agent> columns (columns: {sorted(rows[0])})"
        )
    return {c.removeprefix("return_"): np.array([float(r[c]) for r in rows], dtype=np.float64) for c in cols}


def fig4_sac_returns(episodes_csvs: Sequence[str | Path], path: str | Path, *, smooth: int = 5) -> Path:
    """Fig. 4: stage-1 episode return of each pursuer (mean over the given runs, shaded min–max)."""
    runs = [read_episode_returns(p) for p in episodes_csvs]
    agents = sorted({a for r in runs for a in r if a.startswith("pursuer")}) or sorted(
        {a for r in runs for a in r}
    )
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for agent in agents:
        curves = [r[agent] for r in runs if agent in r and len(r[agent])]
        if not curves:
            continue
        n = min(len(c) for c in curves)
        stack = np.stack([_moving_average(c[:n], smooth) for c in curves])
        x = np.arange(1, n + 1)
        (line,) = ax.plot(x, stack.mean(axis=0), label=agent)
        if len(curves) > 1:
            ax.fill_between(x, stack.min(axis=0), stack.max(axis=0), color=line.get_color(), alpha=0.2)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("training episode")
    ax.set_ylabel("episode return")
    ax.set_title(f"Fig. 4 — MAISAC return per pursuer ({len(runs)} seed(s), {smooth}-episode average)")
    ax.grid(alpha=0.3)
    if agents:
        ax.legend()
    return _save(fig, path)


def _write_with(writer: Any, path: str | Path) -> Path:
    """Let ``writer(tmp_path)`` draw a PNG, then rename it into place (the other packages' plotters save directly)."""
    with atomic_file(path) as tmp:
        writer(tmp)
    return Path(path)


def fig5_dt_loss(
    log_history: Sequence[Mapping[str, Any]], path: str | Path, *, title: str = "Fig. 5 — MAIDT"
) -> Path:
    """Fig. 5: DT training and held-out loss against the gradient step (``mmots.dt.train.plot_loss_curve``).

    ``log_history`` is a ``transformers`` ``TrainerState.log_history`` (the ``log_history.json`` of a model).
    """
    from mmots.dt.train import plot_loss_curve

    return _write_with(lambda tmp: plot_loss_curve(list(log_history), tmp, title), path)


def outcome_text(record: Any, dt_s: float = 0.5) -> str:
    """How an ``mmots.rollout.EpisodeRecord`` ended, in words: ``captured after 42 s (84 steps)``, ...

    ``dt_s`` is the environment step (s, ``ArenaConfig.dt``).
    """
    if record.success and record.time_to_capture is not None:
        t = record.time_to_capture
        return f"captured after {t * dt_s:.0f} s ({t} steps)"
    crashed = [a for a in record.pursuers if record.collided.get(a)]
    if record.outcome == "pursuers_crashed":
        return f"every pursuer crashed ({', '.join(crashed)}), after {record.length * dt_s:.0f} s"
    if record.outcome == "evader_crashed":
        return f"the evader crashed after {record.length * dt_s:.0f} s"
    if record.outcome == "timeout":
        lost = f"; {', '.join(crashed)} crashed" if crashed else ""
        return f"not caught: time ran out after {record.length * dt_s:.0f} s ({record.length} steps){lost}"
    return f"{record.outcome} after {record.length} steps"


#: the margin (m) around the tracks of the zoomed trajectory figures
TRACK_MARGIN_M = 25.0


def fig6_trajectory(
    record: Any, config: Any, path: str | Path, *, title: str | None = None, zoom: bool = True
) -> Path:
    """Fig. 6: the trajectories of one ``mmots.rollout.EpisodeRecord`` (``mmots.envs.plot_trajectories``).

    The axes are zoomed to the tracks (``zoom``; :data:`TRACK_MARGIN_M` around them), the legend names each
    UAV and the start/end markers, and the title's second line says how the episode ended
    (:func:`outcome_text`).
    """
    from mmots.envs import plot_trajectories

    head = title or "Fig. 6 — one evaluation episode"
    full = f"{head}\n{outcome_text(record, float(config.dt))}"
    return _write_with(
        lambda tmp: plot_trajectories(
            config,
            record.obstacles,
            record.positions,
            tmp,
            title=full,
            captured_at=record.time_to_capture,
            zoom_margin_m=TRACK_MARGIN_M if zoom else None,
        ),
        path,
    )


def _padded_positions(record: Any) -> tuple[list[str], np.ndarray]:
    """``(agent_ids, float [T, M, 2])``: every agent's positions, the last one repeated after it stopped."""
    names = list(record.positions)
    T = max(len(record.positions[a]) for a in names)
    pos = np.stack(
        [
            np.concatenate(
                [record.positions[a], np.repeat(record.positions[a][-1:], T - len(record.positions[a]), 0)]
            )
            for a in names
        ],
        axis=1,
    )
    return names, pos


def trajectory_gif(
    record: Any,
    config: Any,
    path: str | Path,
    *,
    title: str = "",
    max_frames: int = 120,
    frame_ms: int = 100,
    zoom: bool = True,
) -> Path:
    """Animate one ``mmots.rollout.EpisodeRecord`` into a looping GIF (Pillow, which matplotlib needs anyway).

    Each frame is a matplotlib plot of the tracks so far (axes in m, the legend, ``title`` and the clock with
    the playback speed-up); frames are ``ceil(T / max_frames)`` environment steps apart and shown for
    ``frame_ms`` milliseconds each (GIF timing is in 10 ms units), the last one for a second; ``loop=0``
    repeats forever. ``zoom`` keeps the axes to the whole episode's tracks, as in :func:`fig6_trajectory`.
    """
    from PIL import Image

    if max_frames < 2 or frame_ms < 10:
        raise ValueError(
            f"trajectory_gif: expected max_frames >= 2 and frame_ms >= 10, got {max_frames}, {frame_ms}"
        )
    from mmots.envs.render import EVADER_COLOUR, PURSUER_COLOURS, draw_trajectories, track_extent

    names, pos = _padded_positions(record)
    pursuers = [a for a in names if not a.startswith("evader")]
    colours = [
        EVADER_COLOUR if a.startswith("evader") else PURSUER_COLOURS[pursuers.index(a) % len(PURSUER_COLOURS)]
        for a in names
    ]
    T = len(pos)
    every = max(1, math.ceil(T / max_frames))
    steps = [*range(0, T - 1, every), T - 1]
    dt_s = float(config.dt)
    speed = every * dt_s * 1000.0 / frame_ms
    if zoom:
        (x0, x1), (y0, y1) = track_extent(config, record.positions, TRACK_MARGIN_M)
        aspect = min(max((y1 - y0) / (x1 - x0), 0.35), 1.6)
    else:
        aspect = config.site_height / config.site_width
    frames = []
    for t in steps:
        fig, ax = plt.subplots(figsize=(6.4, 4.6 * aspect + 1.0), dpi=80)
        fig.subplots_adjust(left=0.1, right=0.76, bottom=0.1, top=0.86)  # room for the legend and title
        so_far = {a: pos[: t + 1, i] for i, a in enumerate(names)}
        draw_trajectories(ax, config, record.obstacles, so_far, ends=False)
        for i, colour in enumerate(colours):  # where each UAV is now
            ax.plot(*pos[t, i], "o", ms=5, color=colour, mec="black", mew=0.6)
        if zoom:
            ax.set_xlim(x0, x1)
            ax.set_ylim(y0, y1)
        clock = f"t = {t * dt_s:.0f} s (step {t}/{T - 1}, {speed:g}x speed)"
        end = f" — {outcome_text(record, dt_s)}" if t == T - 1 else ""
        ax.set_title(f"{title}\n{clock}{end}" if title else f"{clock}{end}", fontsize=9)
        canvas = FigureCanvasAgg(fig)  # a fixed canvas size (no tight bbox): every frame has the same size
        canvas.draw()
        frames.append(Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3].copy()))
        plt.close(fig)
    buf = io.BytesIO()
    frames[0].save(
        buf,
        format="GIF",
        save_all=True,
        append_images=frames[1:],
        duration=[frame_ms] * (len(frames) - 1) + [1000],  # ms per frame, as Pillow and imageio take it
        loop=0,
    )
    return atomic_write_bytes(path, buf.getvalue())


def fig7_per_uav_returns(
    returns: Sequence[Mapping[str, float]], path: str | Path, *, title: str = ""
) -> Path:
    """Fig. 7: each UAV's episode return over the evaluation episodes of one cell (one line per UAV)."""
    agents = sorted({a for r in returns for a in r}, key=lambda a: (not a.startswith("pursuer"), a))
    fig, ax = plt.subplots(figsize=(7.2, 4.0))
    x = np.arange(1, len(returns) + 1)
    for agent in agents:
        y = np.array([r.get(agent, math.nan) for r in returns], dtype=np.float64)
        ax.plot(
            x,
            y,
            marker="." if len(x) <= 100 else None,
            linewidth=1,
            label=f"{agent} (mean {np.nanmean(y):.0f})",
        )
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("evaluation episode")
    ax.set_ylabel("episode return")
    ax.set_title(title or "Fig. 7 — return of each UAV over the evaluation episodes", fontsize=10)
    ax.grid(alpha=0.3)
    if agents:  # outside the axes, right of them: it never covers a point
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    return _save(fig, path)


def fig8_success_bars(
    rows: Sequence[Mapping[str, Any]], path: str | Path, *, evader: str = DEFAULT_EVADER
) -> Path:
    """Fig. 8: success rate (%) per capture distance, one bar per team size, one panel per policy.

    A bar is our mean over pipeline seeds; its error bar is the Wilson 95 % interval of the pooled episodes
    (the interval Table 2 prints in brackets). The hatched part of a bar is the clean-capture rate (captured
    with every pursuer intact; absent for rows that did not record it): the plain part above it is the
    captures that cost UAVs. The paper's Table 2 values are black diamonds with their ±. The legend lists
    the team sizes in order, then the clean captures, then the paper.
    """
    summary = {k: v for k, v in summarize_rows(rows).items() if k[0] == evader and k[4] == "default"}
    policies = policy_order(p for per in summary.values() for p in per)
    distances = sorted({k[2] for k in summary})
    teams = sorted({k[3] for k in summary})
    width = 0.8 / max(len(teams), 1)
    fig, axes = plt.subplots(
        1, max(len(policies), 1), figsize=(3.6 * max(len(policies), 1), 3.8), sharey=True, squeeze=False
    )
    handles: dict[str, Any] = {}
    for ax, policy in zip(axes[0], policies):
        for j, n in enumerate(teams):
            xs, ys, lo, hi, px, py, pe = [], [], [], [], [], [], []
            cx, cy = [], []
            for i, cd in enumerate(distances):
                x = i + (j - (len(teams) - 1) / 2) * width
                per = [v for k, v in summary.items() if k[2] == cd and k[3] == n and policy in v]
                if per:
                    s = per[0][policy]
                    mean = 100 * s.success_mean
                    xs.append(x)
                    ys.append(mean)
                    lo.append(max(mean - 100 * s.pooled_wilson_low, 0.0))
                    hi.append(max(100 * s.pooled_wilson_high - mean, 0.0))
                    if not np.isnan(s.clean_mean):
                        cx.append(x)
                        cy.append(100 * s.clean_mean)
                if (cd, n) in PAPER_TABLE2:
                    px.append(x)
                    py.append(PAPER_TABLE2[(cd, n)][0])
                    pe.append(PAPER_TABLE2[(cd, n)][1])
            bars = ax.bar(
                xs,
                ys,
                width * 0.95,
                yerr=[lo, hi],
                capsize=2,
                error_kw={"elinewidth": 0.8, "ecolor": "0.25"},
                color=f"C{j}",
                label=f"{n} pursuers",
            )
            handles.setdefault(f"{n} pursuers", bars)
            if cx:
                ax.bar(cx, cy, width * 0.95, color="none", edgecolor="white", hatch="////", lw=0)
                # the legend's swatch: white hatching on grey (the bars' own handle is invisible: no face)
                swatch = matplotlib.patches.Patch(facecolor="0.55", edgecolor="white", hatch="////")
                handles.setdefault("clean capture (hatched)", swatch)
            paper = ax.errorbar(px, py, yerr=pe, fmt="D", color="black", markersize=3, elinewidth=0.8)
            handles.setdefault("paper MMOTS (± as printed)", paper)
        ax.set_xticks(range(len(distances)), [f"{d:g} m" for d in distances])
        ax.set_xlabel("capture distance")
        ax.set_title(policy_label(policy))
        ax.set_ylim(0, 105)
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].set_ylabel("success rate (%)")
    labels = [f"{n} pursuers" for n in teams if f"{n} pursuers" in handles]
    labels += [k for k in handles if k.startswith("clean")]
    labels += [k for k in handles if k.startswith("paper")]
    fig.legend(
        [handles[k] for k in labels],
        labels,
        loc="lower center",
        ncol=len(labels),
        fontsize=8,
        bbox_to_anchor=(0.5, -0.08),
    )
    fig.suptitle(
        f"Fig. 8 — pursuit success rate (evader: {evader}; hatched: clean capture); ours: mean over seeds, "
        "Wilson 95 % interval",
        fontsize=10,
    )
    return _save(fig, path)
