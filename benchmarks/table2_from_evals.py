"""Assemble Table 2 and the figures from separate ``mmots evaluate`` runs (one directory per policy).

    python benchmarks/table2_from_evals.py --evals runs/eval/maidt runs/eval/bc ... --out runs/table2 \
        [--stage1 runs/stage1] [--dt-model runs/models/maidt_seed0] [--featured MAIDT]

``mmots reproduce`` writes the same files for a whole pipeline run; this script is for policies that were
trained and evaluated step by step.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from mmots.eval import figures
from mmots.eval.grid import GridResult
from mmots.eval.tables import write_table2


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--evals", nargs="+", required=True, help="output directories of `mmots evaluate`")
    p.add_argument("--out", required=True, help="where table2.md/.csv and the figures go")
    p.add_argument("--stage1", help="stage-1 results folder with seed*/episodes.csv (Fig. 4)")
    p.add_argument("--dt-model", help="a trained MAIDT model directory with log_history.json (Fig. 5)")
    p.add_argument("--featured", default=None, help="policy name shown in Figs. 6 and 7 (default: the first)")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = [GridResult.load(d) for d in args.evals]
    rows = [r for res in results for r in res.rows()]
    write_table2(rows, out)
    figures.fig8_success_bars(rows, out / "fig8_success_rate.png")
    if args.stage1:
        csvs = sorted(Path(args.stage1).glob("seed*/episodes.csv"))
        if csvs:
            figures.fig4_sac_returns(csvs, out / "fig4_sac_returns.png")
    if args.dt_model and (Path(args.dt_model) / "log_history.json").is_file():
        history = json.loads((Path(args.dt_model) / "log_history.json").read_text())
        figures.fig5_dt_loss(history, out / "fig5_dt_loss.png")
    featured = next((r for r in results if r.policy == args.featured), results[0])
    cell = max(featured.cells, key=lambda c: (c.capture_distance_m, c.n_pursuers))
    label = f"{featured.policy}, {cell.capture_distance_m:g} m, {cell.n_pursuers} pursuers"
    if cell.sample is not None:
        figures.fig6_trajectory(
            cell.sample,
            featured.grid.protocol.arena_config(cell.capture_distance_m, cell.n_pursuers),
            out / "fig6_trajectory.png",
            title=f"Fig. 6 — one evaluation episode ({label})",
        )
    figures.fig7_per_uav_returns(
        [o.returns for o in cell.outcomes],
        out / "fig7_per_uav_returns.png",
        title=f"Fig. 7 — return of each UAV over the evaluation episodes ({label})",
    )
    print(f"wrote {out}/table2.md, table2.csv and the figures")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
