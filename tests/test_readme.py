"""The README as a newcomer meets it: its code blocks run as written from a scratch directory, its results
block is what ``benchmarks/readme_table.py`` makes of ``results/table2.csv``, and it fits in 300 lines.

A fenced block is run unless the line above it is ``<!-- readme-test: not run: REASON -->``: ``python`` blocks
in a fresh interpreter, shell blocks command by command (only ``mmots ...`` commands are run here; any other
unmarked command fails the test, so a new long command must be marked with its reason).
"""

from __future__ import annotations

import importlib.util
import os
import re
import shlex
import stat
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
NOT_RUN = re.compile(r"<!-- readme-test: not run: (?P<reason>.+?) -->")
FENCE = re.compile(r"^```(?P<lang>[\w-]*)\n(?P<code>.*?)^```\n", flags=re.S | re.M)
SHELLS = ("bash", "sh", "shell", "console")


def _readme_table():
    spec = importlib.util.spec_from_file_location("readme_table", REPO / "benchmarks" / "readme_table.py")
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def readme_blocks() -> list[tuple[int, str, str, str | None]]:
    """Every fenced block of the README: (line number, language, code, the not-run reason or None)."""
    text = README.read_text(encoding="utf-8")
    blocks = []
    for m in FENCE.finditer(text):
        before = text[: m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        marked = NOT_RUN.fullmatch(before.strip())
        line = text.count("\n", 0, m.start()) + 1
        blocks.append((line, m.group("lang"), m.group("code"), marked.group("reason") if marked else None))
    return blocks


def _run_blocks(langs: tuple[str, ...]) -> list[tuple[int, str]]:
    return [(line, code) for line, lang, code, reason in readme_blocks() if lang in langs and reason is None]


def _env() -> dict[str, str]:
    """The environment of a reader's shell: the interpreter's scripts (``mmots``) on PATH, offline hub."""
    env = dict(os.environ, HF_HUB_OFFLINE="1")
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    return env


def test_the_readme_fits_in_300_lines():
    assert len(README.read_text(encoding="utf-8").splitlines()) <= 300


def test_every_block_is_run_or_says_why_not():
    blocks = readme_blocks()
    assert any(lang == "python" and reason is None for _, lang, _, reason in blocks)
    for line, lang, _, reason in blocks:
        assert lang, f"README.md line {line}: a fenced block names its language"
        assert reason is None or len(reason.strip()) > 10, f"README.md line {line}: the reason it is not run"


def test_the_setup_block_has_exactly_two_commands_and_ci_runs_the_second():
    """The first block holds the two set-up commands; ``.ci/run`` installs and tests exactly as command 2."""
    _, lang, code, reason = readme_blocks()[0]
    assert lang == "bash" and reason
    commands = [c for c in code.splitlines() if c.strip() and not c.lstrip().startswith("#")]
    assert len(commands) == 2, commands
    venv = "python3 -m venv .venv && . .venv/bin/activate && "
    assert all(c.startswith(venv) for c in commands), commands
    ci = (REPO / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    for step in commands[1][len(venv) :].split(" && "):
        assert step in ci, f".ci/run lacks the README's test step {step!r}"


@pytest.mark.parametrize(
    "line, code", _run_blocks(("python",)), ids=lambda v: f"line{v}" if isinstance(v, int) else ""
)
def test_a_python_block_runs_as_written_from_a_scratch_directory(line, code, tmp_path):
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=900
    )
    assert done.returncode == 0, f"README.md line {line}:\n{done.stdout}\n{done.stderr}"
    assert done.stdout.strip(), f"README.md line {line} prints nothing"
    assert not any(tmp_path.iterdir()), f"README.md line {line} wrote {sorted(tmp_path.iterdir())}"


@pytest.mark.parametrize(
    "line, code", _run_blocks(SHELLS), ids=lambda v: f"line{v}" if isinstance(v, int) else ""
)
def test_a_shell_block_runs_as_written_from_a_scratch_directory(line, code, tmp_path):
    commands = [
        c.split(" #")[0].strip() for c in code.splitlines() if c.strip() and not c.lstrip().startswith("#")
    ]
    assert commands
    for command in commands:
        argv = shlex.split(command)
        assert argv[0] == "mmots", (
            f"README.md line {line}: {command!r} is not run here; mark the block not run"
        )
        done = subprocess.run(argv, cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, f"README.md line {line}: {command}\n{done.stdout}\n{done.stderr}"
        assert done.stdout.strip(), f"README.md line {line}: {command} prints nothing"


def test_the_readme_links_name_files_of_the_checkout():
    text = README.read_text(encoding="utf-8")
    targets = re.findall(r"\]\(([^)#\s]+)\)", text)
    assert targets
    missing = [t for t in targets if "://" not in t and not (REPO / t).exists()]
    assert not missing


# --- the results block ------------------------------------------------------------------------------------


def test_the_readme_results_block_is_what_readme_table_makes_of_table2_csv():
    tool = _readme_table()
    text = README.read_text(encoding="utf-8")
    assert tool.replace_block(text, tool.table2_block(REPO / "results" / "table2.csv")) == text
    assert tool.main(["--readme", str(README), "--check"]) == 0


def test_the_readme_shortfall_paragraph_is_what_readme_table_makes_of_table2_csv():
    """Every number of the paragraph on where ``default`` falls short comes from ``results/table2.csv``."""
    tool = _readme_table()
    text = README.read_text(encoding="utf-8")
    block = tool.shortfall_block(REPO / "results" / "table2.csv")
    assert f"{tool.SHORT_START}\n{block}{tool.SHORT_END}" in text


def _flee_and_clutter(path: Path, flee_success: str, paper: str = "70.6") -> Path:
    """A Table 2 CSV of ``default``'s cells: ``avoid`` and ``flee`` on the default layout, ``avoid`` on the two
    cluttered layouts."""
    lost = ["default_obstacle_lost_mean", "default_uav_lost_mean", "default_wall_lost_mean"]
    head = [
        "evader",
        "layout",
        "start",
        "capture_distance_m",
        "n_pursuers",
        "paper_mean_pct",
        "default_mean_pct",
    ]
    head += ["default_seeds", "default_episodes", "default_clean_capture_mean_pct", *lost]
    head += ["default_obstacle_collision_rate_pct"]
    rows = [",".join(head)]
    for evader, layout in [
        ("avoid", "default"),
        ("flee", "default"),
        ("avoid", "cluttered"),
        ("avoid", "cluttered_random"),
    ]:
        for d in (6, 7, 8):
            for n in (2, 3, 4):
                success = flee_success if evader == "flee" and n == 3 else "90.0"
                cells = [
                    evader,
                    layout,
                    "fig6",
                    str(d),
                    str(n),
                    paper,
                    success,
                    "3",
                    "300",
                    f"{50 + d + n}.0",
                ]
                rows.append(",".join([*cells, "0.25", "0.0", "0.0", f"{10 * n}.0"]))
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    return path


def test_shortfall_names_the_cells_below_the_paper_and_the_ranges(tmp_path):
    tool = _readme_table()
    text = tool.shortfall_block(_flee_and_clutter(tmp_path / "t.csv", "68.5"))
    assert "(3 pipeline seeds × 100 episodes per cell)" in text
    assert "below the paper in 3 of 9 cells (6 m × 3, 7 m × 3, 8 m × 3) by 2.1 points" in text
    assert "cleanly in only 58–62 % of the games" in text and "0.25 to obstacles" in text
    assert "captures in 90 % of the games and a pursuer hits an obstacle in 20–40 % of them" in text
    at_paper = tool.shortfall_block(_flee_and_clutter(tmp_path / "u.csv", "90.0"))
    assert "at or above the paper in all 9 cells" in at_paper


def test_readme_table_write_makes_the_shortfall_paragraph_where_the_readme_has_its_markers(tmp_path):
    tool = _readme_table()
    table = _flee_and_clutter(tmp_path / "t.csv", "68.5")
    readme = tmp_path / "README.md"
    marks = f"{tool.START}\n{tool.END}\n\n{tool.SHORT_START}\nold\n{tool.SHORT_END}\n"
    readme.write_text(marks, encoding="utf-8")
    assert tool.main(["--table", str(table), "--readme", str(readme), "--write"]) == 0
    assert tool.shortfall_block(table) in readme.read_text(encoding="utf-8")
    assert "old" not in readme.read_text(encoding="utf-8")
    assert tool.main(["--table", str(table), "--readme", str(readme), "--check"]) == 0


def _table(path: Path, extra: dict[str, str]) -> Path:
    """A Table 2 CSV of the 9 ``avoid`` cells (and one ``flee`` row that must be left out) with ``extra``."""
    head = ["evader", "start", "capture_distance_m", "n_pursuers", "paper_mean_pct", "paper_std_pct"]
    head += ["dt-team_mean_pct", "dt-team_std_pct", *extra]
    rows = [",".join(head)]
    for evader, d, n in [("avoid", d, n) for d in (6, 7, 8) for n in (2, 3, 4)] + [("flee", 8, 4)]:
        rows.append(
            ",".join([evader, "fig6", str(d), str(n), "70.6", "6.7", f"{d}{n}.5", "1.25", *extra.values()])
        )
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    return path


def test_readme_table_shows_each_policy_success_and_clean_capture_with_a_dash_where_missing(tmp_path):
    tool = _readme_table()
    old = tool.table2_block(_table(tmp_path / "old.csv", {}))
    lines = old.splitlines()
    assert len(lines) == 2 + 9
    assert "`default`: success" in lines[0] and "MAIDT: clean capture" in lines[0]
    assert lines[2] == "| 6 | 2 | 70.6 ± 6.7 | — | — | 62.5 ± 1.2 | — |"
    new = tool.table2_block(
        _table(
            tmp_path / "new.csv",
            {"default_mean_pct": "99.0", "default_std_pct": "0.5", "default_clean_capture_mean_pct": "97.25"},
        )
    )
    assert new.splitlines()[2] == "| 6 | 2 | 70.6 ± 6.7 | 99.0 ± 0.5 | 97.2 | 62.5 ± 1.2 | — |"


def test_readme_table_refuses_a_table_without_every_cell(tmp_path):
    tool = _readme_table()
    path = _table(tmp_path / "t.csv", {})
    path.write_text("\n".join(path.read_text().splitlines()[:-2]) + "\n")  # drops 8 m x 4 pursuers
    with pytest.raises(ValueError, match=r"no avoid row on default for cells \[\(8, 4\)\]"):
        tool.table2_block(path)


def test_readme_table_write_replaces_only_the_block_and_check_then_passes(tmp_path, capsys):
    tool = _readme_table()
    table = _table(tmp_path / "t.csv", {})
    readme = tmp_path / "README.md"
    readme.write_text(f"# title\n\nbefore\n{tool.START}\nstale\n{tool.END}\nafter\n", encoding="utf-8")
    readme.chmod(0o644)
    assert tool.main(["--table", str(table), "--readme", str(readme), "--check"]) == 1
    assert "--write" in capsys.readouterr().err
    assert tool.main(["--table", str(table), "--readme", str(readme), "--write"]) == 0
    text = readme.read_text(encoding="utf-8")
    assert text == f"# title\n\nbefore\n{tool.START}\n{tool.table2_block(table)}{tool.END}\nafter\n"
    assert stat.S_IMODE(readme.stat().st_mode) == 0o644
    assert sorted(p.name for p in tmp_path.iterdir()) == ["README.md", "t.csv"]
    assert tool.main(["--table", str(table), "--readme", str(readme), "--check"]) == 0


def test_readme_table_refuses_a_readme_without_one_pair_of_markers(tmp_path):
    tool = _readme_table()
    with pytest.raises(ValueError, match="expected one"):
        tool.replace_block(f"{tool.END}\n{tool.START}\n", "x\n")
