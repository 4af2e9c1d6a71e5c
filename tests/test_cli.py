"""The ``mmots`` console script: help, subcommands, and one-line errors for bad input."""

import subprocess
import sys

from mmots.cli import build_parser, main


def test_help_lists_every_stage_command():
    text = build_parser().format_help()
    for cmd in ("demo", "train-sac", "collect", "train-dt", "evaluate", "reproduce"):
        assert cmd in text, cmd


def test_python_dash_m_mmots_runs_the_console_script():
    out = subprocess.run(
        [sys.executable, "-m", "mmots", "--help"], capture_output=True, text=True, check=True
    )
    assert "demo" in out.stdout


def test_bad_input_gives_a_one_line_error_and_exit_code_2(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--pursuers", "0"]) == 2
    err = capsys.readouterr().err
    assert "n_pursuers" in err and "Traceback" not in err
