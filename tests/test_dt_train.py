"""Specifications of stage-2 training (mmots.dt.train): eq. (21), eval_loss, artefacts, determinism."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from mmots.dt.config import DTConfig
from mmots.dt.synthetic import synthetic_table
from mmots.dt.train import action_mse, train_bc, train_dt

TINY = DTConfig(
    context_length=4,
    hidden_size=32,
    n_layer=1,
    n_head=1,
    max_ep_len=64,
    max_steps=30,
    batch_size=16,
    eval_steps=10,
    logging_steps=5,
    warmup_steps=5,
    eval_windows=64,
)


@pytest.fixture(scope="module")
def data():
    return synthetic_table(n_episodes=6, n_pursuers=2, length=(15, 25), seed=1)


@pytest.fixture(scope="module")
def trained(data, tmp_path_factory):
    table, stats = data
    out = tmp_path_factory.mktemp("dt") / "model"
    return train_dt(table, out, TINY, progress=False, **stats)


def test_action_mse_averages_only_real_steps():
    pred = torch.zeros(1, 3, 2)
    target = torch.tensor([[[9.0, 9.0], [1.0, 1.0], [3.0, 1.0]]])
    mask = torch.tensor([[0.0, 1.0, 1.0]])
    assert action_mse(pred, target, mask).item() == pytest.approx((1 + 1 + 9 + 1) / 4)


def test_eval_loss_is_reported_on_held_out_episodes(trained):
    evals = [h for h in trained.log_history if "eval_loss" in h]
    assert [h["step"] for h in evals] == [10, 20, 30]
    assert all(np.isfinite(h["eval_loss"]) for h in evals)
    assert trained.eval_loss == pytest.approx(evals[-1]["eval_loss"])
    manifest = json.loads((trained.path / "manifest.json").read_text())
    assert manifest["eval_loss"] == pytest.approx(trained.eval_loss) and manifest["steps"] == 30


def test_run_writes_model_curve_tensorboard_and_manifest_atomically(trained):
    names = {p.name for p in trained.path.iterdir()}
    assert {
        "config.json",
        "model.safetensors",
        "manifest.json",
        "train_config.json",
        "log_history.json",
    } <= names
    assert (trained.path / "loss_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert any(p.name.startswith("events.out.tfevents") for p in (trained.path / "tensorboard").iterdir())
    assert "_trainer" not in names
    leftovers = [p.name for p in trained.path.parent.iterdir() if p.name.startswith(".")]
    assert leftovers == []


def test_saved_config_carries_the_flight_metadata(trained, data):
    cfg = json.loads((trained.path / "config.json").read_text())["mmots"]
    assert cfg["target_return"] == pytest.approx(data[1]["max_return"])
    assert cfg["return_scale"] == pytest.approx(abs(data[1]["max_return"]))
    assert cfg["context_length"] == 4 and cfg["return_conditioned"] is True
    np.testing.assert_allclose(cfg["state_mean"], data[1]["obs_mean"], rtol=1e-6)


def test_same_seed_gives_bit_identical_weights(data, trained, tmp_path):
    table, stats = data
    again = train_dt(table, tmp_path / "again", TINY, progress=False, **stats)
    assert (again.path / "model.safetensors").read_bytes() == (
        trained.path / "model.safetensors"
    ).read_bytes()
    other = train_dt(table, tmp_path / "other", TINY.replace(seed=1), progress=False, **stats)
    assert (other.path / "model.safetensors").read_bytes() != (
        trained.path / "model.safetensors"
    ).read_bytes()


def test_tiny_model_overfits_a_tiny_dataset(tmp_path):
    table, stats = synthetic_table(n_episodes=3, n_pursuers=1, length=12, seed=2, with_evader=False)
    cfg = TINY.replace(
        dropout=0.0,
        learning_rate=5e-3,
        max_steps=150,
        warmup_steps=10,
        eval_steps=150,
        logging_steps=25,
        weight_decay=0.0,
        max_grad_norm=1.0,
        eval_fraction=0.3,
    )
    r = train_dt(table, tmp_path / "m", cfg, progress=False, **stats)
    first = [h["loss"] for h in r.log_history if "loss" in h][0]
    assert r.train_loss < 0.01 and r.train_loss < first / 20


def test_behaviour_cloning_model_is_marked_unconditioned(data, tmp_path):
    table, stats = data
    r = train_bc(table, tmp_path / "bc", TINY.replace(max_steps=10), progress=False, **stats)
    cfg = json.loads((r.path / "config.json").read_text())["mmots"]
    assert cfg["return_conditioned"] is False
    assert json.loads((r.path / "manifest.json").read_text())["kind"] == "mmots-bc"


def test_failed_run_leaves_no_output(data, tmp_path):
    table, stats = data
    with pytest.raises(ValueError, match="batch_size"):
        train_dt(table, tmp_path / "m", TINY.replace(batch_size=100000), progress=False, **stats)
    assert list(tmp_path.iterdir()) == []


def test_an_existing_directory_that_is_not_a_model_is_never_replaced(data, tmp_path):
    table, stats = data
    keep = tmp_path / "notes"
    keep.mkdir()
    (keep / "thesis.tex").write_text("precious")
    with pytest.raises(ValueError, match="out"):
        train_dt(table, keep, TINY, progress=False, **stats)
    assert (keep / "thesis.tex").read_text() == "precious"


def test_retraining_replaces_a_previous_model(data, trained, tmp_path):
    import shutil

    table, stats = data
    out = tmp_path / "m"
    shutil.copytree(trained.path, out)
    cfg = TINY.replace(max_steps=5, eval_steps=5)
    with pytest.raises(ValueError, match="already holds a model; pass --overwrite"):
        train_dt(table, out, cfg, progress=False, **stats)
    r = train_dt(table, out, cfg, progress=False, overwrite=True, **stats)
    assert json.loads((r.path / "manifest.json").read_text())["steps"] == 5


def test_missing_statistics_raise_naming_them(data, tmp_path):
    table, stats = data
    with pytest.raises(ValueError, match="obs_std"):
        train_dt(table, tmp_path / "m", TINY, obs_mean=stats["obs_mean"], max_return=1.0, progress=False)


def test_trains_from_a_dataset_directory(tmp_path):
    data = pytest.importorskip("mmots.data")
    from mmots.data.testing import synthetic_rows

    ds = data.rows_to_dataset(synthetic_rows(n_episodes=3, min_len=8, max_len=12))
    data.save_dataset(ds, tmp_path / "ds")
    r = train_dt(tmp_path / "ds", tmp_path / "m", TINY.replace(max_steps=5, eval_steps=5), progress=False)
    manifest = json.loads((r.path / "manifest.json").read_text())
    assert manifest["dataset"]["content_sha256"] and np.isfinite(r.eval_loss)


def test_train_dt_command_writes_a_model(tmp_path, capsys):
    data = pytest.importorskip("mmots.data")
    from mmots.cli import main
    from mmots.data.testing import synthetic_rows

    data.save_dataset(
        data.rows_to_dataset(synthetic_rows(n_episodes=3, min_len=8, max_len=12)), tmp_path / "ds"
    )
    cfg = tmp_path / "tiny.json"
    cfg.write_text(json.dumps({k: v for k, v in TINY.to_dict().items() if k != "max_steps"}))
    argv = ["train-dt", "--dataset", str(tmp_path / "ds"), "--out", str(tmp_path / "m"),
            "--config", str(cfg), "--steps", "4", "--seed", "3", "--quiet"]  # fmt: skip
    assert main(argv) == 0
    manifest = json.loads((tmp_path / "m" / "manifest.json").read_text())
    assert manifest["steps"] == 4 and manifest["kind"] == "mmots-maidt"
    assert "eval_loss" in capsys.readouterr().out


def test_killed_run_resumes_from_its_last_checkpoint_with_identical_weights(data, tmp_path):
    from transformers import TrainerCallback

    class Crash(TrainerCallback):
        def on_step_end(self, args, state, control, **kwargs):
            if state.global_step == 17:
                raise RuntimeError("simulated kill")

    table, stats = data
    cfg = TINY.replace(max_steps=25, save_steps=10)
    whole = train_dt(table, tmp_path / "whole", cfg, progress=False, **stats)
    with pytest.raises(RuntimeError, match="simulated kill"):
        train_dt(table, tmp_path / "m", cfg, progress=False, callbacks=[Crash()], **stats)
    assert not (tmp_path / "m").exists() and (tmp_path / ".m.mmots-work").is_dir()
    resumed = train_dt(table, tmp_path / "m", cfg, progress=False, **stats)
    manifest = json.loads((resumed.path / "manifest.json").read_text())
    assert manifest["resumed_from_step"] == 10 and manifest["steps"] == 25
    assert (resumed.path / "model.safetensors").read_bytes() == (
        whole.path / "model.safetensors"
    ).read_bytes()
    assert not (tmp_path / ".m.mmots-work").exists()


def test_work_directory_of_other_settings_is_not_resumed(data, tmp_path):
    from transformers import TrainerCallback

    class Crash(TrainerCallback):
        def on_step_end(self, args, state, control, **kwargs):
            if state.global_step == 12:
                raise RuntimeError("simulated kill")

    table, stats = data
    cfg = TINY.replace(max_steps=20, save_steps=10)
    with pytest.raises(RuntimeError):
        train_dt(table, tmp_path / "m", cfg, progress=False, callbacks=[Crash()], **stats)
    r = train_dt(table, tmp_path / "m", cfg.replace(learning_rate=2e-4), progress=False, **stats)
    assert json.loads((r.path / "manifest.json").read_text())["resumed_from_step"] is None


def test_training_progress_in_a_log_file_is_bounded_lines_with_loss_rate_and_eta(data, tmp_path, capsys):
    table, stats = data
    capsys.readouterr()
    cfg = TINY.replace(max_steps=60, eval_steps=30, logging_steps=5)
    train_bc(table, tmp_path / "bc", cfg, progress=True, **stats)  # pytest's stderr is not a terminal
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("train-bc: ")]
    assert 1 <= len(lines) <= 20 and "\r" not in err and "{'loss'" not in err
    assert "steps/s" in lines[0] and "ETA" in lines[0] and "loss=" in lines[-1] and "eval_loss=" in lines[-1]
    assert lines[-1].startswith("train-bc: 60/60 steps")
