"""An HTML page of a finished ``reproduce`` run: ``OUT/report.html``.

It shows what the run wrote beside it — Table 2 (``table2.md``), the figures (``fig4_*.png`` ..
``fig8_*.png``), one animated evaluation episode (``fig6_trajectory.gif``, the episode of Fig. 6) and a
summary of ``run.json`` (profile, stages and their wall-clock, commit, versions, machine) — through relative
links only: no script, no stylesheet or font from the network, so the folder can be moved, zipped or opened
offline as it is. A run whose protocol is not the paper's (shorter episodes, fewer episodes or seeds, as
the smoke and quick profiles) says so above its table: such a table checks the plumbing, not the result.
"""

from __future__ import annotations

import html
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from mmots._fs import atomic_write_text
from mmots.envs.config import DEFAULT_EVADER
from mmots.eval.grid import FIGURE_CELL

#: the page and the animation it shows (names inside the run's folder)
REPORT_NAME = "report.html"
ANIMATION_NAME = "fig6_trajectory.gif"

#: ``(file, caption)`` of the figures, in the page's order; missing files are left out
FIGURES = (
    (
        "fig8_success_rate.png",
        "Fig. 8 — success rate per capture distance and team size, the paper beside ours",
    ),
    ("fig6_trajectory.png", "Fig. 6 — one evaluation episode"),
    (ANIMATION_NAME, "the same episode, animated"),
    ("fig7_per_uav_returns.png", "Fig. 7 — the return of each UAV over the evaluation episodes of that cell"),
    ("fig4_sac_returns.png", "Fig. 4 — stage 1: the MAISAC return per pursuer and training episode"),
    ("fig5_dt_loss.png", "Fig. 5 — stage 2: the Decision Transformer's training and held-out loss"),
)

#: the paper's protocol, against which :func:`protocol_note` measures a profile
PAPER_PROTOCOL = {"eval_max_steps": 3000, "episodes": 100, "seeds": 3}

_STYLE = """
body { font-family: sans-serif; max-width: 70em; margin: 1em auto; padding: 0 1em; color: #222; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0 1em; }
th, td { border: 1px solid #bbb; padding: 0.2em 0.5em; text-align: right; }
th { background: #eee; }
.note { background: #fff4d6; border-left: 4px solid #e0a800; padding: 0.5em 1em; }
figure { margin: 1em 0 2em; }
figure img { max-width: 100%; border: 1px solid #ddd; }
code { background: #f3f3f3; padding: 0 0.2em; }
"""


def protocol_note(profile: Mapping[str, Any]) -> str | None:
    """Why a run's table is not the paper's result (``None`` when it follows the paper's protocol).

    ``profile`` is ``run.json``'s ``profile`` (:meth:`mmots.pipeline.Profile.to_dict`).
    """
    short = []
    dt_s = float((profile.get("arena") or {}).get("dt", 0.5))
    steps = int(profile.get("eval_max_steps", PAPER_PROTOCOL["eval_max_steps"]))
    if steps < PAPER_PROTOCOL["eval_max_steps"]:
        short.append(
            f"every evaluation episode is cut at {steps} steps ({steps * dt_s:g} s) instead of the paper's 3000, "
            "so a pursuit still under way counts as a failure (a timeout)"
        )
    episodes = int(profile.get("episodes", PAPER_PROTOCOL["episodes"]))
    if episodes < PAPER_PROTOCOL["episodes"]:
        short.append(f"{episodes} episodes per cell instead of 100 (see the wide Wilson intervals)")
    seeds = len(profile.get("seeds", ())) or PAPER_PROTOCOL["seeds"]
    if seeds < PAPER_PROTOCOL["seeds"]:
        short.append(f"{seeds} pipeline seed(s) instead of 3")
    sac = profile.get("sac", {}) or {}
    if "timesteps" in sac and int(sac["timesteps"]) < 100_000:
        short.append(f"stage 1 trains for {int(sac['timesteps']):,} joint steps instead of the full 100,000")
    if not short:
        return None
    return (
        f"The {profile.get('name', 'this')} profile is a plumbing check, not a reproduction: "
        + "; ".join(short)
        + ". Its numbers show that every stage ran, not how well MAIDT flies; the full profile's table is "
        "results/table2.md."
    )


