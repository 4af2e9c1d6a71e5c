"""Stage 1 manager (MultiAgentSAC): transitions, callbacks, best policy, save/load, routing, config errors."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback

from mmots.envs import pursuit_evasion_v0
from mmots.marl import (
    BestPolicyCallback,
    EpisodeCSVLogger,
    MultiAgentSAC,
    SACExpertPolicy,
    TeamCallback,
    TrainSACConfig,
    save_models,
)
from mmots.marl.normalize import ObsNormalizer, read_normalization, scaling_from_space

TINY = {
    "learning_starts": 20,
    "batch_size": 16,
    "buffer_size": 2000,
    "policy_kwargs": {"net_arch": [16, 16]},
}


def make_env(max_steps: int = 60):
    return pursuit_evasion_v0.parallel_env(mode="train", n_pursuers=2, n_evaders=2, max_steps=max_steps)


class RecordingEnv:
    """Delegates to a ParallelEnv and records, per step, the obs before, the actions, rewards and obs after."""

    def __init__(self, env):
        self.env = env
        self.steps: list[dict] = []
        self._obs = None

    def __getattr__(self, name):
        return getattr(self.env, name)

    def reset(self, seed=None, options=None):
        obs, infos = self.env.reset(seed=seed, options=options)
        self._obs = {a: o.copy() for a, o in obs.items()}
        return obs, infos

    def step(self, actions):
        obs, rew, term, trunc, infos = self.env.step(actions)
        self.steps.append(
            {
                "obs": self._obs,
                "actions": {a: np.asarray(v, dtype=np.float32).copy() for a, v in actions.items()},
                "rewards": dict(rew),
                "next_obs": {a: o.copy() for a, o in obs.items()},
                "done": {a: bool(term[a] or trunc[a]) for a in term},
            }
        )
        self._obs = {a: o.copy() for a, o in obs.items()}
        return obs, rew, term, trunc, infos


def test_each_replay_buffer_holds_exactly_its_own_agents_transitions():
    env = RecordingEnv(make_env())
    team = MultiAgentSAC(env, sac_kwargs=TINY, seed=0)
    team.learn(total_timesteps=100)
    assert team.num_timesteps == 100 == len(env.steps)
    for a, model in team.models.items():
        buf = model.replay_buffer
        assert buf.pos == 100 and not buf.full
        exp_obs = np.stack([s["obs"][a] for s in env.steps])
        exp_next = np.stack([s["next_obs"][a] for s in env.steps])
        exp_act = np.stack([s["actions"][a] for s in env.steps])
        exp_rew = np.array([s["rewards"][a] for s in env.steps], dtype=np.float32)
        exp_done = np.array([s["done"][a] for s in env.steps], dtype=np.float32)
        np.testing.assert_array_equal(buf.observations[:100, 0], exp_obs)
        np.testing.assert_array_equal(buf.next_observations[:100, 0], exp_next)
        np.testing.assert_array_equal(buf.actions[:100, 0], exp_act)
        np.testing.assert_array_equal(buf.rewards[:100, 0], exp_rew)
        np.testing.assert_array_equal(buf.dones[:100, 0], exp_done)
    # the two buffers are different streams (each its own UAV)
    b0, b1 = (team.models[a].replay_buffer for a in ("pursuer_0", "pursuer_1"))
    assert not np.array_equal(b0.observations[:100], b1.observations[:100])
    # the static evaders are flown by the env: never given an action
    assert all("evader_0" not in s["actions"] for s in env.steps)


class CountingCallback(BaseCallback):
    def __init__(self):
        super().__init__()
        self.counts = dict.fromkeys(
            ["training_start", "rollout_start", "step", "rollout_end", "training_end"], 0
        )

    def _on_training_start(self):
        self.counts["training_start"] += 1

    def _on_rollout_start(self):
        self.counts["rollout_start"] += 1

    def _on_step(self):
        self.counts["step"] += 1
        return True

    def _on_rollout_end(self):
        self.counts["rollout_end"] += 1

    def _on_training_end(self):
        self.counts["training_end"] += 1


class CountingTeam(TeamCallback):
    def __init__(self):
        self.counts = dict.fromkeys(["training_start", "step", "episode_end", "training_end"], 0)
        self.records = []

    def on_training_start(self):
        self.counts["training_start"] += 1

    def on_step(self):
        self.counts["step"] += 1
        return True

    def on_episode_end(self, record):
        self.counts["episode_end"] += 1
        self.records.append(record)
        return True

    def on_training_end(self):
        self.counts["training_end"] += 1


def test_per_agent_and_team_callbacks_fire_the_right_number_of_times():
    team = MultiAgentSAC(make_env(), sac_kwargs={**TINY, "train_freq": (5, "step")}, seed=1)
    cbs = {a: CountingCallback() for a in team.learner_ids}
    tc = CountingTeam()
    team.learn(episodes=4, callbacks=[tc], agent_callbacks=cbs)
    steps = team.num_timesteps
    assert tc.counts == {"training_start": 1, "step": steps, "episode_end": 4, "training_end": 1}
    assert sum(r.length for r in tc.records) == steps
    for a, cb in cbs.items():
        c = cb.counts
        assert c["training_start"] == 1 and c["training_end"] == 1
        assert c["step"] == steps == team.models[a].num_timesteps  # train mode: every pursuer every step
        assert c["rollout_end"] == steps // 5  # one train_freq chunk per 5 steps
        assert c["rollout_start"] == -(-steps // 5)  # plus the chunk still open at the end
        assert team.learners[a].episodes == 4


def test_a_false_from_a_team_callback_stops_training():
    class StopAfterTwo(TeamCallback):
        def on_episode_end(self, record):
            return record.episode < 1

    team = MultiAgentSAC(make_env(max_steps=20), sac_kwargs=TINY, seed=2)
    team.learn(episodes=10, callbacks=[StopAfterTwo()])
    assert team.num_episodes == 2


def _params(model: SAC) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in model.policy.state_dict().items()}


def test_best_policy_selection_picks_the_highest_return_episode(tmp_path):
    snapshots = {}

    class Snapshot(TeamCallback):
        def on_episode_end(self, record):
            snapshots[record.episode] = {a: _params(m) for a, m in self.manager.models.items()}
            return True

    team = MultiAgentSAC(make_env(max_steps=30), sac_kwargs=TINY, seed=3)
    best = BestPolicyCallback(tmp_path / "best")
    team.learn(episodes=6, callbacks=[EpisodeCSVLogger(tmp_path / "episodes.csv"), best, Snapshot()])
    with open(tmp_path / "episodes.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6
    totals = [float(r["total_reward"]) for r in rows]
    assert len(set(totals)) > 1  # the test needs episodes that differ
    # the total is the sum of the learners' returns
    for r in rows:
        assert float(r["total_reward"]) == float(r["return_pursuer_0"]) + float(r["return_pursuer_1"])
    want = int(np.argmax(totals))  # first of equal maxima, as a strict '>' keeps the earliest
    manifest = json.loads((tmp_path / "best" / "manifest.json").read_text())
    assert manifest["episode"] == want == best.best_episode
    assert manifest["total_reward"] == max(totals)
    for a in team.learner_ids:
        loaded = SAC.load(tmp_path / "best" / f"{a}.zip", device="cpu")
        for k, v in loaded.policy.state_dict().items():
            assert torch.equal(v, snapshots[want][a][k]), k


def test_save_then_load_gives_identical_parameters_optimisers_and_actions(tmp_path):
    team = MultiAgentSAC(make_env(), sac_kwargs=TINY, seed=4)
    team.learn(total_timesteps=120)
    save_models(team, tmp_path / "final", {})
    obs = np.random.default_rng(0).uniform(0, 50, size=(7, 28)).astype(np.float32)
    obs[:, 26:] = np.random.default_rng(1).uniform(-3, 3, size=(7, 2))
    for a, m in team.models.items():
        loaded = SAC.load(tmp_path / "final" / f"{a}.zip", device="cpu")
        sd, ld = m.policy.state_dict(), loaded.policy.state_dict()
        assert sd.keys() == ld.keys() and all(torch.equal(sd[k], ld[k]) for k in sd)
        for opt in ("actor", "critic"):
            so = getattr(m, opt).optimizer.state_dict()
            lo = getattr(loaded, opt).optimizer.state_dict()
            assert so["param_groups"] == lo["param_groups"]
            for i, st in so["state"].items():
                for key, val in st.items():
                    assert torch.equal(torch.as_tensor(val), torch.as_tensor(lo["state"][i][key])), (
                        opt,
                        i,
                        key,
                    )
        assert torch.equal(m.log_ent_coef, loaded.log_ent_coef)
        so, lo = m.ent_coef_optimizer.state_dict(), loaded.ent_coef_optimizer.state_dict()
        assert all(
            torch.equal(torch.as_tensor(so["state"][0][k]), torch.as_tensor(lo["state"][0][k]))
            for k in so["state"][0]
        )
        np.testing.assert_array_equal(
            m.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0]
        )
    # the SACExpertPolicy interface flies the same deterministic actions
    pol = SACExpertPolicy.load(tmp_path / "final")
    pol.reset(["pursuer_0", "pursuer_1"])
    got = pol.act(obs[:2])
    for k, a in enumerate(["pursuer_0", "pursuer_1"]):
        np.testing.assert_allclose(got[k], team.models[a].predict(obs[k], deterministic=True)[0], atol=1e-6)


def test_normalisation_is_saved_with_the_policies_and_maps_the_bounds_to_unit_range(tmp_path):
    env = make_env()
    team = MultiAgentSAC(env, sac_kwargs=TINY, seed=5)
    save_models(team, tmp_path / "p", {})
    norm = read_normalization(tmp_path / "p")
    offset, scale = scaling_from_space(env.observation_space("pursuer_0"))
    assert norm == {"offset": pytest.approx(offset), "scale": pytest.approx(scale)}
    loaded = SAC.load(tmp_path / "p" / "pursuer_0.zip", device="cpu")
    fe = loaded.policy.actor.features_extractor
    assert isinstance(fe, ObsNormalizer)
    space = env.observation_space("pursuer_0")
    lo_hi = torch.as_tensor(np.stack([space.low, space.high]))
    np.testing.assert_allclose(fe(lo_hi).numpy(), np.stack([-np.ones(28), np.ones(28)]), atol=1e-6)


def test_sac_policy_routes_extra_pursuers_to_model_index_mod_n_trained(tmp_path):
    team = MultiAgentSAC(make_env(), sac_kwargs=TINY, seed=6)
    save_models(team, tmp_path / "best", {})
    pol = SACExpertPolicy.load(tmp_path)  # a train-sac style dir: uses its best/
    pol.reset(["pursuer_0", "pursuer_1", "pursuer_2", "pursuer_3"])
    assert pol._slot_model == ["pursuer_0", "pursuer_1", "pursuer_0", "pursuer_1"]
    obs = np.tile(np.linspace(1, 40, 28, dtype=np.float32), (4, 1))
    obs[:, 26:] = 0.3
    act = pol.act(obs)
    assert act.shape == (4, 2) and act.dtype == np.float32 and np.all(np.abs(act) <= 1)
    np.testing.assert_array_equal(act[0], act[2])
    np.testing.assert_array_equal(act[1], act[3])
    with pytest.raises(ValueError, match="evader_0"):
        pol.reset(["evader_0"])


def test_stochastic_sac_policy_draws_only_from_the_given_generator(tmp_path):
    team = MultiAgentSAC(make_env(), sac_kwargs=TINY, seed=7)
    save_models(team, tmp_path / "best", {})
    pol = SACExpertPolicy.load(tmp_path / "best", deterministic=False)
    obs = np.full((2, 28), 20.0, dtype=np.float32)
    obs[:, 26:] = 0.1
    runs = []
    for _ in range(2):
        pol.reset(["pursuer_0", "pursuer_1"], rng=np.random.default_rng(11))
        torch.manual_seed(np.random.randint(1 << 30))  # global torch state must not matter
        runs.append(np.stack([pol.act(obs) for _ in range(3)]))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0][0], runs[0][1])


def test_seeded_runs_are_bit_identical():
    def run():
        team = MultiAgentSAC(make_env(), sac_kwargs=TINY, seed=8)
        team.learn(total_timesteps=60)
        return {a: _params(m) for a, m in team.models.items()}

    a, b = run(), run()
    for agent in a:
        assert all(torch.equal(a[agent][k], b[agent][k]) for k in a[agent])


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"sac_kwargs": {"gamma": 1.5}}, "sac_kwargs.gamma"),
        ({"sac_kwargs": {"batch_size": 0}}, "sac_kwargs.batch_size"),
        ({"sac_kwargs": {"ent_coef": "often"}}, "sac_kwargs.ent_coef"),
        ({"sac_kwargs": {"not_a_sac_arg": 1}}, "sac_kwargs.not_a_sac_arg"),
        ({"sac_kwargs": {"env": None}}, "sac_kwargs.env"),
        ({"sac_kwargs": {"train_freq": (2, "fortnight")}}, "sac_kwargs.train_freq"),
        ({"learners": ["pursuer_9"]}, "learners"),
        ({"learners": ["pursuer_0"]}, "fixed_policies"),  # pursuer_1 would have no controller
        ({"fixed_policies": {"pursuer_0": "hover"}}, "fixed_policies"),  # also a learner
        ({"seed": -1}, "seed"),
        ({"agent_sac_kwargs": {"evader_0": {}}}, "agent_sac_kwargs"),
    ],
)
def test_bad_manager_configuration_raises_value_error_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        MultiAgentSAC(make_env(), **kwargs)


def test_learn_needs_exactly_one_budget():
    team = MultiAgentSAC(make_env(), sac_kwargs=TINY, seed=0)
    with pytest.raises(ValueError, match="total_timesteps"):
        team.learn()
    with pytest.raises(ValueError, match="total_timesteps"):
        team.learn(total_timesteps=10, episodes=1)
    with pytest.raises(ValueError, match="episodes"):
        team.learn(episodes=0)


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"arena": {"mode": "chase"}}, "arena.mode"),
        ({"capture_distance": -1}, "arena.capture_distance"),
        ({"sac": {"tau": 2.0}}, "sac_kwargs.tau"),
        ({"learning_rate": -0.1}, "sac_kwargs.learning_rate"),
        ({"episodes": 3, "timesteps": 100}, "episodes"),
        ({"wibble": 1}, "wibble"),
    ],
)
def test_bad_run_config_raises_value_error_naming_the_field(data, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        TrainSACConfig.from_dict(data)


def test_config_file_accepts_flat_keys_in_json_and_yaml(tmp_path):
    (tmp_path / "c.yaml").write_text("seed: 4\ncapture_distance: 7.0\nbatch_size: 64\ntimesteps: 500\n")
    (tmp_path / "c.json").write_text(
        json.dumps(
            {"seed": 4, "arena": {"capture_distance": 7.0}, "sac": {"batch_size": 64}, "timesteps": 500}
        )
    )
    a, b = TrainSACConfig.from_file(tmp_path / "c.yaml"), TrainSACConfig.from_file(tmp_path / "c.json")
    assert a == b
    assert a.seed == 4 and a.arena["capture_distance"] == 7.0 and a.arena["mode"] == "train"
    assert a.sac == {"batch_size": 64} and a.timesteps == 500 and a.episodes is None
    with pytest.raises(ValueError, match="config"):
        TrainSACConfig.from_file(tmp_path / "missing.json")


def test_manager_save_and_load_round_trip_the_whole_team(tmp_path):
    env = make_env()
    team = MultiAgentSAC(env, sac_kwargs=TINY, seed=10)
    team.learn(total_timesteps=50)
    team.save(tmp_path / "team")
    again = MultiAgentSAC.load(tmp_path / "team", make_env())
    assert again.learner_ids == team.learner_ids
    obs = {a: np.full(28, 12.0, dtype=np.float32) for a in team.learner_ids}
    got, want = again.predict(obs), team.predict(obs)
    assert all(np.array_equal(got[a], want[a]) for a in want)


def test_a_stop_file_ends_training_cleanly_at_the_next_episode(tmp_path):
    from mmots.marl.callbacks import StopFileCallback

    (tmp_path / "STOP").touch()
    team = MultiAgentSAC(make_env(max_steps=20), sac_kwargs=TINY, seed=11)
    stop = StopFileCallback(tmp_path / "STOP")
    team.learn(episodes=5, callbacks=[stop])
    assert stop.stopped and team.num_episodes == 1 and not team._in_episode


def test_report_plots_the_seed_curves_and_check_flies_a_saved_team(tmp_path):
    from mmots.marl.report import check_flight, plot_training_curves, rolling_mean

    np.testing.assert_allclose(rolling_mean(np.array([1.0, 3.0, 5.0, 7.0]), 2), [1.0, 2.0, 4.0, 6.0])
    csvs = {}
    for s in range(2):
        team = MultiAgentSAC(make_env(max_steps=20), sac_kwargs=TINY, seed=20 + s)
        team.learn(episodes=3, callbacks=[EpisodeCSVLogger(tmp_path / f"s{s}.csv")])
        csvs[f"seed{s}"] = tmp_path / f"s{s}.csv"
    info = plot_training_curves(csvs, tmp_path / "fig.png", window=2)
    assert (tmp_path / "fig.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert info["episodes_plotted"] == 3
    team.save(tmp_path / "best")
    (flight,) = check_flight(tmp_path / "best", [7], arena={"max_steps": 25})
    assert flight["length"] <= 25 and set(flight["captures"]) == {"pursuer_0", "pursuer_1"}


def test_training_progress_in_a_log_file_is_a_bounded_number_of_plain_lines(capsys):
    from mmots.marl import TeamProgressBar

    team = MultiAgentSAC(make_env(), sac_kwargs={**TINY, "train_freq": (5, "step")}, seed=1)
    team.learn(total_timesteps=200, callbacks=[TeamProgressBar(200)])  # pytest's stderr is no terminal
    lines = capsys.readouterr().err.splitlines()
    assert 1 <= len(lines) <= 20 and "\r" not in "".join(lines)
    assert lines[-1].startswith("train-sac: 200/200 steps, ") and "best=" in lines[-1]
