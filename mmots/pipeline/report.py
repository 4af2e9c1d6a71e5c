"""What a finished reproduce run writes: ``table2.md``/``table2.csv``, ``cells.csv``, the figures
``fig4_sac_returns.png`` .. ``fig8_success_rate.png``, ``report.html`` and ``run.json`` (configuration, git
commit, library versions, machine, wall-clock per stage).
"""

from __future__ import annotations

import csv
import io
import os
import platform
import re
import subprocess
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from mmots._fs import atomic_write_json, atomic_write_text
from mmots._util import library_versions
from mmots.envs.config import DEFAULT_EVADER
from mmots.eval.grid import FIGURE_CELL, GridResult
from mmots.eval.tables import policy_label, write_table2
from mmots.pipeline import scheduler
from mmots.pipeline.cache import StageRun
from mmots.pipeline.profiles import Profile


def write_report(
    out: Path,
    prof: Profile,
    rows: Sequence[Mapping[str, Any]],
    results: Sequence[GridResult],
    runs: Sequence[StageRun],
    wall_s: float,
    layout_rows: Sequence[Mapping[str, Any]] = (),
) -> dict[str, Path]:
    """Write the tables, the figures and ``run.json`` of a finished pipeline. ``layout_rows`` (the cells of
    the extra layouts, each naming its ``layout``) are Table 2's extra rows; the figures and ``cells.csv``
    hold Table 2's own layout only."""
    from mmots.eval import figures

    files: dict[str, Path] = {}
    files["table2_md"], files["table2_csv"] = write_table2([*rows, *layout_rows], out)
    files["cells_csv"] = write_rows(out / "cells.csv", rows)

    sac_runs = [r for r in runs if r.name == "sac"]
    from mmots.dt.model import training_history
    from mmots.marl.outputs import episodes_csv

    csvs = [p for r in sac_runs if (p := episodes_csv(r.artefact)) is not None]
    if csvs:
        files["fig4"] = figures.fig4_sac_returns(csvs, out / "fig4_sac_returns.png")
    # Fig. 5 is the paper's "MAIDT model when the target distance is 8 m and the number of PUAVs is 4": the
    # largest team's model of the default MAIDT when there is one, else the paper-literal MAIDT
    team_runs = [r for r in runs if r.name == "team_dt"]
    dt_runs = [r for r in runs if r.name == "dt"]
    history: list[dict[str, Any]] = []
    if team_runs:
        from mmots.dt.team import read_team, team_member_dir

        largest = max(read_team(team_runs[0].artefact)["team_sizes"])
        history = training_history(team_member_dir(team_runs[0].artefact, largest))
    elif dt_runs:
        history = training_history(dt_runs[0].artefact)
    if history:
        files["fig5"] = figures.fig5_dt_loss(history, out / "fig5_dt_loss.png")
    # Figs. 6 and 7 show MAIDT (the paper's subject) on the paper's example cell, else the first policy.
    featured = _featured(results, prof)
    if featured is not None:
        cell = featured.cell(*FIGURE_CELL) if FIGURE_CELL in _cells(featured) else featured.cells[-1]
        label = f"{policy_label(featured.policy)}, {cell.capture_distance_m:g} m, {cell.n_pursuers} pursuers, seed {featured.pipeline_seed}"
        if cell.sample is not None:
            files["fig6"] = figures.fig6_trajectory(
                cell.sample,
                featured.grid.protocol.arena_config(cell.capture_distance_m, cell.n_pursuers),
                out / "fig6_trajectory.png",
                title=f"Fig. 6 — one evaluation episode ({label})",
            )
        files["fig7"] = figures.fig7_per_uav_returns(
            [o.returns for o in cell.outcomes],
            out / "fig7_per_uav_returns.png",
            title=f"Fig. 7 — return of each UAV over the evaluation episodes ({label})",
        )
    files["fig8"] = figures.fig8_success_bars(rows, out / "fig8_success_rate.png")
    files["run_json"] = atomic_write_json(out / "run.json", run_info(prof, runs, wall_s))
    from mmots.eval.report import ANIMATION_NAME, write_html_report

    files["report"] = write_html_report(out, results, prof.policies)  # report.html + fig6_trajectory.gif
    if (out / ANIMATION_NAME).is_file():
        files["animation"] = out / ANIMATION_NAME  # so that "wrote ..." names it too
    return files


def write_rows(path: Path, rows: Sequence[Mapping[str, Any]]) -> Path:
    """The tidy per-seed cell rows as a CSV file."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return atomic_write_text(path, buf.getvalue())


def _cells(result: GridResult) -> set[tuple[float, int]]:
    return {(c.capture_distance_m, c.n_pursuers) for c in result.cells}


def _featured(results: Sequence[GridResult], prof: Profile) -> GridResult | None:
    default = [r for r in results if r.grid.protocol.evader == DEFAULT_EVADER]
    for policy in prof.policies:
        for r in default:
            if r.policy == policy:
                return r
    return default[0] if default else None


def _git_commit(here: Path | None = None) -> str:
    """The commit of the code that runs, for ``run.json``: ``git rev-parse HEAD`` (``-dirty`` with local
    changes); outside a checkout (a ``git archive`` export or a forge's source tarball) the commit that
    ``export-subst`` wrote into ``mmots/_git_archival.txt``, marked ``-archive`` (local changes are not
    checked there); else ``unknown``."""
    here = here or Path(__file__).resolve().parents[1]
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=10
        )
        if out.returncode == 0:
            dirty = subprocess.run(
                ["git", "status", "--porcelain"], cwd=here, capture_output=True, text=True, timeout=10
            )
            changed = dirty.returncode == 0 and dirty.stdout.strip()
            return out.stdout.strip() + ("-dirty" if changed else "")
    except (OSError, subprocess.SubprocessError):
        pass
    try:
        node = (here / "_git_archival.txt").read_text().partition("node:")[2].strip()
    except OSError:
        return "unknown"
    return f"{node}-archive" if re.fullmatch(r"[0-9a-f]{40}", node) else "unknown"


def _default_devices() -> str:
    """run.json's ``device`` of a run given no ``--device``: each stage's default, and what ``auto`` picked."""
    from mmots._util import resolve_device

    return f"stage defaults (stage 1 and flight: cpu; DT/BC training: auto, here {resolve_device('auto')})"


def run_info(prof: Profile, runs: Sequence[StageRun], wall_s: float) -> dict[str, Any]:
    """The content of ``run.json``."""
    return {
        "profile": prof.to_dict(),
        "git_commit": _git_commit(),
        "versions": library_versions(),
        "stage_key_version": scheduler.STAGE_KEY_VERSION,
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(),
            "hostname": platform.node(),
        },
        "wall_s": wall_s,
        "device": os.environ.get("MMOTS_DEVICE") or _default_devices(),
        "stages": [
            {"stage": r.name, "dir": r.root.name, "cached": r.cached, "seconds": r.seconds, "node": r.node}
            for r in runs
        ],
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
