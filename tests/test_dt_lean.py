"""Specifications of the lean flight forward pass (mmots.dt.lean): the transformers forward's actions, to the bit.

The reference is ``DecisionTransformerModel.forward`` itself (``hf_forward=True`` keeps it flying), on the
committed MAIDT and BC models and on freshly initialised models of other shapes; and a small evaluation
grid flown both ways gives the same episodes, action for action.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from mmots._util import torch_threads
from mmots.dt.config import DTConfig
from mmots.dt.lean import (
    MIN_LAST_BLOCK_ROWS,
    PLANS,
    PROBE_BATCHES,
    LeanActionForward,
    calibrated_plan,
    lean_forward_applies,
    probe_windows,
    transformers_actions,
)
from mmots.dt.model import ModelMeta, build_model, load_model
from mmots.dt.policy import BCPolicy, DecisionTransformerPolicy

ROOT = Path(__file__).resolve().parents[1]
MAIDT = ROOT / "results" / "models" / "maidt-seed0"
BC = ROOT / "results" / "models" / "bc-seed0"


@pytest.fixture(autouse=True)
def one_thread():
    with torch_threads(1):
        yield


def windows(B: int, K: int, gen: torch.Generator, padded: bool):
    """Random flight inputs for ``B`` windows of ``K`` steps (28 observations, 2 actions, timesteps < 3000)."""
    return probe_windows(B, K, 28, 2, 3000, gen, padded)


@pytest.mark.parametrize("path", [MAIDT, BC], ids=["maidt-seed0", "bc-seed0"])
def test_committed_models_give_the_transformers_actions_bit_for_bit(path):
    model = load_model(path)
    assert lean_forward_applies(model, torch.device("cpu")) is None
    lean = LeanActionForward(model)
    gen = torch.Generator().manual_seed(0)
    K = int(model.config.mmots["context_length"])
    # batch sizes of a grid: one slot left, a few, 10 episodes x 4 pursuers, 100 x 4 (the full protocol)
    for B in (1, 2, 3, 5, 40, 131, 400):
        for padded in (False, True):
            args = windows(B, K, gen, padded)
            assert torch.equal(lean(*args), transformers_actions(model, *args)), (B, padded)


@pytest.mark.parametrize(
    "K, hidden, layers, heads",
    [(1, 32, 2, 2), (2, 32, 1, 1), (3, 64, 2, 4), (4, 32, 2, 2), (20, 128, 3, 2)],
)
def test_other_shapes_give_the_transformers_actions_bit_for_bit(K, hidden, layers, heads):
    torch.manual_seed(K)
    config = DTConfig(context_length=K, hidden_size=hidden, n_layer=layers, n_head=heads, max_ep_len=3072)
    model = build_model(config, ModelMeta(tuple([0.0] * 28), tuple([1.0] * 28), 1.0, 1.0, K)).eval()
    lean = LeanActionForward(model)
    gen = torch.Generator().manual_seed(1)
    for B in (1, 2, 7, 64):
        for padded in (False, True):
            args = windows(B, K, gen, padded)
            assert torch.equal(lean(*args), transformers_actions(model, *args)), (B, padded)


def forwards_seen(policy) -> list[int]:
    """Batch sizes of the transformers forward passes ``policy`` runs from now on."""
    sizes: list[int] = []
    policy.model.register_forward_hook(
        lambda mod, args, kwargs, out: sizes.append(kwargs["states"].shape[0]), with_kwargs=True
    )
    return sizes


def fly_grid(policy):
    from mmots.eval.grid import Grid, evaluate_grid
    from mmots.eval.protocol import Protocol

    # two team sizes, episodes that capture, crash and time out (the batch shrinks as they end)
    grid = Grid((6.0, 8.0), (2, 4), Protocol(episodes=4, max_steps=40))
    return evaluate_grid(policy, grid, progress=False)


@pytest.mark.parametrize("cls, path", [(DecisionTransformerPolicy, MAIDT), (BCPolicy, BC)], ids=["dt", "bc"])
def test_a_grid_flown_lean_has_the_outcomes_of_the_transformers_forward(cls, path):
    lean, hf = cls.from_pretrained(path), cls.from_pretrained(path, hf_forward=True)
    lean_calls, hf_calls = forwards_seen(lean), forwards_seen(hf)
    a, b = fly_grid(lean), fly_grid(hf)
    assert lean_calls == [] and len(hf_calls) > 0  # each flew the path it names
    assert [c.outcomes for c in a.cells] == [c.outcomes for c in b.cells]  # every field, floats exact


def test_recorded_actions_are_identical_step_for_step():
    from mmots.eval.protocol import Protocol
    from mmots.rollout import run_episodes

    protocol = Protocol(episodes=3, max_steps=60)
    config, specs = protocol.arena_config(7.0, 3), protocol.episode_specs(3)
    seeds, options = [s.seed for s in specs], [s.options for s in specs]
    runs = [
        run_episodes(
            config, DecisionTransformerPolicy.from_pretrained(MAIDT, hf_forward=hf), seeds, options=options
        )
        for hf in (False, True)
    ]
    for lean, ref in zip(*runs):
        assert lean.pursuers == ref.pursuers
        for agent in lean.pursuers:
            assert lean.actions[agent].tobytes() == ref.actions[agent].tobytes()


def test_the_transformers_forward_flies_where_the_lean_one_is_not_checked():
    p = DecisionTransformerPolicy.from_pretrained(MAIDT)
    assert p.lean_refused is None
    calls = forwards_seen(p)
    obs = np.full((3, 28), 10.0, np.float32)
    p.reset(["pursuer_0", "pursuer_1", "pursuer_2"])
    p.act(obs)
    assert calls == []
    with torch_threads(2):  # checked with one thread only: more threads fly transformers' forward
        p.act(obs)
    assert calls == [3]
    assert DecisionTransformerPolicy.from_pretrained(MAIDT, hf_forward=True).lean_refused == "hf_forward=True"
    model = load_model(MAIDT)
    model.config._attn_implementation = "eager"
    assert "eager" in str(lean_forward_applies(model, torch.device("cpu")))
    assert "meta" in str(lean_forward_applies(model.eval(), torch.device("meta")))


def test_the_plan_is_the_first_that_gives_transformers_bits_on_this_machine():
    model = load_model(MAIDT)
    plan = calibrated_plan(model)
    assert plan is not None and plan.rows >= MIN_LAST_BLOCK_ROWS
    assert LeanActionForward(model).plan == plan
    gen = torch.Generator().manual_seed(0)
    K = int(model.config.mmots["context_length"])
    probes = [windows(B, K, gen, padded) for B in PROBE_BATCHES for padded in (False, True)]
    for cheaper in PLANS[: PLANS.index(plan)]:  # each plan tried before misses some window by a bit
        lean = LeanActionForward(model, cheaper)
        assert not all(torch.equal(lean(*w), transformers_actions(model, *w)) for w in probes)


def test_a_model_no_lean_plan_makes_exact_is_refused_and_transformers_flies(monkeypatch):
    forward = LeanActionForward._forward

    def one_ulp_off(self, *args):
        out = forward(self, *args)
        return torch.nextafter(out, torch.full_like(out, 2.0))

    monkeypatch.setattr(LeanActionForward, "_forward", one_ulp_off)
    model = load_model(MAIDT)  # a fresh model object: calibrated anew
    assert calibrated_plan(model) is None
    assert "to the bit on this machine" in str(lean_forward_applies(model, torch.device("cpu")))
    with pytest.raises(ValueError, match="LeanActionForward"):
        LeanActionForward(model)
    policy = DecisionTransformerPolicy.from_pretrained(MAIDT)
    assert policy.lean_refused is not None and policy._lean is None
    calls = forwards_seen(policy)
    policy.reset(["pursuer_0", "pursuer_1"])
    policy.act(np.zeros((2, 28), np.float32))
    assert calls == [2]
