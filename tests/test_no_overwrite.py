"""No command deletes or overwrites what it did not write: ``train-sac``, ``evaluate`` and
``reproduce`` check ``--out`` before any work through one function, :func:`mmots._fs.claim_output_dir`."""

import json
import shutil

import pytest

from mmots import _fs
from mmots.cli import main
from mmots.marl import TrainSACConfig, train_sac

ARENA = {"mode": "train", "n_pursuers": 2, "n_evaders": 2, "max_steps": 20}
TINY = {"learning_starts": 10, "batch_size": 8, "buffer_size": 500, "policy_kwargs": {"net_arch": [8]}}
USER_TEXT = "the user's notes\n"


def tiny_config(**changes):
    base = TrainSACConfig(arena=ARENA, sac=TINY, seed=3, episodes=1, checkpoint_every=1, progress_bar=False)
    return base.replace(**changes)


def _user_file(d, name="notes.txt"):
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_text(USER_TEXT)
    return d / name


def _one_error_line(capsys, path):
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(path) in err, err
    return err


# --------------------------------------------------------------------------------------------- the rule
def test_a_missing_or_empty_directory_is_claimed_and_marked(tmp_path):
    assert _fs.claim_output_dir(tmp_path / "new", "mmots.x", ()) == "fresh"
    (tmp_path / "empty").mkdir()
    assert _fs.claim_output_dir(tmp_path / "empty", "mmots.x", ()) == "fresh"
    assert _fs.output_kind(tmp_path / "new") == _fs.output_kind(tmp_path / "empty") == "mmots.x"


def test_a_file_or_a_path_under_a_file_is_refused(tmp_path):
    f = _user_file(tmp_path)
    with pytest.raises(ValueError, match="is an existing file"):
        _fs.claim_output_dir(f, "mmots.x", ())
    with pytest.raises(ValueError, match="lies under .*notes.txt"):
        _fs.claim_output_dir(f / "sub", "mmots.x", ())
    assert f.read_text() == USER_TEXT


def test_a_foreign_directory_or_another_kinds_output_is_refused_even_with_the_flags(tmp_path):
    f = _user_file(tmp_path / "mine")
    for flags in ({}, {"resume": True}, {"overwrite": True}):
        with pytest.raises(ValueError, match="not an mmots output directory"):
            _fs.claim_output_dir(tmp_path / "mine", "mmots.x", ("notes.txt",), **flags)
    _fs.claim_output_dir(tmp_path / "other", "mmots.y", ())
    (tmp_path / "other" / "table2.md").write_text("y's table")
    with pytest.raises(ValueError, match="an output of mmots.y"):
        _fs.claim_output_dir(tmp_path / "other", "mmots.x", ("table2.md",), overwrite=True)
    assert f.read_text() == USER_TEXT and (tmp_path / "other" / "table2.md").read_text() == "y's table"


def test_an_own_output_needs_a_flag_and_overwrite_deletes_only_what_it_wrote(tmp_path):
    d = tmp_path / "run"
    _fs.claim_output_dir(d, "mmots.x", ("table.csv", "models"))
    (d / "table.csv").write_text("old")
    (d / "models").mkdir()
    (d / "models" / "m.bin").write_bytes(b"0")
    with pytest.raises(ValueError, match="already holds a run of mmots.x; pass --resume or --overwrite"):
        _fs.claim_output_dir(d, "mmots.x", ("table.csv", "models"))
    assert _fs.claim_output_dir(d, "mmots.x", ("table.csv", "models"), resume=True) == "resume"
    assert (d / "table.csv").read_text() == "old"  # resuming removes nothing
    f = _user_file(d)
    with pytest.raises(ValueError, match=r"did not write \(notes.txt\)"):
        _fs.claim_output_dir(d, "mmots.x", ("table.csv", "models"), overwrite=True)
    assert f.read_text() == USER_TEXT and (d / "table.csv").read_text() == "old"
    f.unlink()
    assert _fs.claim_output_dir(d, "mmots.x", ("table.csv", "models"), overwrite=True) == "overwrite"
    assert sorted(p.name for p in d.iterdir()) == sorted([_fs.OUTPUT_LOCK, _fs.OUTPUT_MARKER])


