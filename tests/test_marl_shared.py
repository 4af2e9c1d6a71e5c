"""The parameter-sharing baseline (``sharing="shared"``): one SB3 SAC for every pursuer, in the manager's loop."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3 import SAC

from mmots._util import set_torch_threads
from mmots.envs import pursuit_evasion_v0
from mmots.marl import MultiAgentSAC, TeamCallback, TrainSACConfig
from mmots.marl.manager import SHARED_ID, episode_seed, shared_sac_kwargs
from mmots.marl.train import train_sac
from mmots.registry import load_policy
from mmots.rollout import run_episodes

set_torch_threads(1)

TINY = {"learning_starts": 10, "batch_size": 16, "buffer_size": 2000, "policy_kwargs": {"net_arch": [16, 16]}}
ARENA = {"mode": "train", "n_pursuers": 2, "n_evaders": 2, "max_steps": 30}


def make_env(**changes):
    return pursuit_evasion_v0.parallel_env(**{**ARENA, **changes})


def shared(env=None, **kwargs) -> MultiAgentSAC:
    return MultiAgentSAC(
        make_env() if env is None else env, sharing="shared", **{"sac_kwargs": TINY, **kwargs}
    )


def tiny_config(**changes) -> TrainSACConfig:
    base = TrainSACConfig(
        arena=ARENA, sac=TINY, seed=3, episodes=4, checkpoint_every=1, progress_bar=False, sharing="shared"
    )
    return base.replace(**changes)


def _weights(model: SAC) -> dict[str, torch.Tensor]:
    out = {f"policy.{k}": v.clone() for k, v in model.policy.state_dict().items()}
    out["log_ent_coef"] = model.log_ent_coef.detach().clone()
    return out


def _same(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_the_shared_sac_has_one_sub_env_per_pursuer_with_sb3_conforming_spaces():
    run = shared(make_env(n_pursuers=3, n_evaders=3), seed=0)
    model = run.models[SHARED_ID]
    assert list(run.models) == [SHARED_ID] and run.groups == {
        SHARED_ID: ["pursuer_0", "pursuer_1", "pursuer_2"]
    }
    assert model.n_envs == 3 and run.learners[SHARED_ID].n_envs == 3
    obs_space, act_space = model.observation_space, model.action_space
    # what SB3's env checker asks of a Box: float32, a fixed shape, a symmetric [-1, 1] action box
    assert isinstance(obs_space, spaces.Box) and obs_space.dtype == np.float32 and obs_space.shape == (28,)
    assert isinstance(act_space, spaces.Box) and act_space.dtype == np.float32 and act_space.shape == (2,)
    np.testing.assert_array_equal(act_space.low, -1.0)
    np.testing.assert_array_equal(act_space.high, 1.0)


def test_one_shared_network_receives_every_pursuers_transitions():
    run = shared(seed=1)
    run.learn(total_timesteps=45)  # crosses at least one episode end (max_steps 30)
    model = run.models[SHARED_ID]
    buf = model.replay_buffer
    assert buf.n_envs == 2 and buf.pos == run.num_timesteps == 45
    assert model.num_timesteps == 45 * 2  # transitions: one per pursuer per joint step
    # column i of the buffer is pursuer i: the first row is each pursuer's start in episode 0
    first, _ = make_env().reset(seed=episode_seed(1, 0))
    for i, a in enumerate(run.learner_ids):
        np.testing.assert_array_equal(buf.observations[0, i], first[a])
    assert not np.array_equal(buf.observations[:45, 0], buf.observations[:45, 1])
    # the update-to-data ratio of MAISAC: one gradient step per transition
    assert model.gradient_steps == 2 and model.learning_starts == 20
    assert run.learners[SHARED_ID].updates == (45 - 10) * 2


def test_shared_kwargs_scale_warm_up_and_gradient_steps_by_the_number_of_pursuers():
    kw = shared_sac_kwargs({"learning_starts": 100, "gradient_steps": 3}, 4)
    assert kw["learning_starts"] == 400 and kw["gradient_steps"] == 12
    with pytest.raises(ValueError, match="train_freq"):
        shared_sac_kwargs({"train_freq": (1, "episode")}, 2)


def test_seeded_runs_are_bit_identical_and_seeds_differ():
    def run(seed):
        r = shared(seed=seed)
        r.learn(total_timesteps=40)
        buf = r.models[SHARED_ID].replay_buffer
        return (
            _weights(r.models[SHARED_ID]),
            buf.observations[: buf.pos].copy(),
            buf.actions[: buf.pos].copy(),
        )

    a, b, c = run(4), run(4), run(5)
    assert _same(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    np.testing.assert_array_equal(a[2], b[2])
    assert not _same(a[0], c[0])


def test_every_pursuer_ends_together_and_the_next_episode_starts_at_its_seed():
    run = shared(make_env(max_steps=400), sac_kwargs={**TINY, "learning_starts": 10_000}, seed=2)
    run.learn(episodes=2)  # random actions: collisions end the episodes
    buf = run.models[SHARED_ID].replay_buffer
    dones = buf.dones[: buf.pos]
    assert (dones[:, 0] == dones[:, 1]).all() and dones.any(), "in train mode every pursuer ends together"
    end = int(np.flatnonzero(dones[:, 0])[0])
    assert not buf.timeouts[end].any()  # a collision, not the time limit
    # the row after an episode end is the next episode's start state
    nxt, _ = make_env(max_steps=400).reset(seed=episode_seed(2, 1))
    np.testing.assert_array_equal(buf.observations[end + 1], np.stack([nxt["pursuer_0"], nxt["pursuer_1"]]))


def test_the_time_limit_is_stored_as_a_timeout_not_a_terminal_state():
    run = shared(make_env(max_steps=5), seed=0)
    run.learn(total_timesteps=5)
    buf = run.models[SHARED_ID].replay_buffer
    assert buf.dones[4].all() and buf.timeouts[4].all()  # handle_timeout_termination bootstraps there
    assert not buf.dones[:4].any()


def test_only_train_mode_is_accepted_and_nothing_per_agent():
    # game mode: a crashed pursuer leaves while the others fly on; one network's rows must end together
    with pytest.raises(ValueError, match="arena.mode"):
        shared(pursuit_evasion_v0.parallel_env(mode="game", n_pursuers=2), seed=0)
    with pytest.raises(ValueError, match="learners"):
        shared(learners=["pursuer_0"])
    with pytest.raises(ValueError, match="fixed_policies"):
        shared(fixed_policies={"pursuer_1": "hover"})
    with pytest.raises(ValueError, match="sharing"):
        MultiAgentSAC(make_env(), sharing="both")


class _Crash(TeamCallback):
    """Raises at the end of episode ``at`` (before that episode's checkpoint): a killed run."""

    def __init__(self, at: int):
        self.at = at

    def on_episode_end(self, record) -> bool:
        if record.episode == self.at:
            raise KeyboardInterrupt("killed")
        return True


@pytest.mark.slow  # end-to-end: a whole command or pipeline run
def test_a_killed_run_resumes_from_its_last_checkpoint_and_equals_a_straight_run(tmp_path):
    straight = train_sac(tiny_config(), tmp_path / "straight")
    with pytest.raises(KeyboardInterrupt):
        train_sac(tiny_config(), tmp_path / "split", extra_callbacks=[_Crash(2)])
    assert sorted(p.name for p in (tmp_path / "split" / "checkpoints").iterdir()) == ["ep000001", "ep000002"]
    resumed = train_sac(tiny_config(), tmp_path / "split", resume=True)
    assert resumed["resumed_from"] == "ep000002"
    assert resumed["episodes"] == straight["episodes"] == 4
    assert resumed["num_timesteps"] == straight["num_timesteps"]
    for d in ("final", "best"):
        a = SAC.load(tmp_path / "straight" / d / f"{SHARED_ID}.zip", device="cpu")
        b = SAC.load(tmp_path / "split" / d / f"{SHARED_ID}.zip", device="cpu")
        assert _same(_weights(a), _weights(b)), d

    def rows(p: Path) -> list[dict]:
        with open(p / "episodes.csv", newline="") as f:
            return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(f)]

    assert rows(tmp_path / "split") == rows(tmp_path / "straight")
    with pytest.raises(ValueError, match="already holds a run"):
        train_sac(tiny_config(), tmp_path / "straight")


