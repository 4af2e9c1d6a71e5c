"""``mmots train-sac``: writes the documented directory, resumes, and reports bad input as a one-line error."""

from __future__ import annotations

import json

import numpy as np

from mmots.cli import main
from mmots.registry import load_policy

TINY_YAML = """\
seed: 3
max_steps: 40
learning_starts: 20
batch_size: 16
buffer_size: 2000
policy_kwargs: {net_arch: [16, 16]}
checkpoint_every: 1
"""


def test_train_sac_command_writes_a_run_and_resumes_it(tmp_path, capsys):
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(TINY_YAML)
    out = tmp_path / "run"
    assert (
        main(["train-sac", "--out", str(out), "--config", str(cfg), "--episodes", "2", "--no-progress"]) == 0
    )
    printed = json.loads(capsys.readouterr().out)
    assert printed["episodes"] == 2
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete" and manifest["seed"] == 3
    assert (out / "best" / "pursuer_0.zip").is_file() and (out / "episodes.csv").is_file()
    args = [
        "train-sac",
        "--out",
        str(out),
        "--config",
        str(cfg),
        "--episodes",
        "3",
        "--resume",
        "--no-progress",
    ]
    assert main(args) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["resumed_from"] == "ep000002" and manifest["episodes"] == 3
    # the run directory is a policy for every stage after this one
    pol = load_policy(f"sac:{out}")
    pol.reset(["pursuer_0", "pursuer_1", "pursuer_2"])
    acts = pol.act(np.full((3, 28), 10.0, dtype=np.float32))
    assert acts.shape == (3, 2) and np.all(np.abs(acts) <= 1)


def test_train_sac_command_reports_a_bad_config_field(tmp_path, capsys):
    cfg = tmp_path / "bad.json"
    cfg.write_text(json.dumps({"sac": {"gamma": 3}}))
    assert main(["train-sac", "--out", str(tmp_path / "run"), "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "sac_kwargs.gamma" in err and "3" in err
    assert not (tmp_path / "run").exists()
