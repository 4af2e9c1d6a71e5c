"""Table 2 as Markdown and CSV: the paper's MMOTS success rate beside ours, every policy as columns.

The input is the tidy list of per-cell rows that :func:`mmots.eval.grid.evaluate_grid` produces (one row
per policy x evader x start x pipeline seed x capture distance x team size). Rows of the same grid point
are combined over pipeline seeds with :func:`mmots.eval.metrics.summarize_seeds`: each table cell shows the
mean ± standard deviation of the per-seed success rates and the Wilson 95 % interval of the pooled episodes.
A second table beside it shows the same cells' clean-capture rate (captured with every pursuer intact) and
the pursuers lost per episode: a capture that cost UAVs is not the same result as one that did not.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from mmots._fs import atomic_write_text
from mmots.eval.metrics import CellMetrics, SeedSummary, summarize_seeds
from mmots.registry import EVADER_BEHAVIOURS, PIPELINE_POLICIES

#: the paper's Table 2 (MMOTS success rate, %): (capture distance m, pursuers) -> (mean, std)
PAPER_TABLE2: dict[tuple[float, int], tuple[float, float]] = {
    (6.0, 2): (70.6, 6.7),
    (6.0, 3): (76.2, 5.2),
    (6.0, 4): (80.7, 3.7),
    (7.0, 2): (75.4, 6.7),
    (7.0, 3): (79.8, 4.5),
    (7.0, 4): (83.9, 3.1),
    (8.0, 2): (83.8, 4.6),
    (8.0, 3): (85.1, 2.8),
    (8.0, 4): (88.9, 2.4),
}

_CELL_FIELDS = [f.name for f in dataclasses.fields(CellMetrics)]


def policy_label(policy: str) -> str:
    """Display name of a policy key: its :data:`mmots.registry.PIPELINE_POLICIES` label (``"dt"`` -> ``"MAIDT"``);
    other keys are shown as they are."""
    return PIPELINE_POLICIES.get(policy).label if policy in PIPELINE_POLICIES else policy


def policy_order(policies: Iterable[str]) -> list[str]:
    """The policies in table order: the pipeline policies as registered (MAIDT, BC, SAC experts, scripted,
    ...), then others by name."""
    known = PIPELINE_POLICIES.names()
    return sorted(set(policies), key=lambda p: (known.index(p) if p in known else len(known), p))


#: the obstacle layout of a row that names none: Table 2's own (``obstacle_layouts/default.json``)
DEFAULT_LAYOUT = "default"


def row_layout(row: Mapping[str, Any]) -> str:
    """The obstacle layout a cell row was flown on (``layout``; rows without one are Table 2's own)."""
    return str(row.get("layout") or DEFAULT_LAYOUT)


def summarize_rows(rows: Sequence[Mapping[str, Any]]) -> dict[tuple, dict[str, SeedSummary]]:
    """Group per-seed cell rows into ``{(evader, start, capture_distance_m, n_pursuers, layout): {policy:
    summary}}``: Table 2's layout first, then the extra layouts (the cluttered rows) in the order they come."""
    groups: dict[tuple, dict[str, list[CellMetrics]]] = {}
    for row in rows:
        layout = row_layout(row)
        key = (row["evader"], row["start"], float(row["capture_distance_m"]), int(row["n_pursuers"]), layout)
        cell = CellMetrics(**{f: row[f] for f in _CELL_FIELDS if f in row})  # older rows lack new fields
        groups.setdefault(key, {}).setdefault(row["policy"], []).append(cell)
    evaders = EVADER_BEHAVIOURS.names()  # registration order: avoid, flee, static, then plugins
    rank = {e: i for i, e in enumerate(evaders)}
    layouts = list(dict.fromkeys([DEFAULT_LAYOUT, *(k[4] for k in groups)]))
    ordered = sorted(
        groups, key=lambda k: (layouts.index(k[4]), rank.get(k[0], len(evaders)), k[0], k[1], k[2], k[3])
    )
    return {k: {p: summarize_seeds(c) for p, c in groups[k].items()} for k in ordered}


def _has_layouts(summary: Mapping[tuple, Any]) -> bool:
    """Whether a table shows extra layouts: then it has a ``layout`` column and the obstacle/wall rates."""
    return any(k[4] != DEFAULT_LAYOUT for k in summary)


def _pct(x: float) -> str:
    return "—" if x is None or math.isnan(x) else f"{100 * x:.1f}"


def _cell_text(s: SeedSummary | None) -> str:
    if s is None:
        return "—"
    spread = f" ± {100 * s.success_std:.1f}" if s.seeds > 1 else ""
    return f"{100 * s.success_mean:.1f}{spread} [{_pct(s.pooled_wilson_low)}, {_pct(s.pooled_wilson_high)}]"


def _clean_text(s: SeedSummary | None) -> str:
    if s is None or math.isnan(s.clean_mean):
        return "—"
    spread = f" ± {100 * s.clean_std:.1f}" if s.seeds > 1 else ""
    return (
        f"{100 * s.clean_mean:.1f}{spread} [{_pct(s.clean_wilson_low)}, {_pct(s.clean_wilson_high)}]"
        f" ({s.pursuers_lost_mean:.2f} lost)"
    )


#: the title of the losses table (:func:`table2_markdown` with ``clean=True``)
LOSSES_TITLE = "Table 2, losses — clean-capture rate (%: captured with every pursuer intact) and pursuers lost per episode"


def table2_markdown(
    rows: Sequence[Mapping[str, Any]],
    title: str = "Table 2 — pursuit success rate (%)",
    *,
    clean: bool = False,
) -> str:
    """One Markdown table: one line per evader x start x capture distance x team size (x obstacle layout,
    when rows of extra layouts are given: a ``layout`` column after ``evader``; the paper measured none of
    them, so their paper column is "—"). ``clean=False``: the success rate; ``clean=True``: the clean-capture
    rate and the pursuers lost per episode of the same cells."""
    summary = summarize_rows(rows)
    layouts = _has_layouts(summary)
    policies = policy_order(p for per in summary.values() for p in per)
    head = [
        "evader",
        *(["layout"] if layouts else []),
        "start",
        "capture distance (m)",
        "pursuers",
        "paper MMOTS",
    ]
    head += [policy_label(p) for p in policies]
    # the MAIDT set against the paper: the first registered policy marked so (the default MAIDT, one model per
    # team size, then the paper-literal one) that the table holds
    main = next(
        (p for p in PIPELINE_POLICIES.names() if p in policies and PIPELINE_POLICIES.get(p).versus_paper),
        None,
    )
    if main and not clean:
        head.append("MAIDT − paper (pts)")
    lines = [f"### {title}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    seeds = 0
    episodes: dict[str, set[int]] = {}  # evader -> episodes per cell and seed
    for (evader, start, cd, n, layout), per in summary.items():
        paper = PAPER_TABLE2.get((cd, n)) if layout == DEFAULT_LAYOUT else None
        cells = [evader, *([layout] if layouts else []), start, f"{cd:g}", str(n)]
        cells.append(f"{paper[0]:.1f} ± {paper[1]:.1f}" if paper else "—")
        cells += [(_clean_text if clean else _cell_text)(per.get(p)) for p in policies]
        if main and not clean:
            dt = per.get(main)
            cells.append(f"{100 * dt.success_mean - paper[0]:+.1f}" if dt and paper else "—")
        lines.append("| " + " | ".join(cells) + " |")
        for s in per.values():
            seeds = max(seeds, s.seeds)
            what = evader if layout == DEFAULT_LAYOUT else f"{layout} layout"
            episodes.setdefault(what, set()).add(s.episodes // max(s.seeds, 1))
    counts = ", ".join(
        f"{'/'.join(map(str, sorted(v)))} ({e}{'' if e.endswith(' layout') else ' evader'})"
        for e, v in episodes.items()
    )
    if clean:
        lines += [
            "",
            f"Ours: mean ± std of the clean-capture rate over {seeds} pipeline seed(s) [Wilson 95 % interval "
            "of the pooled episodes] (pursuers lost per episode, pooled, every cause). The paper's column is "
            "its success rate: it reports no losses.",
            "",
        ]
        return "\n".join(lines)
    lines += [
        "",
        f"Ours: mean ± std of the success rate over {seeds} pipeline seed(s) "
        "[Wilson 95 % interval of the pooled episodes]; episodes per cell and seed: "
        f"{counts}. Every policy is flown on the same seeded episodes. "
        "Paper: MMOTS (MAIDT), mean ± std as printed in its Table 2."
        + (f" MAIDT − paper: the {policy_label(main)} column's mean minus the paper's." if main else ""),
        "",
    ]
    return "\n".join(lines)


def table2_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """The CSV table (percent): the paper's mean and std, then mean/std/Wilson/n of every policy (with rows of
    extra layouts: a ``layout`` column after ``evader`` and each policy's obstacle and wall collision rates)."""
    summary = summarize_rows(rows)
    layouts = _has_layouts(summary)
    policies = policy_order(p for per in summary.values() for p in per)
    head = ["evader", *(["layout"] if layouts else []), "start", "capture_distance_m", "n_pursuers"]
    head += ["paper_mean_pct", "paper_std_pct"]
    stats: tuple[str, ...] = (
        "mean_pct",
        "std_pct",
        "wilson_low_pct",
        "wilson_high_pct",
        "episodes",
        "seeds",
        "time_to_capture_s",
        "collision_rate_pct",
        "timeout_rate_pct",
        "uav_collision_rate_pct",
        "clean_capture_mean_pct",
        "clean_capture_std_pct",
        "clean_capture_wilson_low_pct",
        "clean_capture_wilson_high_pct",
        "pursuers_lost_mean",
        "uav_lost_mean",
        "obstacle_lost_mean",
        "wall_lost_mean",
    )
    if layouts:
        stats += ("obstacle_collision_rate_pct", "wall_collision_rate_pct")
    head += [f"{p}_{s}" for p in policies for s in stats]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(head)
    for (evader, start, cd, n, layout), per in summary.items():
        paper = (
            PAPER_TABLE2.get((cd, n), (math.nan, math.nan)) if layout == DEFAULT_LAYOUT else (math.nan,) * 2
        )
        line: list[Any] = [evader, *([layout] if layouts else []), start, f"{cd:g}", n, paper[0], paper[1]]
        for p in policies:
            s = per.get(p)
            if s is None:
                line += [""] * len(stats)
                continue
            line += [
                round(100 * s.success_mean, 2),
                round(100 * s.success_std, 2),
                round(100 * s.pooled_wilson_low, 2),
                round(100 * s.pooled_wilson_high, 2),
                s.episodes,
                s.seeds,
                "" if math.isnan(s.mean_time_to_capture_s) else round(s.mean_time_to_capture_s, 2),
                round(100 * s.collision_rate, 2),
                round(100 * s.timeout_rate, 2),
                "" if math.isnan(s.uav_collision_rate) else round(100 * s.uav_collision_rate, 2),
                *(
                    "" if math.isnan(v) else round(100 * v, 2)
                    for v in (s.clean_mean, s.clean_std, s.clean_wilson_low, s.clean_wilson_high)
                ),
                *(
                    "" if math.isnan(v) else round(v, 3)
                    for v in (s.pursuers_lost_mean, s.uav_lost_mean, s.obstacle_lost_mean, s.wall_lost_mean)
                ),
            ]
            if layouts:
                line += [
                    "" if math.isnan(r) else round(100 * r, 2)
                    for r in (s.obstacle_collision_rate, s.wall_collision_rate)
                ]
        w.writerow(line)
    return buf.getvalue()


def write_table2(rows: Sequence[Mapping[str, Any]], out_dir: str | Path) -> tuple[Path, Path]:
    """Write ``out_dir/table2.md`` (the success table, then the losses table) and ``out_dir/table2.csv``
    atomically; returns both paths."""
    out = Path(out_dir)
    md, cs = out / "table2.md", out / "table2.csv"
    atomic_write_text(md, table2_markdown(rows) + "\n" + table2_markdown(rows, LOSSES_TITLE, clean=True))
    atomic_write_text(cs, table2_csv(rows))
    return md, cs
