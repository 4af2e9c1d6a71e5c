"""Stage-1 results: the Fig. 4-style training curve over seeds and a check flight of the best policy."""

from __future__ import annotations

import csv
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mmots._fs import atomic_file, atomic_write_json


def read_episodes(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """``episodes.csv`` as ``{column: float64 [n_episodes]}``."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"episodes: {str(path)!r} has no rows")
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def rolling_mean(x: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over up to ``window`` episodes (the first ones average what exists)."""
    c = np.cumsum(np.insert(np.asarray(x, dtype=np.float64), 0, 0.0))
    idx = np.arange(1, len(x) + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def plot_training_curves(
    csvs: Mapping[str, str | os.PathLike],
    out_png: str | os.PathLike,
    window: int = 5,
    paper_best: float | None = 22514.0,
) -> dict[str, Any]:
    """Fig. 4 style: average total reward per episode, mean and spread (min-max) over seeds.

    ``csvs`` maps a label (``"seed0"``) to its ``episodes.csv``. Each seed's total reward is first
    averaged over a trailing ``window`` of episodes; the band spans the seeds' min..max and the line is
    their mean, over the episodes that every seed reached. Returns the plotted numbers.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = {k: read_episodes(p) for k, p in csvs.items()}
    n = min(len(d["total_reward"]) for d in data.values())
    curves = np.stack([rolling_mean(d["total_reward"], window)[:n] for d in data.values()])
    mean, lo, hi = curves.mean(0), curves.min(0), curves.max(0)
    ep = np.arange(1, n + 1)
    fig, ax = plt.subplots(figsize=(7, 4), dpi=120)
    for label, d in data.items():
        ax.plot(
            np.arange(1, len(d["total_reward"]) + 1),
            d["total_reward"],
            lw=0.6,
            alpha=0.35,
            label=f"{label} (raw)",
        )
    ax.fill_between(
        ep, lo, hi, alpha=0.25, color="C3", label=f"min-max over {len(data)} seeds ({window}-ep mean)"
    )
    ax.plot(ep, mean, color="C3", lw=2, label="mean over seeds")
    if paper_best is not None:
        ax.axhline(
            paper_best, color="k", ls="--", lw=0.8, label=f"paper's best total reward ({paper_best:g})"
        )
    ax.set_xlabel("episode")
    ax.set_ylabel("total reward of the 2 pursuers")
    ax.set_title("MAISAC stage 1: average total reward per episode")
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_file(out_png) as tmp:
        fig.savefig(tmp)
    plt.close(fig)
    return {
        "episodes_plotted": n,
        "final_mean": float(mean[-1]),
        "final_min": float(lo[-1]),
        "final_max": float(hi[-1]),
    }


def check_flight(
    policy_dir: str | os.PathLike,
    seeds: Sequence[int],
    arena: Mapping[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """Fly the saved policy set deterministically for one full train-mode episode per seed (the
    stage-1 arena by default) through :func:`mmots.rollout.run_episodes`; returns one summary each."""
    from mmots.marl.config import STAGE1_ARENA
    from mmots.marl.policy import SACExpertPolicy
    from mmots.rollout import run_episodes

    cfg = {**STAGE1_ARENA, **dict(arena or {})}
    policy = SACExpertPolicy.load(policy_dir)
    out = []
    for rec in run_episodes(cfg, policy, list(seeds), record=False):
        pursuers = [a for a in rec.agent_ids if a.startswith("pursuer")]
        out.append(
            {
                "seed": rec.seed,
                "length": rec.length,
                "outcome": rec.outcome,
                "total_reward": float(sum(rec.returns[a] for a in pursuers)),
                "returns": {a: float(rec.returns[a]) for a in pursuers},
                "captures": {a: int(rec.captures[a]) for a in pursuers},
                "collided": {a: bool(rec.collided[a]) for a in rec.agent_ids},
            }
        )
    return out


def assemble_stage1_results(
    runs: Mapping[str, str | os.PathLike], out_dir: str | os.PathLike, flight_seeds: Sequence[int] = (10_000,)
) -> dict[str, Any]:
    """Collect the stage-1 artefacts of several ``train-sac`` runs (``{"seed0": DIR, ...}``) into ``out_dir``.

    Writes per run ``<label>/episodes.csv``, ``<label>/manifest.json`` and ``<label>/best_manifest.json``;
    ``fig4_total_reward.png``; check flights of every run's ``best/`` and ``final/`` on ``flight_seeds``
    (``check_flights.json``); the ``best/`` policy set (zips, normalisation, manifest; no replay buffers)
    of the run with the highest best total reward as ``<label>/best/``; and ``summary.json``.
    """
    import json
    import shutil

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {"runs": {}, "paper_best_total_reward": 22514.0}
    for label, run in runs.items():
        run = Path(run)
        (out / label).mkdir(exist_ok=True)
        shutil.copyfile(run / "episodes.csv", out / label / "episodes.csv")
        best = json.loads((run / "best" / "manifest.json").read_text())
        shutil.copyfile(run / "best" / "manifest.json", out / label / "best_manifest.json")
        manifest = (
            json.loads((run / "manifest.json").read_text()) if (run / "manifest.json").is_file() else {}
        )
        if manifest:
            shutil.copyfile(run / "manifest.json", out / label / "manifest.json")
        eps = read_episodes(run / "episodes.csv")
        summary["runs"][label] = {
            "best_total_reward": best["total_reward"],
            "best_episode": best["episode"],
            "best_length": best["length"],
            "best_captures": {a: best["captures"][a] for a in best["learners"]},
            "best_collisions": {a: best["collisions"][a] for a in best["learners"]},
            "episodes": int(len(eps["episode"])),
            "joint_steps": int(eps["num_timesteps"][-1]),
            "wall_s": manifest.get("wall_s"),
            "flights": {},
        }
        for which in ("best", "final"):
            if (run / which).is_dir():
                summary["runs"][label]["flights"][which] = check_flight(run / which, flight_seeds)
    summary["figure"] = plot_training_curves(
        {label: Path(run) / "episodes.csv" for label, run in runs.items()}, out / "fig4_total_reward.png"
    )
    top = max(summary["runs"], key=lambda k: summary["runs"][k]["best_total_reward"])
    dst = out / top / "best"
    if dst.exists():
        shutil.rmtree(dst)
    dst.mkdir(parents=True)
    src = Path(runs[top]) / "best"
    for f in sorted(src.iterdir()):
        if f.suffix in (".zip", ".json"):
            shutil.copyfile(f, dst / f.name)
    summary["best_run"] = top
    atomic_write_json(out / "check_flights.json", {k: v["flights"] for k, v in summary["runs"].items()})
    atomic_write_json(out / "summary.json", summary)
    return summary


if __name__ == "__main__":
    import argparse
    import json

    p = argparse.ArgumentParser(description="assemble a stage-1 report from train-sac runs")
    p.add_argument("out", help="output folder, e.g. runs/stage1/report")
    p.add_argument("runs", nargs="+", help="LABEL=DIR, e.g. seed0=runs/stage1/seed0")
    p.add_argument("--flight-seeds", default="10000", help="comma-separated reset seeds of the check flights")
    a = p.parse_args()
    runs = dict(r.split("=", 1) for r in a.runs)
    seeds = [int(s) for s in a.flight_seeds.split(",")]
    s = assemble_stage1_results(runs, a.out, seeds)
    print(json.dumps({k: v for k, v in s.items() if k != "runs"}, indent=1))
    for k, v in s["runs"].items():
        print(k, {kk: vv for kk, vv in v.items() if kk != "flights"})
