"""The batched episode loop: records, outcomes, determinism, and one policy call per step."""

import numpy as np

from mmots.envs import ArenaConfig
from mmots.policy import ConstantPolicy, Policy
from mmots.registry import load_policy
from mmots.rollout import run_episodes


class CountingPolicy(Policy):
    name = "counting"

    def __init__(self):
        self.calls, self.batch, self.observed = 0, None, 0

    def act(self, obs, infos=None):
        self.calls += 1
        self.batch = len(obs)
        return np.tile([1.0, 0.0], (len(obs), 1)).astype(np.float32)

    def observe(self, rewards, dones):
        self.observed += 1


def test_one_act_call_per_step_for_every_pursuer_of_every_episode():
    pol = CountingPolicy()
    recs = run_episodes(ArenaConfig(n_pursuers=3, max_steps=15), pol, [0, 1, 2, 3])
    assert pol.batch == 12
    assert pol.calls == pol.observed == max(r.length for r in recs)


def test_records_hold_the_environment_stream():
    (rec,) = run_episodes(ArenaConfig(n_pursuers=2, max_steps=40, start="fig6"), load_policy("scripted"), [3])
    for a in rec.agent_ids:
        T = len(rec.rewards[a])
        assert rec.observations[a].shape == (T, 28) and rec.actions[a].shape == (T, 2)
        assert rec.positions[a].shape == (T + 1, 2)
        assert np.isclose(rec.rewards[a].sum(), rec.returns[a])
    assert rec.length == len(rec.rewards["evader_0"])


def test_same_seeds_give_the_same_episodes_regardless_of_the_batch():
    cfg = ArenaConfig(n_pursuers=2, max_steps=60, evader="avoid")
    alone = run_episodes(cfg, load_policy("scripted"), [5])[0]
    batched = run_episodes(cfg, load_policy("scripted"), [4, 5, 6])[1]
    for a in alone.agent_ids:
        np.testing.assert_array_equal(alone.positions[a], batched.positions[a])


def test_outcomes_capture_and_timeout():
    cfg = ArenaConfig(n_pursuers=1, obstacles="empty", evader="static", max_steps=30)
    near = {"start": {"pursuer_0": [0.0, 0.0, 0.0], "evader_0": [7.0, 0.0, 0.0]}}
    far = {"start": {"pursuer_0": [0.0, 0.0, 0.0], "evader_0": [200.0, 0.0, 0.0]}}
    recs = run_episodes(cfg, ConstantPolicy((-1.0, 0.0)), [0, 1], options=[near, far])
    assert recs[0].success and recs[0].outcome == "captured" and recs[0].time_to_capture == 1
    assert not recs[1].success and recs[1].outcome == "timeout" and recs[1].length == 30
    assert recs[1].min_separation == 200.0


def test_records_say_what_each_crashed_pursuer_hit_and_the_grid_counts_it():
    from mmots.eval.grid import outcome_from_record

    cfg = ArenaConfig(n_pursuers=3, obstacles="empty", evader="static", mode="game", max_steps=30)
    start = {
        "pursuer_0": [0.0, 0.0, 0.0],  # flies head-on into pursuer_1
        "pursuer_1": [7.5, 0.0, np.pi],
        "pursuer_2": [298.5, 100.0, 0.0],  # into the east wall
        "evader_0": [0.0, 150.0, 0.0],
    }
    (rec,) = run_episodes(cfg, ConstantPolicy((1.0, 0.0)), [0], options={"start": start})
    assert rec.outcome == "pursuers_crashed"
    assert rec.collided_with == {"pursuer_0": "uav", "pursuer_1": "uav", "pursuer_2": "wall", "evader_0": ""}
    outcome = outcome_from_record(rec, cfg.dt)
    assert outcome.crash_causes == {"uav": 2, "obstacle": 0, "wall": 1}


def test_train_mode_records_captures_per_pursuer():
    cfg = ArenaConfig(n_pursuers=2, n_evaders=2, mode="train", max_steps=300)
    (rec,) = run_episodes(cfg, load_policy("scripted"), [0])
    assert rec.captures["pursuer_0"] + rec.captures["pursuer_1"] > 0
    assert rec.team_return == rec.returns["pursuer_0"] + rec.returns["pursuer_1"]
