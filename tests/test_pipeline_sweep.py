"""Specifications of ``mmots sweep`` (mmots.pipeline.sweep): fields checked before any stage, the cross
product, the stages variants share computed once, one comparison row per variant."""

import csv

import pytest
from pipeline_stand_ins import calls, stages, tiny

from mmots.cli import main
from mmots.pipeline.sweep import parse_settings, sweep, variants


def _never(*args, **kwargs):
    raise AssertionError("no stage may run before the settings are checked")


NEVER = {k: _never for k in ("sac", "data", "dt", "bc", "eval")}


@pytest.mark.parametrize(
    ("setting", "match"),
    [
        ("dt.hiden_size=64,128", r"dt \(DTConfig\) has no field 'hiden_size'; valid: .*hidden_size"),
        ("episods=3", r"Profile has no field 'episods'; valid: .*episodes"),
        ("dt=3", "is a whole config"),
        ("episodes.x=3", "is a value, not a config"),
        ("dt.hidden_size=64,abc", r"dt.hidden_size=\"abc\": hidden_size"),
        ("dt.hidden_size", "expected FIELD=V1,V2"),
    ],
)
def test_a_bad_setting_fails_before_any_stage_runs_naming_the_field(tmp_path, setting, match):
    with pytest.raises(ValueError, match=match):
        sweep(tiny(), [setting], tmp_path / "out", stages=NEVER, progress=False, log=None)
    assert not (tmp_path / "out").exists()


def test_the_command_reports_a_misspelled_field_in_one_line(tmp_path, capsys):
    assert (
        main(["sweep", "--profile", "smoke", "--set", "data.episdes=1,2", "--out", str(tmp_path / "o")]) == 2
    )
    err = capsys.readouterr().err
    assert "mmots sweep: error: set: 'data.episdes'" in err and "episodes" in err
    assert not (tmp_path / "o").exists()


def test_settings_parse_as_json_values_or_words_and_multiply():
    assert parse_settings(["dt.hidden_size=64,128", "n_pursuers=[2],[2,4]", "start=fig6,random"]) == {
        "dt.hidden_size": [64, 128],
        "n_pursuers": [[2], [2, 4]],
        "start": ["fig6", "random"],
    }
    todo = variants(tiny(), {"dt.hidden_size": [32, 64], "episodes": [2, 3]}, seeds=(0, 1))
    assert [(v.profile.dt.hidden_size, v.profile.episodes, v.profile.seeds) for v in todo] == [
        (32, 2, (0, 1)),
        (32, 3, (0, 1)),
        (64, 2, (0, 1)),
        (64, 3, (0, 1)),
    ]
    assert todo[0].label == "dt.hidden_size=32,episodes=2"


def _sweep_two_dt_sizes(out, **kwargs):
    return sweep(tiny(), ["dt.hidden_size=32,64"], out, stages=stages(), progress=False, log=None, **kwargs)


@pytest.mark.slow  # end-to-end: a whole command or pipeline run
def test_a_sweep_shares_the_stages_its_variants_have_in_common_and_writes_a_row_each(tmp_path):
    result = _sweep_two_dt_sizes(tmp_path)
    # stage 1, the data, BC and every grid but MAIDT's are the same stages in both variants
    assert [calls(tmp_path, s) for s in ("sac", "data", "dt", "bc", "eval")] == [1, 1, 2, 1, 5 + 2]
    with open(tmp_path / "sweep.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["variant"], r["dt.hidden_size"]) for r in rows] == [
        ("dt.hidden_size=32", "32"),
        ("dt.hidden_size=64", "64"),
    ]
    assert {"dt_avoid_mean_pct", "dt_flee_mean_pct", "scripted_avoid_std_pct", "bc_avoid_episodes"} <= set(
        rows[0]
    )
    md = (tmp_path / "sweep.md").read_text()
    assert (
        "| variant | dt.hidden_size | MAIDT, paper-literal vs avoid |" in md
        and md.count("| dt.hidden_size=") == 2
    )
    for v in result.variants:
        assert (tmp_path / "variants" / v.label / "table2.csv").is_file()
    again = _sweep_two_dt_sizes(tmp_path)  # resumed: everything cached
    assert calls(tmp_path, "eval") == 7 and again.rows == result.rows


@pytest.mark.slow  # end-to-end: a whole command or pipeline run
def test_a_sweep_with_a_cache_reuses_the_stages_another_run_finished(tmp_path):
    """``--cache runs/full/stages``: a variant equal to that run computes nothing (a levers row by sweep)."""
    from mmots.pipeline.run import reproduce

    run = tmp_path / "run"
    reproduce(tiny(), run, stages=stages(), progress=False, log=None)
    before = {s: calls(run, s) for s in ("sac", "data", "dt", "bc", "eval")}
    assert before == {"sac": 1, "data": 1, "dt": 1, "bc": 1, "eval": 5}
    out = tmp_path / "sweep"
    kwargs = dict(stages=stages(), progress=False, log=None, cache_dir=run / "stages")
    result = sweep(tiny(), ["episodes=2,3"], out, **kwargs)
    # episodes=2 is the run itself (every grid cached); episodes=3 re-flies only the avoid grids
    assert {s: calls(run, s) for s in before} == {**before, "eval": 5 + 4}
    assert not (out / "stages").exists()
    assert (out / "variants" / "episodes=2" / "stages").resolve() == (run / "stages").resolve()
    assert [r["variant"] for r in result.rows] == ["episodes=2", "episodes=3"]
    with pytest.raises(ValueError, match="cache: .*another stage cache"):
        sweep(tiny(), ["episodes=2,3"], out, stages=stages(), progress=False, log=None)
    with pytest.raises(ValueError, match="cache: .*not a directory"):
        sweep(tiny(), ["episodes=2"], tmp_path / "other", **{**kwargs, "cache_dir": tmp_path / "nope"})


def test_a_sweep_on_ray_gives_the_rows_of_the_local_one(tmp_path, ray_local):
    local = _sweep_two_dt_sizes(tmp_path / "local")
    on_ray = _sweep_two_dt_sizes(tmp_path / "ray", backend="ray")
    assert on_ray.rows == local.rows
    assert (tmp_path / "ray" / "sweep.csv").read_bytes() == (tmp_path / "local" / "sweep.csv").read_bytes()
