"""The README's results summary, generated from a Table 2 CSV: the 9 ``avoid`` cells against the paper.

    python benchmarks/readme_table.py [--table results/table2.csv]            # print the block
    python benchmarks/readme_table.py --readme README.md --write              # replace it in the README
    python benchmarks/readme_table.py --readme README.md --check              # exit 1 if it is out of date

It also writes the paragraph under it that says where the shipped ``default`` flight falls short: the
``flee`` rows (cells below the paper, clean-capture range, what the lost pursuers hit) and the cluttered
layouts' rows (success and obstacle-hit ranges), between :data:`SHORT_START` and :data:`SHORT_END`, so that no
number of either block is typed by hand (``tests/test_readme.py`` checks both against ``results/table2.csv``).

The block is a Markdown table with one row per cell of Table 2 (capture distance 6/7/8 m x 2/3/4 pursuers,
the ``avoid`` evader, the Fig. 6 starts, the default obstacle layout): the paper's MMOTS (mean ± std as
printed in its Table 2), then for each of :data:`POLICIES` the success rate (mean ± std over the pipeline
seeds) and the clean-capture rate (captured with every pursuer intact, mean over the seeds). A policy or a
clean-capture column that the CSV does not have is shown as "—", so the block can be made from a table of
any version. The README holds it between :data:`START` and :data:`END`; ``--write`` replaces only what lies
between them.
"""

from __future__ import annotations

import argparse
import csv
import os
import stat
import sys
import tempfile
from pathlib import Path

#: the README's markers around the generated block
START, END = "<!-- table2:start -->", "<!-- table2:end -->"
#: the markers around the generated paragraph on where ``default`` falls short
SHORT_START, SHORT_END = "<!-- shortfall:start -->", "<!-- shortfall:end -->"
#: the cluttered layouts the shortfall paragraph covers
CLUTTERED = ("cluttered", "cluttered_random")
#: (column prefix in table2.csv, heading): the shipped flight, then the team MAIDT
POLICIES = (("default", "`default`"), ("dt-team", "MAIDT"))
#: the cells shown, in order: (capture distance in m, pursuers)
CELLS = tuple((d, n) for d in (6, 7, 8) for n in (2, 3, 4))
DASH = "—"
ROOT = Path(__file__).resolve().parents[1]


def _num(row: dict[str, str], column: str) -> float | None:
    """The float in ``column`` of ``row``; None where the column is missing or empty."""
    text = (row.get(column) or "").strip()
    return float(text) if text else None


def _mean_std(row: dict[str, str], prefix: str) -> str:
    mean, std = _num(row, f"{prefix}_mean_pct"), _num(row, f"{prefix}_std_pct")
    if mean is None:
        return DASH
    return f"{mean:.1f}" if std is None else f"{mean:.1f} ± {std:.1f}"