def test_a_shared_run_writes_the_train_sac_layout(tmp_path):
    man = train_sac(tiny_config(episodes=2), tmp_path)
    assert man["sharing"] == "shared" and man["learners"] == ["pursuer_0", "pursuer_1"]
    assert man["transitions"] == 2 * man["num_timesteps"]
    for d in ("best", "final"):
        m = json.loads((tmp_path / d / "manifest.json").read_text())
        assert m["learners"] == [SHARED_ID] and m["files"] == {SHARED_ID: f"{SHARED_ID}.zip"}
        assert m["trained_on"] == ["pursuer_0", "pursuer_1"]
        assert sorted(p.name for p in (tmp_path / d).iterdir()) == [
            "manifest.json",
            "normalization.json",
            f"{SHARED_ID}.zip",
        ]
    with open(tmp_path / "episodes.csv", newline="") as f:
        header = next(csv.reader(f))
    assert "return_pursuer_1" in header and "return_evader_1" in header


@pytest.mark.parametrize("n", [2, 3, 4])
def test_the_sac_loader_flies_a_team_of_any_size_with_the_one_shared_network(tmp_path, n):
    train_sac(tiny_config(episodes=1), tmp_path)
    policy = load_policy(f"sac:{tmp_path}")
    agents = [f"pursuer_{i}" for i in range(n)]
    policy.reset(agents)
    assert policy._slot_model == [SHARED_ID] * n
    model = SAC.load(tmp_path / "best" / f"{SHARED_ID}.zip", device="cpu")
    obs = np.stack([np.linspace(1.0 + i, 40.0, 28, dtype=np.float32) for i in range(n)])
    obs[:, 26:] = 0.2
    np.testing.assert_allclose(policy.act(obs), model.predict(obs, deterministic=True)[0], atol=1e-6)
    cfg = {"mode": "game", "n_pursuers": n, "max_steps": 20, "start": "fig6"}
    recs = run_episodes(cfg, policy, seeds=[0, 1], record=False)
    assert [r.length for r in recs] and all(1 <= r.length <= 20 for r in recs)


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"learners": ("pursuer_0",)}, "learners"),
        ({"fixed_policies": {"pursuer_1": "hover"}}, "fixed_policies"),
        ({"agent_sac": {"pursuer_0": {"gamma": 0.9}}}, "agent_sac"),
    ],
)
def test_settings_a_shared_network_cannot_have_raise_value_error(tmp_path, changes, field):
    with pytest.raises(ValueError, match=field):
        train_sac(tiny_config(**changes), tmp_path)