# --------------------------------------------------------------------------------------------- train-sac
@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("sac") / "run"
    train_sac(tiny_config(), out)
    return out


@pytest.fixture
def run(trained, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(trained, out)
    return out


def test_train_sac_refuses_a_non_empty_directory_that_is_not_a_run(tmp_path, capsys):
    f = _user_file(tmp_path / "mine", "config.json")  # a name train-sac writes, but not its file
    for flags in ([], ["--resume"], ["--overwrite"]):
        rc = main(
            ["train-sac", "--out", str(tmp_path / "mine"), "--episodes", "1", "--no-progress-bar", *flags]
        )
        assert rc == 2
        assert "not an mmots output directory" in _one_error_line(capsys, tmp_path / "mine")
    assert f.read_text() == USER_TEXT and sorted(p.name for p in f.parent.iterdir()) == ["config.json"]


def test_train_sac_into_its_own_run_needs_resume_or_overwrite(run):
    before = (run / "manifest.json").read_text()
    with pytest.raises(ValueError, match=r"out: .*run'.*--resume or --overwrite"):
        train_sac(tiny_config(), run)
    assert (run / "manifest.json").read_text() == before


def test_overwrite_refuses_a_run_holding_foreign_files_and_keeps_them(run, capsys):
    f = _user_file(run)
    rc = main(["train-sac", "--out", str(run), "--config", str(run / "config.json"), "--overwrite"])
    assert rc == 2 and "notes.txt" in _one_error_line(capsys, run)
    assert f.read_text() == USER_TEXT and (run / "best").is_dir() and (run / "final").is_dir()


def test_overwrite_replaces_only_what_train_sac_wrote(run):
    (run / "checkpoints" / "ep000001").rename(run / "checkpoints" / "ep000009")  # a stale checkpoint
    manifest = train_sac(tiny_config(seed=4), run, overwrite=True)
    assert manifest["seed"] == 4 and manifest["resumed_from"] is None and manifest["episodes"] == 1
    assert [p.name for p in (run / "checkpoints").iterdir()] == ["ep000001"]
    assert json.loads((run / "config.json").read_text())["seed"] == 4


@pytest.mark.parametrize(
    "changes,field",
    [
        ({"arena": {**ARENA, "capture_distance": 9.0}}, "arena.capture_distance"),
        ({"sac": {**TINY, "learning_rate": 1e-3}}, "sac.learning_rate"),
        ({"seed": 4}, "seed"),
    ],
)
def test_resume_refuses_a_changed_configuration_naming_the_field(run, changes, field):
    saved = (run / "config.json").read_text()
    with pytest.raises(ValueError, match=rf"^{field}: differs from the run's saved"):
        train_sac(tiny_config(episodes=2, **changes), run, resume=True)
    assert (run / "config.json").read_text() == saved  # nothing was rewritten


def test_resume_refusal_is_one_line_from_the_cli(run, capsys):
    rc = main(
        ["train-sac", "--out", str(run), "--config", str(run / "config.json"), "--resume",
         "--episodes", "2", "--arena", "capture_distance=9.0"]
    )  # fmt: skip
    assert rc == 2 and "arena.capture_distance: differs" in _one_error_line(capsys, run / "config.json")


def test_resume_accepts_a_changed_budget(run):
    manifest = train_sac(tiny_config(episodes=2), run, resume=True)
    assert manifest["episodes"] == 2 and manifest["resumed_from"] == "ep000001"
    manifest = train_sac(
        tiny_config(episodes=None, timesteps=manifest["num_timesteps"] + 5), run, resume=True
    )
    assert manifest["resumed_from"] == "ep000002"
    assert json.loads((run / "config.json").read_text())["timesteps"] == manifest["num_timesteps"]


# --------------------------------------------------------------------------------------------- evaluate
EVAL = ["evaluate", "--policy", "scripted", "--capture-distance", "6", "--pursuers", "2", "--episodes", "1",
        "--max-steps", "5", "--quiet"]  # fmt: skip


@pytest.fixture
def no_episodes(monkeypatch):
    """Any evaluation fails the test: the refusals come before any work."""
    import mmots.eval.grid
    import mmots.pipeline.run  # noqa: F401 - binds the real evaluate_grid before the patch

    def refuse(*args, **kwargs):
        raise AssertionError("an episode ran before --out was checked")

    monkeypatch.setattr(mmots.eval.grid, "evaluate_grid", refuse)


def test_evaluate_refuses_a_file_or_a_foreign_directory_before_any_episode(tmp_path, capsys, no_episodes):
    f = _user_file(tmp_path)
    assert main([*EVAL, "--out", str(f)]) == 2
    assert "is an existing file" in _one_error_line(capsys, f)
    d = tmp_path / "mine"
    g = _user_file(d, "table2.md")
    for flags in ([], ["--overwrite"]):
        assert main([*EVAL, "--out", str(d), *flags]) == 2
        assert "not an mmots output directory" in _one_error_line(capsys, d)
    assert f.read_text() == USER_TEXT and g.read_text() == USER_TEXT


def test_evaluate_into_its_own_output_needs_overwrite(tmp_path, capsys):
    out = tmp_path / "eval"
    assert main([*EVAL, "--out", str(out)]) == 0
    table = (out / "table2.md").read_text()
    assert main([*EVAL, "--out", str(out)]) == 2
    assert "pass --overwrite" in _one_error_line(capsys, out)
    f = _user_file(out)
    assert main([*EVAL, "--out", str(out), "--overwrite"]) == 2
    assert "notes.txt" in _one_error_line(capsys, out)
    assert f.read_text() == USER_TEXT and (out / "table2.md").read_text() == table
    f.unlink()
    assert main([*EVAL, "--out", str(out), "--overwrite"]) == 0
    assert (out / "table2.md").read_text() == table


# --------------------------------------------------------------------------------------------- reproduce
def test_reproduce_refuses_a_file_or_a_foreign_directory_before_any_stage(tmp_path, capsys):
    from mmots.pipeline import Profile, reproduce

    def stage(config, work):
        raise AssertionError("a stage ran before --out was checked")

    stages = dict.fromkeys(("sac", "data", "dt", "bc", "eval"), stage)
    profile = Profile(name="test", seeds=(0,), workers=1)
    f = _user_file(tmp_path)
    with pytest.raises(ValueError, match="is an existing file"):
        reproduce(profile, f, stages=stages, progress=False, log=None)
    d = tmp_path / "mine"
    g = _user_file(d, "run.json")
    with pytest.raises(ValueError, match="not an mmots output directory"):
        reproduce(profile, d, stages=stages, progress=False, log=None)
    assert main(["reproduce", "--profile", "smoke", "--out", str(f), "--quiet"]) == 2
    assert "is an existing file" in _one_error_line(capsys, f)
    assert f.read_text() == USER_TEXT and g.read_text() == USER_TEXT
    assert sorted(p.name for p in d.iterdir()) == ["run.json"]


def test_reproduce_resumes_its_own_earlier_run_directory(tmp_path):
    from mmots.pipeline import Profile, reproduce

    profile = Profile(
        name="test", seeds=(0,), policies=("scripted",), capture_distances_m=(6.0,), n_pursuers=(2,),
        episodes=1, eval_max_steps=5, extra_evaders=(), workers=1,
    )  # fmt: skip
    first = reproduce(profile, tmp_path / "out", progress=False, log=None)
    assert not any(r.cached for r in first.stages)
    again = reproduce(profile, tmp_path / "out", progress=False, log=None)
    assert all(r.cached for r in again.stages)
    # a folder holding a stage cache but no ownership record (another tool's, a user's, an older mmots's):
    # mmots cannot prove it wrote the report files there, so it is refused and nothing in it is touched
    old = tmp_path / "old"
    shutil.copytree(tmp_path / "out", old)
    (old / _fs.OUTPUT_MARKER).unlink()
    (old / "report.html").write_text(USER_TEXT)
    before = _fs.tree_sha256(old)
    with pytest.raises(ValueError, match="not an mmots output directory"):
        reproduce(profile, old, progress=False, log=None)
    assert _fs.tree_sha256(old) == before
