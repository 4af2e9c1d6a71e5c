"""Specifications of the stage-2 windows (mmots.dt.collator) against a hand-made table."""

from __future__ import annotations

import datasets
import numpy as np
import pytest
import torch

from mmots.dt.collator import Trajectories, WindowCollator

OBS_MEAN = np.full(28, 1.0, dtype=np.float32)
OBS_STD = np.full(28, 2.0, dtype=np.float32)
SCALE = 10.0


def hand_table() -> datasets.Dataset:
    """Two episodes: pursuer rows of 3 and 5 steps (plus one evader row that must be ignored).

    ``observations[t, 0] = 100 * episode + t``, ``returns_to_go[t] = 10 * (T - t)``, ``actions[t] = (t/10, -1.5)``
    (the -1.5 must come back clipped to -1).
    """
    rows = []
    for ep, (agent, role, T) in enumerate([("pursuer_0", "pursuer", 3), ("pursuer_0", "pursuer", 5)]):
        rows.append((ep, agent, role, T))
    rows.append((1, "evader_0", "evader", 4))
    cols: dict[str, list] = {
        k: [] for k in ("observations", "actions", "returns_to_go", "timesteps", "rewards")
    }
    cols.update(episode_id=[], agent_id=[], role=[], episode_return=[])
    for ep, agent, role, T in rows:
        obs = np.zeros((T, 28), dtype=np.float32)
        obs[:, 0] = 100 * ep + np.arange(T)
        obs[:, 1] = 7.0 if role == "evader" else 3.0
        act = np.stack([np.arange(T) / 10.0, np.full(T, -1.5)], axis=1).astype(np.float32)
        rtg = (10.0 * (T - np.arange(T))).astype(np.float32)
        cols["observations"].append(obs)
        cols["actions"].append(act)
        cols["returns_to_go"].append(rtg)
        cols["rewards"].append(np.full(T, 10.0, dtype=np.float32))
        cols["timesteps"].append(np.arange(T, dtype=np.int64))
        cols["episode_id"].append(ep)
        cols["agent_id"].append(agent)
        cols["role"].append(role)
        cols["episode_return"].append(float(rtg[0]))
    return datasets.Dataset.from_dict(cols)


@pytest.fixture(scope="module")
def traj() -> Trajectories:
    return Trajectories.from_table(hand_table(), OBS_MEAN, OBS_STD, SCALE)


def test_only_pursuer_rows_are_flattened(traj):
    assert traj.n_steps == 8
    assert traj.lengths.tolist() == [3, 5]
    assert traj.starts.tolist() == [0, 3]
    # feature 1 is 3.0 on pursuer rows and 7.0 on the evader row: normalised (3 - 1) / 2 = 1
    assert np.all(traj.states[:, 1] == 1.0)


def test_batch_shapes_and_dtypes(traj):
    batch = WindowCollator(traj, context_length=4, max_ep_len=16)([2, 7, 4])
    assert batch["states"].shape == (3, 4, 28) and batch["states"].dtype == torch.float32
    assert batch["actions"].shape == (3, 4, 2) and batch["actions"].dtype == torch.float32
    assert batch["returns_to_go"].shape == (3, 4, 1) and batch["returns_to_go"].dtype == torch.float32
    assert batch["timesteps"].shape == (3, 4) and batch["timesteps"].dtype == torch.int64
    assert batch["attention_mask"].shape == (3, 4)


def test_short_history_is_left_padded_and_masked(traj):
    # global step 4 is step 1 of the second trajectory: two padding steps, then steps 0 and 1
    batch = WindowCollator(traj, context_length=4, max_ep_len=16)([4])
    assert batch["attention_mask"][0].tolist() == [0.0, 0.0, 1.0, 1.0]
    assert batch["timesteps"][0].tolist() == [0, 0, 0, 1]
    assert torch.all(batch["states"][0, :2] == 0) and torch.all(batch["actions"][0, :2] == 0)
    assert torch.all(batch["returns_to_go"][0, :2] == 0)


def test_windows_never_cross_into_the_previous_trajectory(traj):
    # global step 3 is the first step of trajectory 1; steps 0..2 belong to trajectory 0
    batch = WindowCollator(traj, context_length=4, max_ep_len=16)([3])
    assert batch["attention_mask"][0].tolist() == [0.0, 0.0, 0.0, 1.0]
    raw = batch["states"][0, -1, 0].item() * 2.0 + 1.0
    assert raw == pytest.approx(100.0)


def test_states_returns_to_go_and_actions_are_aligned_per_step(traj):
    # the window ending at the last step (t = 4) of trajectory 1 holds its steps 1..4
    batch = WindowCollator(traj, context_length=4, max_ep_len=16)([7])
    t = np.arange(1, 5)
    assert batch["timesteps"][0].tolist() == t.tolist()
    np.testing.assert_allclose(batch["states"][0, :, 0].numpy(), (100 + t - 1.0) / 2.0)
    np.testing.assert_allclose(batch["returns_to_go"][0, :, 0].numpy(), 10.0 * (5 - t) / SCALE)
    np.testing.assert_allclose(batch["actions"][0, :, 0].numpy(), t / 10.0, rtol=1e-6)
    assert torch.all(batch["actions"][0, :, 1] == -1.0)  # -1.5 clipped into [-1, 1]


def test_behaviour_cloning_windows_carry_no_returns(traj):
    batch = WindowCollator(traj, context_length=4, max_ep_len=16, return_conditioned=False)([7, 2])
    assert torch.all(batch["returns_to_go"] == 0)
    assert batch["attention_mask"].sum() == 7


def test_timesteps_at_or_beyond_max_ep_len_are_refused(traj):
    with pytest.raises(ValueError, match="max_ep_len"):
        WindowCollator(traj, context_length=2, max_ep_len=4)


def test_sampling_is_seeded(traj):
    c = WindowCollator(traj, context_length=3, max_ep_len=16)
    a = c.sample(np.random.default_rng(5), 16)
    b = c.sample(np.random.default_rng(5), 16)
    for key in a:
        assert torch.equal(a[key], b[key])


def test_split_keeps_episodes_whole_and_is_seeded():
    from mmots.dt.synthetic import synthetic_table

    table, stats = synthetic_table(n_episodes=10, n_pursuers=2, length=6)
    tr = Trajectories.from_table(table, stats["obs_mean"], stats["obs_std"], 10.0)
    train, held = tr.split_by_episode(0.2, seed=3)
    assert len(held) == 4 and len(train) == 16  # 2 episodes x 2 pursuers held out
    assert not set(tr.episode_ids[train]) & set(tr.episode_ids[held])
    again = tr.split_by_episode(0.2, seed=3)
    assert again[1].tolist() == held.tolist()


def test_bad_statistics_raise_naming_the_field():
    with pytest.raises(ValueError, match="obs_std"):
        Trajectories.from_table(hand_table(), OBS_MEAN, np.ones(27), SCALE)
    with pytest.raises(ValueError, match="return_scale"):
        Trajectories.from_table(hand_table(), OBS_MEAN, OBS_STD, 0.0)
