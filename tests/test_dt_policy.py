"""Specifications of the flying policies (mmots.dt.policy): stateful per slot, batched, self-contained."""

from __future__ import annotations

import numpy as np
import pytest

from mmots.dt.config import DTConfig
from mmots.dt.policy import BCPolicy, DecisionTransformerPolicy
from mmots.dt.synthetic import synthetic_table
from mmots.dt.train import train_bc, train_dt
from mmots.registry import load_policy

K = 4
TINY = DTConfig(
    context_length=K,
    hidden_size=32,
    n_layer=2,
    n_head=2,
    max_ep_len=64,
    max_steps=20,
    batch_size=16,
    eval_steps=20,
    logging_steps=10,
    warmup_steps=2,
    eval_windows=32,
)


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    table, stats = synthetic_table(n_episodes=4, n_pursuers=2, length=(12, 20), seed=3)
    root = tmp_path_factory.mktemp("policy")
    dt = train_dt(table, root / "dt", TINY, progress=False, **stats)
    bc = train_bc(table, root / "bc", TINY, progress=False, **stats)
    return dt.path, bc.path


def stream(n: int, steps: int, seed: int = 0):
    """``steps`` of ``(obs [n, 28], rewards [n])`` in physical-looking units."""
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        obs = rng.uniform(0.0, 50.0, size=(n, 28)).astype(np.float32)
        yield obs, rng.choice([-2.0, 0.0, 2.0, 80.0], size=n).astype(np.float32)


def fly(policy, n: int, steps: int, seed: int = 0) -> np.ndarray:
    """Actions ``[steps, n, 2]`` of ``policy`` over :func:`stream`."""
    policy.reset([f"pursuer_{i}" for i in range(n)])
    out = []
    for obs, rew in stream(n, steps, seed):
        out.append(policy.act(obs))
        policy.observe(rew, np.zeros(n, dtype=bool))
    return np.stack(out)


def test_batched_actions_equal_one_slot_at_a_time(models):
    n, steps = 6, 2 * K + 3  # long enough for the context to slide
    batched = fly(DecisionTransformerPolicy.from_pretrained(models[0]), n, steps)
    singles = [DecisionTransformerPolicy.from_pretrained(models[0]) for _ in range(n)]
    for p in singles:
        p.reset(["pursuer_0"])
    alone = []
    for obs, rew in stream(n, steps):
        alone.append(np.concatenate([p.act(obs[i : i + 1]) for i, p in enumerate(singles)]))
        for i, p in enumerate(singles):
            p.observe(rew[i : i + 1], np.zeros(1, dtype=bool))
    np.testing.assert_allclose(batched, np.stack(alone), rtol=0, atol=1e-5)


def forward_sizes(policy) -> list[int]:
    """Batch sizes of the forward passes ``policy`` runs from now on (lean or transformers': ``_forward``)."""
    sizes: list[int] = []
    one_pass = policy._forward

    def counted(states, *args):
        sizes.append(states.shape[0])
        return one_pass(states, *args)

    policy._forward = counted
    return sizes


def test_one_forward_pass_per_act_for_all_slots(models):
    p = DecisionTransformerPolicy.from_pretrained(models[0])
    sizes = forward_sizes(p)
    fly(p, 8, 3)
    assert sizes == [8, 8, 8]


def test_ended_slots_are_left_out_of_the_forward_pass(models):
    p = DecisionTransformerPolicy.from_pretrained(models[0])
    sizes = forward_sizes(p)
    ref = DecisionTransformerPolicy.from_pretrained(models[0])
    p.reset(["pursuer_0", "pursuer_1", "pursuer_2"])
    ref.reset(["pursuer_0", "pursuer_1", "pursuer_2"])
    for step, (obs, rew) in enumerate(stream(3, 4)):
        a, b = p.act(obs), ref.act(obs)
        np.testing.assert_allclose(a[[0, 2]] if step >= 2 else a, b[[0, 2]] if step >= 2 else b, atol=1e-5)
        if step >= 2:
            assert np.all(a[1] == 0.0)
        dones = np.array([False, step == 1, False])
        p.observe(rew, dones)
        ref.observe(rew, dones)
    assert sizes == [3, 3, 2, 2]


def test_save_and_load_give_identical_actions(models, tmp_path):
    a = DecisionTransformerPolicy.from_pretrained(models[0])
    a.model.save_pretrained(tmp_path)
    b = DecisionTransformerPolicy.from_pretrained(tmp_path)
    np.testing.assert_array_equal(fly(a, 3, 6), fly(b, 3, 6))


def test_loaded_by_kind_path_spec(models):
    assert isinstance(load_policy(f"dt:{models[0]}"), DecisionTransformerPolicy)
    assert isinstance(load_policy(f"bc:{models[1]}"), BCPolicy)