def test_the_cli_trains_a_shared_run(tmp_path):
    from mmots.cli.marl import main

    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"arena": ARENA, "sac": TINY, "checkpoint_every": 1}))
    out = tmp_path / "run"
    args = ["--sharing", "shared", "--config", str(cfg), "--episodes", "1", "--no-progress"]
    assert main("train-sac", [*args, "--out", str(out)]) == 0
    assert json.loads((out / "manifest.json").read_text())["sharing"] == "shared"


def test_a_shared_run_records_how_it_trained_and_trains_on_cpu_only(tmp_path):
    """``TrainSACConfig.sharing`` is the switch a pipeline stage (and ``--sharing``) sets."""
    a = train_sac(tiny_config(episodes=2), tmp_path / "a")
    assert a["sharing"] == "shared"
    assert json.loads((tmp_path / "a" / "config.json").read_text())["sharing"] == "shared"
    with pytest.raises(ValueError, match="device: .*cpu only"):
        train_sac(tiny_config(), tmp_path / "c", device="cuda")


def test_a_resume_refuses_a_saved_config_that_lacks_a_field_naming_it(tmp_path):
    """A config.json without ``sharing`` is not read as the default: the resume is refused by name."""
    with pytest.raises(KeyboardInterrupt):
        train_sac(tiny_config(), tmp_path, extra_callbacks=[_Crash(2)])
    saved = json.loads((tmp_path / "config.json").read_text())
    del saved["sharing"]
    (tmp_path / "config.json").write_text(json.dumps(saved))
    with pytest.raises(ValueError, match="sharing"):
        train_sac(tiny_config(sharing="shared"), tmp_path, resume=True)


def test_sharing_is_left_out_of_stage_keys_when_independent():
    from mmots._config import overrides

    assert overrides(TrainSACConfig(timesteps=100_000)) == {"timesteps": 100_000}
    shared = TrainSACConfig(timesteps=100_000, sharing="shared")
    assert overrides(shared) == {"timesteps": 100_000, "sharing": "shared"}
    with pytest.raises(ValueError, match="sharing"):
        TrainSACConfig(sharing="both")


def test_the_pipeline_stage_1_trains_a_shared_run_when_its_options_say_so(tmp_path):
    """``Profile.sac.sharing = "shared"`` (the stage-2 levers' ``shared-sac-*`` rows) reaches stage 1."""
    from mmots.pipeline.stages.sac import stage_sac

    options = {"sac": TINY, "episodes": 1, "checkpoint_every": 1, "sharing": "shared"}
    run = stage_sac({"options": options, "arena": ARENA, "seed": 3}, tmp_path)
    assert json.loads((run / "manifest.json").read_text())["sharing"] == "shared"
    assert json.loads((run / "best" / "manifest.json").read_text())["learners"] == [SHARED_ID]
    assert stage_sac({"options": options, "arena": ARENA, "seed": 3}, tmp_path) == run  # complete: not rerun
