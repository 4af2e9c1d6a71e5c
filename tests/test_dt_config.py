"""Specifications of the stage-2 settings (mmots.dt.config) and the train-dt command line."""

from __future__ import annotations

import json
import re

import pytest

from mmots.cli import dt as dt_cli
from mmots.dt.config import DTConfig


def test_defaults_keep_the_paper_schedule_with_the_measured_model_size():
    c = DTConfig()
    assert (c.context_length, c.n_layer, c.n_head, c.hidden_size) == (10, 3, 1, 64)
    assert (c.learning_rate, c.dropout, c.max_steps, c.batch_size) == (1e-4, 0.1, 5000, 64)
    assert c.max_ep_len > 3000


def test_paper_preset_is_the_usual_decision_transformer():
    c = DTConfig.paper(seed=2)
    assert (c.context_length, c.n_layer, c.n_head, c.hidden_size, c.seed) == (20, 3, 1, 128, 2)


@pytest.mark.parametrize(
    "field, value",
    [
        ("n_head", 3),  # does not divide hidden_size 128
        ("max_ep_len", 10),  # not above context_length 20
    ],
)
def test_inconsistent_model_shape_raises_naming_the_field_and_value(field, value):
    with pytest.raises(ValueError, match=re.escape(field) + ".*" + re.escape(repr(value))):
        DTConfig.paper(**{field: value})


def test_config_file_and_command_line_overrides(tmp_path):
    f = tmp_path / "dt.json"
    f.write_text(json.dumps({"hidden_size": 64, "max_steps": 7}))
    argv = ["--dataset", "d", "--out", "m", "--config", str(f), "--steps", "9", "--dropout", "0.0"]
    c = dt_cli.config_from_args("train-bc", argv).dt
    assert (c.hidden_size, c.max_steps, c.dropout, c.return_conditioned) == (64, 9, 0.0, False)
    args = dt_cli.config_from_args("train-dt", ["--dataset", "d", "--out", "m", "--seed", "4"])
    assert args.dt.seed == 4 and args.dt.return_conditioned and args.dataset == "d"


def test_toml_config_file_is_read(tmp_path):
    f = tmp_path / "dt.toml"
    f.write_text("[dt]\ncontext_length = 8\nbatch_size = 16\n")
    c = DTConfig.from_file(f)
    assert (c.context_length, c.batch_size) == (8, 16)
