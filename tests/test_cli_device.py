"""``--device cpu|cuda|auto``: resolved once, said, recorded, refused in one line when CUDA is missing."""

from __future__ import annotations

import json

import pytest
import torch

from mmots._util import DEVICE_ENV, resolve_device
from mmots.cli import main
from mmots.dt.config import DTConfig
from mmots.dt.synthetic import synthetic_table
from mmots.dt.train import train_dt

no_cuda = pytest.mark.skipif(torch.cuda.is_available(), reason="checks the refusal on a machine without CUDA")


@pytest.fixture(autouse=True)
def no_device_env(monkeypatch):
    """Every test starts without $MMOTS_DEVICE; what a command sets there is undone afterwards."""
    monkeypatch.delenv(DEVICE_ENV, raising=False)


def test_cpu_is_cpu_and_auto_is_cpu_without_cuda(monkeypatch):
    assert resolve_device("cpu") == "cpu"
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_device("auto") == "cpu"
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert resolve_device("auto") == "cuda" and resolve_device("cuda") == "cuda"
    assert resolve_device("cpu") == "cpu"


def test_no_device_reads_the_environment_then_the_stage_default(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_device(None, default="auto") == "cpu"
    monkeypatch.setenv(DEVICE_ENV, "cpu")
    assert resolve_device(None, default="auto") == "cpu"
    monkeypatch.setenv(DEVICE_ENV, "tpu")
    with pytest.raises(ValueError, match=r"\$MMOTS_DEVICE: expected one of cpu, cuda, auto, got 'tpu'"):
        resolve_device(None)


def test_cuda_without_a_gpu_is_refused_naming_the_way_out(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(ValueError, match="device: 'cuda' asked for.*use --device cpu or auto"):
        resolve_device("cuda")
    with pytest.raises(ValueError, match="device: expected one of cpu, cuda, auto, got 'gpu'"):
        resolve_device("gpu")


@no_cuda
@pytest.mark.parametrize(
    "argv",
    [
        ["train-dt", "--dataset", "DS", "--out", "M"],
        ["train-bc", "--dataset", "DS", "--out", "M"],
        ["train-sac", "--out", "RUN"],
        ["collect", "--out", "DS", "--policies", "scripted"],
        ["evaluate", "--policy", "scripted"],
        ["reproduce", "--profile", "smoke"],
    ],
    ids=lambda a: a[0],
)
def test_every_torch_command_refuses_cuda_without_a_gpu_in_one_line(tmp_path, capsys, argv):
    argv = [a if a not in ("DS", "M", "RUN") else str(tmp_path / a) for a in argv]
    if argv[0] == "reproduce":
        argv += ["--out", str(tmp_path / "out")]
    assert main([*argv, "--device", "cuda"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"mmots {argv[0]}: error: device: 'cuda' asked for"), err
    assert not any(tmp_path.iterdir())  # refused before anything was written


def test_a_wrong_device_name_is_a_usage_error_listing_the_choices(capsys):
    assert main(["evaluate", "--policy", "scripted", "--device", "gpu"]) == 2
    err = capsys.readouterr().err
    assert "--device" in err and "cpu" in err and "auto" in err and "Traceback" not in err


def test_help_shows_the_choices_and_each_commands_default(capsys):
    for command, default in (("train-dt", "auto"), ("train-sac", "cpu"), ("evaluate", "cpu")):
        assert main([command, "--help"]) == 0
        text = " ".join(capsys.readouterr().out.split())
        assert "--device {cpu,cuda,auto}" in text and f"(default: {default})" in text, (command, text)


def test_evaluate_says_which_device_auto_picked(monkeypatch, capsys):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    argv = ["evaluate", "--policy", "scripted", "--capture-distance", "8", "--pursuers", "2"]
    assert main([*argv, "--episodes", "1", "--max-steps", "20", "--quiet", "--device", "auto"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0] == "mmots evaluate: device cpu (--device, auto: no CUDA GPU)"


def test_training_records_the_device_in_its_manifest_not_its_config(tmp_path):
    table, stats = synthetic_table(n_episodes=4, n_pursuers=2, length=(10, 12), seed=1)
    tiny = DTConfig(context_length=4, hidden_size=16, n_layer=1, n_head=1, max_ep_len=32, max_steps=2)
    tiny = tiny.replace(batch_size=4, eval_steps=2, logging_steps=1, warmup_steps=0, eval_windows=8)
    result = train_dt(table, tmp_path / "m", tiny, progress=False, device="cpu", **stats)
    manifest = json.loads((result.path / "manifest.json").read_text())
    assert manifest["device"] == "cpu"
    assert "device" not in json.loads((result.path / "train_config.json").read_text())


def test_train_sac_records_and_prints_its_device(tmp_path, capsys):
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text("max_steps: 30\nlearning_starts: 10\nbatch_size: 8\nbuffer_size: 500\n")
    cfg.write_text(cfg.read_text() + "policy_kwargs: {net_arch: [8]}\ncheckpoint_every: 5\n")
    out = tmp_path / "run"
    argv = ["train-sac", "--out", str(out), "--config", str(cfg), "--episodes", "1", "--no-progress"]
    assert main([*argv, "--device", "cpu"]) == 0
    assert json.loads(capsys.readouterr().out)["device"] == "cpu"
    assert json.loads((out / "manifest.json").read_text())["device"] == "cpu"
    assert "device" not in json.loads((out / "config.json").read_text())


def test_auto_picks_cuda_when_torch_sees_a_gpu_and_says_so(monkeypatch, capsys):
    import os

    from mmots.cli.options import use_device

    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert use_device("train-dt", "auto") == "cuda"
    assert capsys.readouterr().out == "mmots train-dt: device cuda (--device, auto: a CUDA GPU is present)\n"
    assert os.environ[DEVICE_ENV] == "cuda"  # what the stages and the worker processes read
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert use_device("train-dt", "auto") == "cpu"
    assert capsys.readouterr().out == "mmots train-dt: device cpu (--device, auto: no CUDA GPU)\n"
    assert os.environ[DEVICE_ENV] == "cpu"


def test_a_device_not_typed_is_said_to_be_the_default(monkeypatch, capsys):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    argv = ["evaluate", "--policy", "scripted", "--capture-distance", "8", "--pursuers", "2"]
    assert main([*argv, "--episodes", "1", "--max-steps", "20", "--quiet"]) == 0
    assert capsys.readouterr().out.splitlines()[0] == "mmots evaluate: device cpu (default)"


@pytest.mark.parametrize(("env", "cuda"), [("cpu", False), ("cuda", True), (None, True), (None, False)])
def test_run_json_records_the_device_the_run_picked(monkeypatch, env, cuda):
    from mmots.pipeline import get_profile
    from mmots.pipeline.report import run_info

    monkeypatch.setattr(torch.cuda, "is_available", lambda: cuda)
    if env is not None:
        monkeypatch.setenv(DEVICE_ENV, env)  # what `reproduce --device X` leaves there for every stage
    device = run_info(get_profile("smoke"), [], 1.0)["device"]
    if env is not None:
        assert device == env
    else:  # no --device: each stage's default, and what auto chose for DT/BC training on this machine
        assert device.startswith("stage defaults (stage 1 and flight: cpu; DT/BC training: auto")
        assert device.endswith(f"here {'cuda' if cuda else 'cpu'})"), device
