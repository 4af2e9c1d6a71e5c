"""Specifications of the MAIDT network (mmots.dt.model): causality, masking, self-describing save."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from transformers import DecisionTransformerModel

from mmots.dt.config import DTConfig
from mmots.dt.model import ModelMeta, build_model, load_model, model_meta

K = 6


def tiny_meta(**kw) -> ModelMeta:
    base = dict(
        state_mean=tuple([1.0] * 28),
        state_std=tuple([2.0] * 28),
        return_scale=100.0,
        target_return=1234.0,
        context_length=K,
        arena={"capture_distance": 8.0, "n_pursuers": 2},
    )
    base.update(kw)
    return ModelMeta(**base)


@pytest.fixture(scope="module")
def model() -> DecisionTransformerModel:
    torch.manual_seed(0)
    cfg = DTConfig(context_length=K, hidden_size=32, n_layer=2, n_head=2, max_ep_len=64, dropout=0.0)
    return build_model(cfg, tiny_meta()).eval()


def inputs(seed: int, batch: int = 3) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {
        "states": torch.randn(batch, K, 28, generator=g),
        "actions": torch.rand(batch, K, 2, generator=g) * 2 - 1,
        "returns_to_go": torch.randn(batch, K, 1, generator=g),
        "timesteps": torch.randint(0, 64, (batch, K), generator=g),
        "attention_mask": torch.ones(batch, K),
    }


def predict(model, x) -> torch.Tensor:
    with torch.no_grad():
        return model(**x, return_dict=True).action_preds


def test_built_model_uses_hidden_size_tanh_and_a_long_timestep_table():
    m = build_model(DTConfig.paper(), tiny_meta(context_length=20))
    assert m.config.hidden_size == 128 and m.config.n_layer == 3 and m.config.n_head == 1
    assert m.config.action_tanh and m.config.max_ep_len > 3000
    assert m.config.state_dim == 28 and m.config.act_dim == 2


@pytest.mark.parametrize("t", [0, 2, K - 2])
def test_tokens_after_step_t_do_not_change_the_action_predicted_at_t(model, t):
    x = inputs(1)
    base = predict(model, x)
    y = {k: v.clone() for k, v in x.items()}
    later = inputs(2)
    for key in ("states", "actions", "returns_to_go", "timesteps"):
        y[key][:, t + 1 :] = later[key][:, t + 1 :]
    y["actions"][:, t] = later["actions"][:, t]  # the action of step t itself comes after its state token
    changed = predict(model, y)
    torch.testing.assert_close(changed[:, : t + 1], base[:, : t + 1], rtol=0, atol=1e-6)
    assert not torch.allclose(changed[:, t + 1 :], base[:, t + 1 :])


def test_masked_left_padding_does_not_change_the_prediction(model):
    x = inputs(3)
    x["attention_mask"][:, :3] = 0
    base = predict(model, x)
    y = {k: v.clone() for k, v in x.items()}
    junk = inputs(4)
    for key in ("states", "actions", "returns_to_go", "timesteps"):
        y[key][:, :3] = junk[key][:, :3]
    torch.testing.assert_close(predict(model, y)[:, 3:], base[:, 3:], rtol=0, atol=1e-5)


def test_predicted_actions_lie_in_the_action_box(model):
    x = inputs(5)
    x["states"] *= 100
    a = predict(model, x)
    assert torch.all(a.abs() <= 1.0)


def test_saved_model_describes_itself_to_plain_from_pretrained(model, tmp_path):
    model.save_pretrained(tmp_path)
    plain = DecisionTransformerModel.from_pretrained(tmp_path).eval()
    meta = model_meta(plain)
    assert meta == tiny_meta()
    assert meta.target_return == 1234.0 and meta.arena["capture_distance"] == 8.0
    x = inputs(6)
    torch.testing.assert_close(predict(plain, x), predict(model, x), rtol=0, atol=0)


def test_load_model_is_quiet_and_leaves_transformers_progress_bars_as_they_were(model, tmp_path, capfd):
    from transformers.utils import logging as hf_logging

    model.save_pretrained(tmp_path)
    capfd.readouterr()
    loaded = load_model(tmp_path)
    assert capfd.readouterr().err == ""  # no "Loading weights" bar in every evaluation worker
    assert hf_logging.is_progress_bar_enabled()
    torch.testing.assert_close(predict(loaded, inputs(6)), predict(model, inputs(6)), rtol=0, atol=0)


def test_loading_a_directory_without_a_model_raises(tmp_path):
    with pytest.raises(ValueError, match="config.json"):
        load_model(tmp_path)


def test_metadata_is_validated_by_field():
    with pytest.raises(ValueError, match="ModelMeta.state_std"):
        tiny_meta(state_std=tuple([0.0] * 28))
    with pytest.raises(ValueError, match="ModelMeta.return_scale"):
        tiny_meta(return_scale=-1.0)
    with pytest.raises(ValueError, match="context_length"):
        build_model(DTConfig(context_length=4), tiny_meta())


def test_models_built_after_the_same_seed_are_identical():
    cfg = DTConfig(context_length=K, hidden_size=16, n_layer=1, max_ep_len=32)
    torch.manual_seed(7)
    a = build_model(cfg, tiny_meta())
    torch.manual_seed(7)
    b = build_model(cfg, tiny_meta())
    for pa, pb in zip(a.parameters(), b.parameters()):
        assert torch.equal(pa, pb)
    assert np.isfinite(sum(p.sum().item() for p in a.parameters()))
