"""The parameter-sharing baseline beside the committed results: Table 2 with a "shared SAC" column and a
Fig. 4-style plot of the stage-1 total reward of the shared learner beside the independent ones (MAISAC).

    python results/shared_sac/shared_sac_report.py \
        --shared-evals runs/shared_eval/seed0,runs/shared_eval/seed1 \
        --shared-runs runs/shared_sac/seed0,runs/shared_sac/seed1 \
        --out results/shared_sac

Inputs: each ``--shared-evals`` directory is an ``mmots evaluate --name shared_sac --out DIR`` output (its
``cells.csv``); each ``--shared-runs`` directory a ``train-sac --sharing shared`` output (its
``episodes.csv`` and ``manifest.json``). The committed columns come from ``--cells`` (default
``results/cells.csv``: MAIDT, BC, the independent SAC experts, scripted) and the independent stage-1 curves
from ``--independent-runs`` (default: the full run's ``results/models/sac-experts-seed*``). Only the grid points
the shared learner was evaluated on (evader, start, pipeline seed) are tabulated, so every column
is flown on the same seeded episodes. Writes ``table.md``, ``table.csv`` and
``fig4_shared_vs_independent.png`` into ``--out``; prints the table.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SHARED_KEY = "shared_sac"
SHARED_LABEL = "shared SAC"


def _read_rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def build_table(cells: Path, evals: list[Path]) -> tuple[str, str, list[dict]]:
    """The Markdown and CSV tables over the grid points of the shared evaluations (and the rows used)."""
    from mmots.eval.tables import table2_csv, table2_markdown

    shared = []
    for d in evals:
        for r in _read_rows(d / "cells.csv"):
            r["policy"] = SHARED_KEY
            shared.append(r)
    # the same grid points and pipeline seeds (so the same seeded episodes) for every column
    points = {(r["evader"], r["start"], r["pipeline_seed"]) for r in shared}
    committed = [r for r in _read_rows(cells) if (r["evader"], r["start"], r["pipeline_seed"]) in points]
    rows = committed + shared
    for r in rows:  # CSV strings -> the numbers CellMetrics holds
        for k, v in list(r.items()):
            if k in ("policy", "evader", "start"):
                continue
            try:
                r[k] = float(v) if v not in ("", None) else float("nan")
            except ValueError:
                pass
        for k in ("pipeline_seed", "n_pursuers", "episodes", "successes"):
            if k in r:
                r[k] = int(r[k])
    md = table2_markdown(rows, title="Table 2 with the parameter-sharing baseline — pursuit success rate (%)")
    md = md.replace(f"| {SHARED_KEY} |", f"| {SHARED_LABEL} |")
    return md, table2_csv(rows), rows


def plot_curves(independent: list[Path], shared: list[Path], out_png: Path, window: int = 5) -> dict:
    """Total reward per episode against joint env steps: every independent and shared seed, smoothed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mmots.marl.report import read_episodes, rolling_mean

    fig, ax = plt.subplots(figsize=(7.5, 4.2), dpi=120)
    summary: dict = {}
    for label, runs, color in (("independent (MAISAC)", independent, "C0"), (SHARED_LABEL, shared, "C3")):
        finals = []
        for k, run in enumerate(runs):
            d = read_episodes(run / "episodes.csv")
            seed = json.loads((run / "config.json").read_text()).get("seed", k)
            ax.plot(d["num_timesteps"], d["total_reward"], color=color, lw=0.5, alpha=0.25)
            ax.plot(
                d["num_timesteps"],
                rolling_mean(d["total_reward"], window),
                color=color,
                lw=1.6,
                alpha=0.9,
                label=f"{label}, {len(runs)} seed(s)" if k == 0 else f"_seed {seed}",
            )
            finals.append(
                {
                    "seed": seed,
                    "episodes": len(d["total_reward"]),
                    "joint_steps": int(d["num_timesteps"][-1]),
                    "best_total_reward": float(d["total_reward"].max()),
                    f"last_{window}_mean": float(rolling_mean(d["total_reward"], window)[-1]),
                }
            )
        summary[label] = finals
    ax.set_xlabel("joint environment steps")
    ax.set_ylabel("total reward of the 2 pursuers per episode")
    ax.set_title(
        f"Stage 1: shared vs independent SAC (thin: raw; thick: {window}-episode mean; one line per seed)"
    )
    ax.title.set_fontsize(9)
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png)
    plt.close(fig)
    return summary


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--shared-evals", required=True, help="comma-separated mmots-evaluate output dirs")
    p.add_argument("--shared-runs", required=True, help="comma-separated train-sac --sharing shared dirs")
    p.add_argument("--cells", default=str(ROOT / "results" / "cells.csv"), help="committed cells.csv")
    p.add_argument(
        "--independent-runs",
        default=",".join(str(d) for d in sorted((ROOT / "results" / "models").glob("sac-experts-seed*"))),
        help="comma-separated independent train-sac dirs (default: results/models/sac-experts-seed*)",
    )
    p.add_argument("--out", required=True, help="output directory")
    args = p.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    split = lambda s: [Path(x) for x in s.split(",") if x]  # noqa: E731
    md, table_csv, _ = build_table(Path(args.cells), split(args.shared_evals))
    (out / "table.md").write_text(md)
    (out / "table.csv").write_text(table_csv)
    curves = plot_curves(
        split(args.independent_runs), split(args.shared_runs), out / "fig4_shared_vs_independent.png"
    )
    (out / "curves.json").write_text(json.dumps(curves, indent=1))
    print(md)
    print(json.dumps(curves, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