def test_return_to_go_starts_at_the_stored_target_and_drops_by_each_reward(models):
    p = DecisionTransformerPolicy.from_pretrained(models[0])
    target = p.meta.target_return
    p.reset(["pursuer_0", "pursuer_1"])
    p.act(np.zeros((2, 28), np.float32))
    p.observe(np.array([80.0, -2.0], np.float32), np.array([False, True]))
    p.act(np.zeros((2, 28), np.float32))
    p.observe(np.array([2.0, 2.0], np.float32), np.array([False, True]))  # slot 1 has ended: ignored
    np.testing.assert_allclose(p.returns_to_go, [target - 82.0, target + 2.0])
    # and the model sees it: the newest return token is the scaled remaining return
    np.testing.assert_allclose(
        p._rtg[:, -1, 0], np.array([target - 80.0, target + 2.0]) / p.return_scale, rtol=1e-6
    )


def test_target_return_conditions_the_actions_of_maidt_but_not_bc(models):
    dt_lo = fly(DecisionTransformerPolicy.from_pretrained(models[0], target_return=-500.0), 2, 4)
    dt_hi = fly(DecisionTransformerPolicy.from_pretrained(models[0], target_return=50000.0), 2, 4)
    assert not np.allclose(dt_lo, dt_hi)
    bc_lo = fly(BCPolicy.from_pretrained(models[1], target_return=-500.0), 2, 4)
    bc_hi = fly(BCPolicy.from_pretrained(models[1], target_return=50000.0), 2, 4)
    np.testing.assert_array_equal(bc_lo, bc_hi)


def test_reset_starts_a_fresh_episode(models):
    p = DecisionTransformerPolicy.from_pretrained(models[0])
    fly(p, 2, 7, seed=1)
    again = fly(p, 2, 5, seed=2)
    fresh = fly(DecisionTransformerPolicy.from_pretrained(models[0]), 2, 5, seed=2)
    np.testing.assert_array_equal(again, fresh)


def test_actions_are_float32_in_the_action_box(models):
    a = fly(DecisionTransformerPolicy.from_pretrained(models[0]), 5, 3)
    assert a.dtype == np.float32 and np.all(np.abs(a) <= 1.0)


def test_models_of_the_other_kind_and_bad_observations_are_refused(models):
    with pytest.raises(ValueError, match="BCPolicy"):
        DecisionTransformerPolicy.from_pretrained(models[1])
    with pytest.raises(ValueError, match="DecisionTransformerPolicy"):
        BCPolicy.from_pretrained(models[0])
    p = DecisionTransformerPolicy.from_pretrained(models[0])
    p.reset(["pursuer_0", "pursuer_1"])
    with pytest.raises(ValueError, match="obs"):
        p.act(np.zeros((3, 28), np.float32))
    bad = np.zeros((2, 28), np.float32)
    bad[1, 4] = np.nan
    with pytest.raises(ValueError, match="pursuer_1"):
        p.act(bad)


def test_a_team_of_four_flies_a_model_trained_on_two_pursuers(tmp_path):
    rollout = pytest.importorskip("mmots.rollout")
    data = pytest.importorskip("mmots.data")
    from mmots.data.collect import episode_rows

    arena = {"n_pursuers": 2, "mode": "game", "max_steps": 25}
    recs = rollout.run_episodes(arena, load_policy("scripted"), seeds=[0, 1, 2])
    rows = [
        row for e, r in enumerate(recs) for row in episode_rows(r, e, "expert") if row["role"] == "pursuer"
    ]
    obs = np.concatenate([row["observations"] for row in rows])
    table = data.rows_to_dataset(rows)
    model = train_dt(
        table,
        tmp_path / "m",
        TINY.replace(max_steps=5, eval_steps=5, batch_size=8),
        progress=False,
        obs_mean=obs.mean(0),
        obs_std=obs.std(0),
        max_return=max(r["episode_return"] for r in rows),
        arena=arena,
    )
    policy = DecisionTransformerPolicy.from_pretrained(model.path)
    assert policy.meta.arena["n_pursuers"] == 2
    team = rollout.run_episodes({**arena, "n_pursuers": 4, "max_steps": 10}, policy, seeds=[5, 6])
    for rec in team:
        assert rec.pursuers == ["pursuer_0", "pursuer_1", "pursuer_2", "pursuer_3"]
        for a in rec.pursuers:
            assert len(rec.actions[a]) >= 1 and np.all(np.isfinite(rec.actions[a]))
    # every slot's return-to-go went down by exactly the rewards its pursuer received
    left = policy.returns_to_go.reshape(2, 4)
    for e, rec in enumerate(team):
        np.testing.assert_allclose(
            left[e], [policy.target_return - rec.returns[a] for a in rec.pursuers], rtol=1e-6
        )
