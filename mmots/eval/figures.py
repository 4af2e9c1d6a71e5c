"""The paper's figures as PNG files (matplotlib, Agg backend; no display needed).

- Fig. 4 :func:`fig4_sac_returns`: stage-1 episode return per UAV, averaged over pipeline seeds.
- Fig. 5 :func:`fig5_dt_loss`: the Decision Transformer's training (and evaluation) loss.
- Fig. 6 :func:`fig6_trajectory`: the trajectories of one evaluation episode (``mmots.envs.plot_trajectories``).
- Fig. 7 :func:`fig7_per_uav_returns`: each UAV's return over the evaluation episodes of one cell.
- Fig. 8 :func:`fig8_success_bars`: success rate per capture distance and team size, paper beside ours.

Every function writes its PNG atomically and returns the path.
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
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from mmots._fs import atomic_file, atomic_write_bytes  # noqa: E402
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


def fig6_trajectory(record: Any, config: Any, path: str | Path, *, title: str | None = None) -> Path:
    """Fig. 6: the trajectories of one ``mmots.rollout.EpisodeRecord`` (``mmots.envs.plot_trajectories``)."""
    from mmots.envs import plot_trajectories

    return _write_with(
        lambda tmp: plot_trajectories(
            config, record.obstacles, record.positions, tmp, title=title, captured_at=record.time_to_capture
        ),
        path,
    )


def fig7_per_uav_returns(
    returns: Sequence[Mapping[str, float]], path: str | Path, *, title: str = ""
) -> Path:
    """Fig. 7: each UAV's episode return over the evaluation episodes of one cell (one line per UAV)."""
    agents = sorted({a for r in returns for a in r}, key=lambda a: (not a.startswith("pursuer"), a))
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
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
    ax.set_title(title or "Fig. 7 — return of each UAV over the evaluation episodes")
    ax.grid(alpha=0.3)
    if agents:
        ax.legend(fontsize=8)
    return _save(fig, path)


def fig8_success_bars(rows: Sequence[Mapping[str, Any]], path: str | Path, *, evader: str = "avoid") -> Path:
    """Fig. 8: success rate (%) per capture distance, one bar per team size, one panel per policy.

    Bars are our mean over pipeline seeds with the standard deviation as error bars; the paper's Table 2
    values are drawn as black diamonds with their ± as error bars.
    """
    summary = {k: v for k, v in summarize_rows(rows).items() if k[0] == evader}
    policies = policy_order(p for per in summary.values() for p in per)
    distances = sorted({k[2] for k in summary})
    teams = sorted({k[3] for k in summary})
    width = 0.8 / max(len(teams), 1)
    fig, axes = plt.subplots(
        1, max(len(policies), 1), figsize=(3.6 * max(len(policies), 1), 3.8), sharey=True, squeeze=False
    )
    for ax, policy in zip(axes[0], policies):
        for j, n in enumerate(teams):
            xs, ys, es, px, py, pe = [], [], [], [], [], []
            for i, cd in enumerate(distances):
                x = i + (j - (len(teams) - 1) / 2) * width
                per = [v for k, v in summary.items() if k[2] == cd and k[3] == n and policy in v]
                if per:
                    s = per[0][policy]
                    xs.append(x)
                    ys.append(100 * s.success_mean)
                    es.append(100 * s.success_std)
                if (cd, n) in PAPER_TABLE2:
                    px.append(x)
                    py.append(PAPER_TABLE2[(cd, n)][0])
                    pe.append(PAPER_TABLE2[(cd, n)][1])
            ax.bar(xs, ys, width * 0.95, yerr=es if any(es) else None, capsize=2, label=f"{n} pursuers")
            ax.errorbar(
                px,
                py,
                yerr=pe,
                fmt="D",
                color="black",
                markersize=3,
                elinewidth=0.8,
                label="paper" if j == 0 else None,
            )
        ax.set_xticks(range(len(distances)), [f"{d:g} m" for d in distances])
        ax.set_title(policy_label(policy))
        ax.set_ylim(0, 105)
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].set_ylabel("success rate (%)")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, bbox_to_anchor=(0.5, -0.06))
    fig.suptitle(f"Fig. 8 — pursuit success rate (evader: {evader})")
    return _save(fig, path)