def _cell_rows(
    table: Path, evader: str = "avoid", layout: str = "default"
) -> dict[tuple[int, int], dict[str, str]]:
    """The ``evader`` rows of Table 2's cells on ``layout`` (Fig. 6 starts), keyed by (distance, pursuers)."""
    with open(table, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    found: dict[tuple[int, int], dict[str, str]] = {}
    for row in rows:
        if row.get("evader") != evader or (row.get("layout") or "default") != layout:
            continue
        if row.get("start", "fig6") != "fig6":
            continue
        key = (round(float(row["capture_distance_m"])), int(row["n_pursuers"]))
        if key in found:
            raise ValueError(f"table: two {evader} rows on {layout} for cell {key} in {table}")
        found[key] = row
    missing = [c for c in CELLS if c not in found]
    if missing:
        raise ValueError(f"table: no {evader} row on {layout} for cells {missing} in {table}")
    return found


def table2_block(table: str | os.PathLike[str]) -> str:
    """The Markdown table of the README's results summary, made from the Table 2 CSV ``table``."""
    rows = _cell_rows(Path(table))
    head = ["capture distance (m)", "pursuers", "paper MMOTS"]
    for _, name in POLICIES:
        head += [f"{name}: success", f"{name}: clean capture"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for d, n in CELLS:
        row = rows[(d, n)]
        cells = [str(d), str(n), _mean_std(row, "paper")]
        for prefix, _ in POLICIES:
            clean = _num(row, f"{prefix}_clean_capture_mean_pct")
            cells += [_mean_std(row, prefix), DASH if clean is None else f"{clean:.1f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _span(values: list[float], unit: str = " %", digits: int = 0) -> str:
    lo, hi = min(values), max(values)
    return (
        f"{lo:.{digits}f}{unit}"
        if f"{lo:.{digits}f}" == f"{hi:.{digits}f}"
        else f"{lo:.{digits}f}–{hi:.{digits}f}{unit}"
    )


def _seeds(n: int) -> str:
    return f"{n} pipeline seed" + ("s" if n != 1 else "")


def _need(row: dict[str, str], column: str) -> float:
    value = _num(row, column)
    if value is None:
        raise ValueError(f"table: column {column!r} is empty for a {row.get('evader')} row")
    return value


def shortfall_block(table: str | os.PathLike[str], policy: str = "default") -> str:
    """The paragraph on where ``policy`` falls short, made from the Table 2 CSV ``table``: its ``flee`` rows
    against the paper and its cluttered layouts' rows."""
    flee = _cell_rows(Path(table), "flee")
    seeds = min(int(_need(r, f"{policy}_seeds")) for r in flee.values())
    episodes = min(int(_need(r, f"{policy}_episodes")) for r in flee.values()) // seeds
    below = {c: _need(r, "paper_mean_pct") - _need(r, f"{policy}_mean_pct") for c, r in flee.items()}
    below = {c: v for c, v in below.items() if v > 0}
    clean = [_need(r, f"{policy}_clean_capture_mean_pct") for r in flee.values()]
    lost = {
        cause: max(_need(r, f"{policy}_{cause}_lost_mean") for r in flee.values())
        for cause in ("obstacle", "uav", "wall")
    }
    if below:
        where = ", ".join(f"{d} m × {n}" for d, n in sorted(below))
        short = f"it is below the paper in {len(below)} of 9 cells ({where}) by {_span(list(below.values()), ' points', 1)}"
    else:
        short = "it is at or above the paper in all 9 cells"
    text = (
        f"Against the `flee` evader ({_seeds(seeds)} × {episodes} episodes per cell) {short}, "
        f"and it captures cleanly in only {_span(clean)} of the games; the most pursuers lost per game in a cell: "
        f"{lost['obstacle']:.2f} to obstacles, {lost['uav']:.2f} to teammates, {lost['wall']:.2f} to walls."
    )
    success: list[float] = []
    hits: list[float] = []
    counts: list[int] = []
    for layout in CLUTTERED:
        rows = _cell_rows(Path(table), "avoid", layout)
        counts += [int(_need(r, f"{policy}_seeds")) for r in rows.values()]
        success += [_need(r, f"{policy}_mean_pct") for r in rows.values()]
        hits += [_need(r, f"{policy}_obstacle_collision_rate_pct") for r in rows.values()]
    text += (
        f" On the cluttered layouts ({', '.join(f'`{x}`' for x in CLUTTERED)}, `avoid`, {_seeds(min(counts))}) "
        "it captures in "
        f"{_span(success)} of the games and a pursuer hits an obstacle in {_span(hits)} of them."
    )
    return text + "\n"


def replace_block(text: str, block: str, start: str = START, end: str = END) -> str:
    """``text`` with what lies between ``start`` and ``end`` (:data:`START`, :data:`END`) replaced by ``block``."""
    if text.count(start) != 1 or text.count(end) != 1 or text.index(start) > text.index(end):
        raise ValueError(f"readme: expected one {start} followed by one {end}")
    head, rest = text.split(start)
    _, tail = rest.split(end)
    return f"{head}{start}\n{block}{end}{tail}"


def regenerate(text: str, table: str | os.PathLike[str]) -> str:
    """``text`` (a README) with both generated blocks made anew from ``table``; the shortfall paragraph only
    where the README has its markers."""
    text = replace_block(text, table2_block(table))
    if SHORT_START in text or SHORT_END in text:
        text = replace_block(text, shortfall_block(table), SHORT_START, SHORT_END)
    return text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.split("\n\n", 2)[2])
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("--table", type=Path, default=ROOT / "results" / "table2.csv", help="the Table 2 CSV")
    parser.add_argument("--readme", type=Path, default=None, help="the README holding the markers")
    what = parser.add_mutually_exclusive_group()
    what.add_argument("--write", action="store_true", help="replace the block in --readme")
    what.add_argument("--check", action="store_true", help="exit 1 if --readme's block differs")
    args = parser.parse_args(argv)
    if (args.write or args.check) and args.readme is None:
        parser.error("--write and --check need --readme")
    block = table2_block(args.table)
    if args.readme is None:
        sys.stdout.write(block)
        return 0
    text = args.readme.read_text(encoding="utf-8")
    new = regenerate(text, args.table)
    if args.check:
        if new != text:
            print(
                f"{args.readme}: the results block differs from {args.table} "
                f"(python benchmarks/readme_table.py --readme {args.readme} --write)",
                file=sys.stderr,
            )
            return 1
        return 0
    if not args.write:
        sys.stdout.write(block)
        return 0
    if new != text:
        _write_beside(args.readme, new)
    return 0


def _write_beside(path: Path, text: str) -> None:
    """Replace ``path`` by ``text`` atomically (a temporary file beside it, then a rename), keeping its mode."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.chmod(tmp, stat.S_IMODE(path.stat().st_mode))
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


if __name__ == "__main__":
    sys.exit(main())