def _markdown_to_html(text: str) -> str:
    """The Markdown of ``table2.md`` (``###`` headings, one pipe table, paragraphs) as HTML."""
    out: list[str] = []
    table: list[list[str]] = []

    def flush() -> None:
        if not table:
            return
        head, *body = table
        out.append("<table>")
        out.append("<tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in head) + "</tr>")
        for row in body:
            out.append("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>")
        out.append("</table>")
        table.clear()

    for line in text.splitlines():
        s = line.strip()
        if s.startswith("|"):
            cells = [c.strip() for c in s.strip("|").split("|")]
            if not all(set(c) <= set("-: ") for c in cells):  # not the |---| rule
                table.append(cells)
            continue
        flush()
        if s.startswith("#"):
            level = min(len(s) - len(s.lstrip("#")), 4)
            out.append(f"<h{level}>{html.escape(s.lstrip('#').strip())}</h{level}>")
        elif s:
            out.append(f"<p>{html.escape(s)}</p>")
    flush()
    return "\n".join(out)


def _featured_sample(results: Sequence[Any], policies: Sequence[str]) -> tuple[Any, Any, str] | None:
    """``(record, arena_config, label)`` of the episode Fig. 6 shows: the first of ``policies`` flown against
    the default ``avoid`` evader, on :data:`~mmots.eval.grid.FIGURE_CELL` (else its last cell)."""
    default = [r for r in results if r.grid.protocol.evader == DEFAULT_EVADER]
    ranked = sorted(
        default, key=lambda r: policies.index(r.policy) if r.policy in policies else len(policies)
    )
    for result in ranked[:1]:
        cells = {(c.capture_distance_m, c.n_pursuers): c for c in result.cells}
        cell = cells.get(FIGURE_CELL, result.cells[-1] if result.cells else None)
        if cell is not None and cell.sample is not None:
            from mmots.eval.tables import policy_label

            label = (
                f"{policy_label(result.policy)}, {cell.capture_distance_m:g} m, {cell.n_pursuers} pursuers, "
                f"seed {result.pipeline_seed}"
            )
            return (
                cell.sample,
                result.grid.protocol.arena_config(cell.capture_distance_m, cell.n_pursuers),
                label,
            )
    return None


def _stage_device(stage_dir: Path) -> str:
    """The device a cached stage ran on, as its artefact's ``manifest.json`` records it (``""``: not recorded,
    e.g. a grid: flights run on ``--device``, else the CPU)."""
    try:
        artefact = json.loads((stage_dir / "stage.json").read_text())["artefact"]
        manifest = json.loads((stage_dir / str(artefact) / "manifest.json").read_text())
    except (OSError, ValueError, KeyError, TypeError):
        return ""
    return str(manifest.get("device", "")) if isinstance(manifest, dict) else ""


def _run_summary(run: Mapping[str, Any], out: Path) -> str:
    profile = run.get("profile", {})
    facts = [
        ("profile", profile.get("name", "?")),
        ("pipeline seeds", ", ".join(map(str, profile.get("seeds", ())))),
        ("policies", ", ".join(profile.get("policies", ()))),
        (
            "evaluation",
            f"{profile.get('episodes', '?')} episodes per cell of at most {profile.get('eval_max_steps', '?')} "
            f"steps, {profile.get('start', '?')} starts",
        ),
        ("wall-clock", f"{float(run.get('wall_s', float('nan'))):.0f} s"),
        ("git commit", run.get("git_commit", "?")),
        ("created", run.get("created", "?")),
        ("machine", ", ".join(f"{k} {v}" for k, v in run.get("machine", {}).items())),
        ("versions", ", ".join(f"{k} {v}" for k, v in run.get("versions", {}).items())),
    ]
    rows = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>" for k, v in facts)
    stages = run.get("stages", [])
    stage_rows = "".join(
        f"<tr><td>{html.escape(str(s.get('stage')))}</td><td><code>stages/{html.escape(str(s.get('dir')))}</code>"
        f"</td><td>{'cached' if s.get('cached') else 'run'}</td><td>{float(s.get('seconds', 0)):.1f}</td>"
        f"<td>{html.escape(_stage_device(out / 'stages' / str(s.get('dir'))))}</td></tr>"
        for s in stages
    )
    return (
        f'<table class="facts">{rows}</table>\n'
        f"<details open><summary>{len(stages)} stages (cache directory, seconds, device)</summary>"
        f"<table><tr><th>stage</th><th>directory</th><th>this run</th><th>seconds</th><th>device</th></tr>"
        f"{stage_rows}</table>"
        "</details>\n"
        '<p>The whole record: <a href="run.json">run.json</a>; every cell and seed: '
        '<a href="cells.csv">cells.csv</a>; the table as CSV: <a href="table2.csv">table2.csv</a>.</p>'
    )


def write_html_report(out_dir: str | Path, results: Sequence[Any] = (), policies: Sequence[str] = ()) -> Path:
    """Write ``OUT/report.html`` (and its animation ``fig6_trajectory.gif``) for the run in ``out_dir``.

    Reads ``table2.md`` and ``run.json`` from ``out_dir``; ``results`` (the run's
    :class:`~mmots.eval.grid.GridResult` objects) and ``policies`` (the profile's order) choose the animated
    episode, the one Fig. 6 draws. Returns the page's path.
    """
    from mmots.eval.figures import trajectory_gif

    out = Path(out_dir)
    run = json.loads((out / "run.json").read_text()) if (out / "run.json").is_file() else {}
    featured = _featured_sample(results, list(policies))
    if featured is not None:
        record, arena, label = featured
        trajectory_gif(record, arena, out / ANIMATION_NAME, title=label)
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>mmots reproduce — {html.escape(str(run.get('profile', {}).get('name', 'run')))}</title>",
        f"<style>{_STYLE}</style></head><body>",
        f"<h1>mmots reproduce: the {html.escape(str(run.get('profile', {}).get('name', '?')))} profile</h1>",
    ]
    note = protocol_note(run.get("profile", {})) if run else None
    if note:
        parts.append(f'<p class="note">{html.escape(note)}</p>')
    if (out / "table2.md").is_file():
        parts.append(_markdown_to_html((out / "table2.md").read_text()))
    parts.append("<h2>Figures</h2>")
    for name, caption in FIGURES:
        if (out / name).is_file():
            parts.append(
                f'<figure><a href="{name}"><img src="{name}" alt="{html.escape(caption)}"></a>'
                f"<figcaption>{html.escape(caption)}</figcaption></figure>"
            )
    if run:
        parts.append("<h2>The run</h2>")
        parts.append(_run_summary(run, out))
    parts.append("</body></html>\n")
    return atomic_write_text(out / REPORT_NAME, "\n".join(parts))
