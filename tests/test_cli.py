"""The ``mmots`` console script: help, subcommands generated from the configs, one-line errors for bad input."""

import dataclasses
import subprocess
import sys
from pathlib import Path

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
    # the package's lazy-export helper (mmots._lazy, the import of `mmots` itself) and the CLI: no stage
    assert out.stdout.strip().splitlines()[-1] == "['mmots._lazy', 'mmots.cli']"
    out = subprocess.run(
        [sys.executable, "-m", "mmots", "--help"], capture_output=True, text=True, check=True
    )
    assert "demo" in out.stdout


@pytest.mark.parametrize(("command", "config"), [("train-dt", DTConfig), ("evaluate", Protocol)])
def test_every_config_field_is_an_option_with_its_docstring_as_help(command, config, capsys):
    assert main([command, "--help-all"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    for f in dataclasses.fields(config):
        option = f.name.replace("_", "-")
        assert f"--{option} " in text or f"--no-{option} " in text, f.name  # a flag when its default is True
    assert "heads per block (divides hidden_size)" in text or "episodes per cell" in text
    if command == "evaluate":  # its one path-like option, --policy, defaults to the shipped flight
        assert "(default: default)" in text
    else:
        assert "required" in text  # the command's own path options have no default


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_help_fits_80_lines_describing_the_commands_own_options_and_naming_the_rest(command, capsys):
    assert main([command, "--help"]) == 0
    short = capsys.readouterr().out
    assert main([command, "--help-all"]) == 0
    full = capsys.readouterr().out
    assert len(short.splitlines()) <= 80 and max(len(line) for line in short.splitlines()[3:]) <= 80
    assert "--help" in short
    if len(full.splitlines()) > len(
        short.splitlines()
    ):  # the config fields are named, described in --help-all
        assert f"mmots {command} --help-all" in short


def test_short_help_names_every_config_field(capsys):
    assert main(["reproduce", "--help"]) == 0
    text = capsys.readouterr().out
    assert "--out STR" in text and "output directory" in text  # its own options, described
    assert (
        "--dt.FIELD:" in text and " hidden-size " in text and "--bc.FIELD: the fields of --dt.FIELD" in text
    )
    assert "--seeds" in text and "pipeline seeds" not in text


def test_reproduce_options_nest_each_stage_config_under_its_name(capsys):
    assert main(["reproduce", "--profile", "smoke", "--help-all"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--dt.hidden-size" in text and "--bc.max-steps" in text and "--sac.timesteps" in text
    assert "--data.episodes" in text and "--seeds" in text and "(default: 20)" in text  # the smoke profile's


def test_bad_input_gives_an_error_naming_the_field_and_exit_code_2(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--pursuers", "0"]) == 2
    err = capsys.readouterr().err
    assert "n_pursuers" in err and "Traceback" not in err
    assert main(["evaluate", "--policy", "scripted", "--episodes", "many"]) == 2
    assert "--episodes" in capsys.readouterr().err


# ------------------------------------------------------------------ user errors: one line, no traceback
RESULTS = Path(__file__).parents[1] / "results"
SAC_RUN, MAIDT, BC = (RESULTS / "models" / n for n in ("sac-experts-seed0", "maidt-seed0", "bc-seed0"))


def _one_line_error(capsys, argv, *expected):
    """``mmots ARGV`` returns 2 and writes one stderr line that starts with ``mmots CMD: error:`` once."""
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err and err.count("error:") == 1, err
    assert lines[0].startswith(f"mmots {argv[0]}: error: "), err
    for text in expected:
        assert text in lines[0], (text, err)
    return lines[0]


def test_dataset_info_on_a_missing_directory_names_the_path(tmp_path, capsys):
    _one_line_error(
        capsys, ["dataset-info", str(tmp_path / "nope")], str(tmp_path / "nope"), "does not exist"
    )


@pytest.mark.parametrize("kind", ["dt", "bc"])
def test_a_dt_or_bc_policy_pointed_at_a_sac_run_says_what_the_directory_is(kind, capsys):
    _one_line_error(
        capsys,
        ["evaluate", "--policy", f"{kind}:{SAC_RUN}", "--episodes", "1"],
        str(SAC_RUN),
        "'mmots.train-sac' directory",
        "expected a DT/BC model directory",
    )


def test_a_dt_policy_pointed_at_a_dataset_says_it_is_a_dataset(capsys):
    ds = RESULTS / "datasets" / "seed0"
    _one_line_error(capsys, ["evaluate", "--policy", f"dt:{ds}"], "'mmots-dataset' directory")


def test_a_sac_policy_pointed_at_a_dt_model_says_what_the_directory_is(capsys):
    _one_line_error(
        capsys,
        ["evaluate", "--policy", f"sac:{MAIDT}", "--episodes", "1"],
        str(MAIDT),
        "'mmots-maidt' directory",
        "expected a stage-1 SAC run",
    )


@pytest.mark.parametrize(
    ("kind", "model", "found", "hint"),
    [("bc", MAIDT, "MAIDT", "'dt:'"), ("dt", BC, "behaviour-cloning", "'bc:'")],
)
def test_dt_and_bc_swapped_name_the_model_and_the_right_kind(kind, model, found, hint, capsys):
    _one_line_error(
        capsys, ["evaluate", "--policy", f"{kind}:{model}", "--episodes", "1"], str(model), found, hint
    )


def test_demo_with_an_output_path_that_cannot_be_a_directory(capsys):
    _one_line_error(capsys, ["demo", "--out", "/dev/null/x"], "out:", "'/dev/null/x'")


def test_an_unknown_policy_kind_lists_the_known_kinds(capsys):
    from mmots.registry import POLICY_KINDS

    line = _one_line_error(capsys, ["evaluate", "--policy", "foo"], "'foo'")
    for name in POLICY_KINDS.names():
        assert name in line


def test_train_dt_shows_dataset_and_out_as_required(capsys):
    assert main(["train-dt", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--dataset DS dataset directory written by mmots collection (required)" in text
    assert "--out M model directory to write (replaced atomically): " in text
    assert "holds nothing else (required)" in text


def test_reproduce_shares_a_stage_cache_given_by_cache(tmp_path, monkeypatch):
    # --cache DIR: the stage cache of another run (default: OUT/stages, i.e. cache_dir None)
    from types import SimpleNamespace

    import mmots.pipeline

    seen: list[tuple[str, object]] = []

    def fake_reproduce(profile, out, **kwargs):
        seen.append((profile.name, kwargs["cache_dir"]))
        (tmp_path / "table2.md").write_text("table\n")
        return SimpleNamespace(out_dir=tmp_path)

    monkeypatch.setattr(mmots.pipeline, "reproduce", fake_reproduce)
    argv = ["reproduce", "--profile", "clutter", "--out", str(tmp_path / "o"), "--quiet"]
    assert main(argv) == 0
    assert main([*argv, "--cache", str(tmp_path / "stages")]) == 0
    assert seen == [("clutter", None), ("clutter", str(tmp_path / "stages"))]


@pytest.mark.parametrize(("command", "argv"), [("train-sac", []), ("reproduce", ["--profile", "clutter"])])
def test_every_mapping_option_is_named_as_the_help_names_it(command, argv, capsys):
    # the merge of mapping options (below) finds them by the names tyro gives them
    from mmots.cli.marl import TrainSACArgs
    from mmots.cli.options import mapping_options
    from mmots.cli.pipeline import ReproduceArgs

    cls = {"train-sac": TrainSACArgs, "reproduce": ReproduceArgs}[command]
    flags = [flag for _, flag in mapping_options(cls)]
    assert "--arena" in flags and len(flags) >= 4
    assert main([command, *argv, "--help-all"]) == 0
    text = capsys.readouterr().out
    for flag in flags:
        assert f"{flag} KEY=VALUE" in text, flag


def test_a_mapping_option_lays_its_pairs_over_the_config_files_mapping(tmp_path):
    import tyro

    from mmots.cli.marl import TrainSACArgs, build_config
    from mmots.cli.options import parse

    cfg = tmp_path / "c.json"
    cfg.write_text('{"sac": {"learning_rate": 0.001, "batch_size": 64}, "arena": {"n_random_obstacles": 3}}')
    argv = ["--out", str(tmp_path / "o"), "--config", str(cfg), "--sac", "gamma=0.9", "--arena=max_steps=50"]
    args = parse(
        TrainSACArgs, "train-sac", argv, default=TrainSACArgs(out=tyro.MISSING, run=build_config(argv))
    )
    assert dict(args.run.sac) == {"learning_rate": 0.001, "batch_size": 64, "gamma": 0.9}
    assert args.run.arena["n_random_obstacles"] == 3 and args.run.arena["max_steps"] == 50
    assert args.run.arena["mode"] == "train"  # STAGE1_ARENA stays the base
    plain = parse(
        TrainSACArgs, "train-sac", argv[:4], default=TrainSACArgs(out=tyro.MISSING, run=build_config(argv))
    )
    assert dict(plain.run.sac) == {"learning_rate": 0.001, "batch_size": 64}


def test_a_mapping_option_keeps_the_profiles_other_keys(tmp_path):
    import tyro

    from mmots.cli.options import parse
    from mmots.cli.pipeline import ReproduceArgs
    from mmots.pipeline import get_profile

    base = get_profile("clutter")
    argv = [
        "--profile",
        "clutter",
        "--out",
        str(tmp_path),
        "--sac.arena",
        "max_steps=50",
        "--sac.timesteps",
        "10",
    ]
    args = parse(
        ReproduceArgs, "reproduce", argv, default=ReproduceArgs(out=tyro.MISSING, profile="clutter", run=base)
    )
    assert args.run.sac.arena["obstacles"] == "cluttered_random" and args.run.sac.arena["max_steps"] == 50
    assert args.run.sac.timesteps == 10 and args.run.team_data == base.team_data
    with pytest.raises(SystemExit):  # refused by the config's own validation, in one line
        parse(
            ReproduceArgs,
            "reproduce",
            [*argv, "--team-data.arena", "n_random_obstacles=-1"],
            default=ReproduceArgs(out=tyro.MISSING, profile="clutter", run=base),
        )
