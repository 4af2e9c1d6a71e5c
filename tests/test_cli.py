"""The ``mmots`` console script: help, subcommands generated from the configs, one-line errors for bad input."""

import dataclasses
import subprocess
import sys

import pytest

from mmots.cli import COMMANDS, main
from mmots.dt.config import DTConfig
from mmots.eval.protocol import Protocol


def test_help_lists_every_stage_command(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    for cmd in (
        "demo",
        "train-sac",
        "collect",
        "dataset-info",
        "train-dt",
        "train-bc",
        "evaluate",
        "reproduce",
    ):
        assert cmd in text and cmd in COMMANDS, cmd


def test_python_dash_m_mmots_help_imports_no_stage():
    code = "import sys; from mmots.cli import main\ntry: main(['--help'])\nexcept SystemExit: pass\n"
    code += "print(sorted(m for m in sys.modules if m.startswith('mmots.') or m in ('torch', 'tyro', 'pydantic')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "['mmots.cli']"
    out = subprocess.run(
        [sys.executable, "-m", "mmots", "--help"], capture_output=True, text=True, check=True
    )
    assert "demo" in out.stdout


@pytest.mark.parametrize(("command", "config"), [("train-dt", DTConfig), ("evaluate", Protocol)])
def test_every_config_field_is_an_option_with_its_docstring_as_help(command, config, capsys):
    assert main([command, "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    for f in dataclasses.fields(config):
        option = f.name.replace("_", "-")
        assert f"--{option} " in text or f"--no-{option} " in text, f.name  # a flag when its default is True
    assert "heads per block (divides hidden_size)" in text or "episodes per cell" in text
    assert "required" in text  # the command's own path options have no default


def test_reproduce_options_nest_each_stage_config_under_its_name(capsys):
    assert main(["reproduce", "--profile", "smoke", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--dt.hidden-size" in text and "--bc.max-steps" in text and "--sac.timesteps" in text
    assert "--data.episodes" in text and "--seeds" in text and "(default: 20)" in text  # the smoke profile's


def test_bad_input_gives_an_error_naming_the_field_and_exit_code_2(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--pursuers", "0"]) == 2
    err = capsys.readouterr().err
    assert "n_pursuers" in err and "Traceback" not in err
    assert main(["evaluate", "--policy", "scripted", "--episodes", "many"]) == 2
    assert "--episodes" in capsys.readouterr().err
