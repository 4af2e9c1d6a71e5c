"""The SB3 adapter's contract: a SAC stepped through ``mmots.marl._sb3.Learner`` ends exactly where
``SAC.learn`` ends, and nothing in mmots touches a private member of an SB3 object.

On a one-agent Gymnasium env, with the same seed: the same replay buffer, step count, networks, optimiser
states and random-generator states, bit for bit; first with a loop over the learner's methods alone,
then through :class:`MultiAgentSAC` on a one-agent ParallelEnv; and a learner of two rows against
``SAC.learn`` on a two-env ``DummyVecEnv`` (the shared learner's shape). If a new stable-baselines3
release changes its off-policy loop, these tests fail before any run drifts; ``setup.cfg`` pins the
releases they pass on.
"""

from __future__ import annotations

import random
import re
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.utils import set_random_seed

from mmots._util import set_torch_threads
from mmots.marl import MultiAgentSAC, _sb3
from mmots.marl.manager import placeholder_env

set_torch_threads(1)

SEED = 7
STEPS = 200
TINY: dict[str, Any] = {
    "learning_starts": 50,
    "batch_size": 16,
    "buffer_size": 1000,
    "policy_kwargs": {"net_arch": [8, 8]},
}
#: the configurations the loop branches on: update ratio, train_freq units, gSDE, action noise
CONFIGS = {
    "one_update_per_step": {},
    "chunks_of_4_steps_all_updates": {"train_freq": (4, "step"), "gradient_steps": -1},
    "chunks_of_one_episode": {"train_freq": (1, "episode"), "gradient_steps": 2},
    "gsde": {"use_sde": True, "sde_sample_freq": 3},
    "action_noise": {"action_noise": "normal"},
}


class Reach1D(gym.Env):
    """A point on a line steering to a target.

    Observation ``[position, target]`` (float32), action ``[velocity]`` in [-2, 2] (not [-1, 1], so SB3's
    action rescaling is exercised). Terminated within 0.15 of the target, truncated after 40 steps: both
    kinds of episode end occur in a few hundred steps.
    """

    def __init__(self, max_steps: int = 40):
        self.observation_space = spaces.Box(-2.0, 2.0, (2,), np.float32)
        self.action_space = spaces.Box(-2.0, 2.0, (1,), np.float32)
        self.max_steps = max_steps

    def _obs(self) -> np.ndarray:
        return np.array([self.pos, self.target], dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.pos, self.target = (float(v) for v in self.np_random.uniform(-1.0, 1.0, 2))
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        before = abs(self.pos - self.target)
        self.pos = float(np.clip(self.pos + 0.25 * float(np.clip(action[0], -2.0, 2.0)), -1.5, 1.5))
        self.t += 1
        dist = abs(self.pos - self.target)
        terminated = dist < 0.15
        truncated = self.t >= self.max_steps and not terminated
        return self._obs(), before - dist + float(terminated), terminated, truncated, {}


class OneAgentParallel:
    """:class:`Reach1D` as a one-agent PettingZoo-style ParallelEnv.

    Only the first reset is seeded (with ``first_seed``, whatever the caller asks), later episodes go on
    with the env's own generator: what SB3's ``DummyVecEnv`` does for ``SAC(env, seed=first_seed)``.
    """

    possible_agents = ["solo"]

    def __init__(self, first_seed: int):
        self.env = Reach1D()
        self.first_seed: int | None = first_seed
        self.agents: list[str] = []

    def observation_space(self, agent: str) -> spaces.Space:
        return self.env.observation_space

    def action_space(self, agent: str) -> spaces.Space:
        return self.env.action_space

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=self.first_seed)
        self.first_seed = None
        self.agents = ["solo"]
        return {"solo": obs}, {"solo": info}

    def step(self, actions):
        obs, reward, term, trunc, info = self.env.step(actions["solo"])
        if term or trunc:
            self.agents = []
        return {"solo": obs}, {"solo": reward}, {"solo": term}, {"solo": trunc}, {"solo": info}


def make_sac(env: gym.Env, config: dict[str, Any]) -> SAC:
    kw = {**TINY, **config}
    if kw.get("action_noise") == "normal":
        kw["action_noise"] = NormalActionNoise(np.zeros(1), 0.3 * np.ones(1))
    return SAC("MlpPolicy", env, seed=SEED, device="cpu", **kw)


def adapter_learn(model: SAC, env: gym.Env, total_timesteps: int, log_interval: int = 4) -> _sb3.Learner:
    """``SAC.learn`` written with the learner, stepping ``env`` by hand (no VecEnv, no automatic reset)."""
    learner = _sb3.Learner(model)
    model.set_logger(Logger(None, []))
    callback = learner.begin_learn(total_timesteps, None, fresh=True)
    callback.on_training_start(locals(), globals())
    obs, _ = env.reset(seed=SEED)
    learner.begin_episode(obs[None])
    ep_return, ep_length = 0.0, 0
    while model.num_timesteps < total_timesteps:
        learner.begin_rollout()
        while not learner.rollout_complete():
            action, buffer_action = learner.sample()
            new_obs, reward, term, trunc, _ = env.step(action[0])
            ep_return, ep_length = ep_return + float(reward), ep_length + 1
            done = term or trunc
            info: dict[str, Any] = {"TimeLimit.truncated": trunc and not term}
            if done:
                info["episode"] = {"r": ep_return, "l": ep_length, "t": 0.0}
            assert learner.record(
                action=action,
                buffer_action=buffer_action,
                new_obs=np.asarray(new_obs, dtype=np.float32)[None],
                rewards=np.array([reward], dtype=np.float32),
                dones=np.array([done]),
                infos=[info],
                log_interval=log_interval,
            )
            if done:
                obs, _ = env.reset()
                learner.begin_episode(obs[None])
                ep_return, ep_length = 0.0, 0
        learner.end_rollout()
    callback.on_training_end()
    return learner


def snapshot(model: SAC, counts: tuple[int, int]) -> dict[str, Any]:
    """Everything a run leaves behind that the next step depends on; ``counts``: (gradient steps,
    finished episodes), SB3's ``train/n_updates`` and ``time/episodes`` (read from its logger's last
    record for ``SAC.learn``, from the learner for the adapter)."""
    buf = model.replay_buffer
    assert buf is not None
    n = buf.buffer_size if buf.full else buf.pos
    fields = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
    return {
        "num_timesteps": model.num_timesteps,
        "n_updates": counts[0],
        "episodes": counts[1],
        "buffer_pos": (buf.pos, buf.full),
        "buffer": {k: getattr(buf, k)[:n].copy() for k in fields},
        "parameters": model.get_parameters(),  # policy, optimisers, entropy coefficient
        "rng": (random.getstate(), np.random.get_state(), torch.get_rng_state()),
        "action_space_rng": model.action_space.np_random.bit_generator.state,
    }


def assert_identical(a: Any, b: Any, where: str = "") -> None:
    """Exact equality of nested dicts/sequences of tensors, arrays and plain values."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), f"keys differ at {where}"
        for k in a:
            assert_identical(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), f"lengths differ at {where}"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_identical(x, y, f"{where}[{i}]")
    elif isinstance(a, torch.Tensor):
        if not torch.equal(a, b):
            pytest.fail(f"tensors differ at {where}")
    elif isinstance(a, np.ndarray):
        if not (a.dtype == b.dtype and np.array_equal(a, b)):
            pytest.fail(f"arrays differ at {where}")
    elif a != b:
        pytest.fail(f"values differ at {where}: {a!r} != {b!r}")


class _Counts(Logger):
    """A logger without outputs that keeps the last ``train/n_updates`` and ``time/episodes`` it saw."""

    def __init__(self) -> None:
        super().__init__(None, [])
        self.seen: dict[str, Any] = {"train/n_updates": 0, "time/episodes": 0}

    def record(self, key: str, value: Any, exclude: Any = None) -> None:
        if key in self.seen:
            self.seen[key] = value
        super().record(key, value, exclude)

    def counts(self) -> tuple[int, int]:
        return int(self.seen["train/n_updates"]), int(self.seen["time/episodes"])


def reference_run(
    config: dict[str, Any], reseed_before_learn: bool = False, env: Any = None
) -> dict[str, Any]:
    model = make_sac(Reach1D() if env is None else env, config)
    logger = _Counts()
    model.set_logger(logger)
    if reseed_before_learn:
        set_random_seed(SEED)  # what MultiAgentSAC.learn does first on a fresh run
    model.learn(total_timesteps=STEPS, log_interval=1)  # logs at every episode end: the last counts
    return snapshot(model, logger.counts())


def adapter_counts(learner: _sb3.Learner) -> tuple[int, int]:
    return learner.updates, learner.episodes


@pytest.mark.parametrize("config", CONFIGS.values(), ids=CONFIGS.keys())
def test_adapter_loop_ends_where_sac_learn_ends(config):
    expected = reference_run(config)
    model = make_sac(Reach1D(), config)  # a second env the model never steps (as the manager's placeholder)
    learner = adapter_learn(model, Reach1D(), STEPS, log_interval=1)
    got = snapshot(model, adapter_counts(learner))
    assert got["num_timesteps"] >= STEPS and got["n_updates"] > 0 and got["episodes"] >= 3
    assert got["buffer"]["dones"].any() and got["buffer"]["timeouts"].any()  # both kinds of episode end
    # SB3 logs the counts at episode ends: the adapter's may have gone on since the last one
    exp_updates, exp_episodes = expected.pop("n_updates"), expected.pop("episodes")
    assert got.pop("episodes") == exp_episodes and got.pop("n_updates") >= exp_updates
    assert_identical(got, expected)


MANAGER_CONFIGS = ("one_update_per_step", "chunks_of_4_steps_all_updates")  # its own chunk counters


@pytest.mark.parametrize("config", [CONFIGS[k] for k in MANAGER_CONFIGS], ids=MANAGER_CONFIGS)
def test_manager_with_one_learner_ends_where_sac_learn_ends(config):
    expected = reference_run(config, reseed_before_learn=True)
    env = OneAgentParallel(first_seed=SEED)
    model = make_sac(placeholder_env(env, "solo"), config)
    team = MultiAgentSAC(env, learners=["solo"], models={"solo": model}, seed=SEED)
    team.learn(total_timesteps=STEPS, log_interval=4)
    assert team.num_timesteps == STEPS
    got = snapshot(model, adapter_counts(team.learners["solo"]))
    exp_updates, exp_episodes = expected.pop("n_updates"), expected.pop("episodes")
    assert got.pop("episodes") == exp_episodes and got.pop("n_updates") >= exp_updates
    assert_identical(got, expected)


def test_a_learner_of_two_rows_ends_where_sac_learn_on_two_envs_ends():
    """The shared learner's shape: ``n_envs`` rows per step, a replay-buffer column each."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    def two() -> DummyVecEnv:
        return DummyVecEnv([Reach1D, Reach1D])

    expected = reference_run({"gradient_steps": -1, "train_freq": (2, "step")}, env=two())
    model = make_sac(two(), {"gradient_steps": -1, "train_freq": (2, "step")})
    learner = _sb3.Learner(model)
    model.set_logger(Logger(None, []))
    callback = learner.begin_learn(STEPS, None, fresh=True)
    callback.on_training_start(locals(), globals())
    envs = [Reach1D(), Reach1D()]
    obs = np.stack([e.reset(seed=SEED + i)[0] for i, e in enumerate(envs)])  # DummyVecEnv's seeds
    learner.begin_episode(obs)
    tallies = [[0.0, 0], [0.0, 0]]
    while model.num_timesteps < STEPS:
        learner.begin_rollout()
        while not learner.rollout_complete():
            action, buffer_action = learner.sample()
            rows, rewards, dones, infos, nxt = [], [], [], [], []
            for i, e in enumerate(envs):
                o, r, term, trunc, _ = e.step(action[i])
                tallies[i] = [tallies[i][0] + float(r), tallies[i][1] + 1]
                info: dict[str, Any] = {"TimeLimit.truncated": trunc and not term}
                if term or trunc:
                    info["episode"] = {"r": tallies[i][0], "l": tallies[i][1], "t": 0.0}
                    tallies[i] = [0.0, 0]
                    nxt.append(e.reset()[0])  # the vector env resets a finished row at once
                else:
                    nxt.append(o)
                rows.append(o)
                rewards.append(r)
                dones.append(term or trunc)
                infos.append(info)
            assert learner.record(
                action=action,
                buffer_action=buffer_action,
                new_obs=np.stack(rows).astype(np.float32),
                rewards=np.array(rewards, dtype=np.float32),
                dones=np.array(dones),
                infos=infos,
                log_interval=1,
            )
            learner.begin_episode(np.stack(nxt))  # the rows' next observations
        learner.end_rollout()
    got = snapshot(model, adapter_counts(learner))
    exp_updates, exp_episodes = expected.pop("n_updates"), expected.pop("episodes")
    assert got.pop("episodes") == exp_episodes and got.pop("n_updates") >= exp_updates
    assert got["buffer"]["dones"].any()
    assert_identical(got, expected)


def test_nothing_touches_private_members_of_sb3_objects():
    sac = SAC("MlpPolicy", Reach1D(), device="cpu", **TINY)
    private = {
        n
        for n in {*dir(SAC), *vars(sac), *dir(sac.replay_buffer), *dir(sac.policy), *dir(Logger)}
        if n.startswith("_") and not n.startswith("__")
    }
    use = re.compile(r"(?<!\bself)(?<!\bcls)\.(" + "|".join(sorted(private)) + r")\b")
    root = Path(__file__).resolve().parents[1]
    offenders = []
    for folder in ("mmots", "benchmarks", "examples", "tests"):
        for path in sorted((root / folder).rglob("*.py")):
            text = path.read_text()
            if not re.search(r"stable_baselines3|mmots\.marl", text):
                continue  # code that holds no SB3 object
            for k, line in enumerate(text.splitlines(), 1):
                offenders += [f"{path.relative_to(root)}:{k}: {m.group(0)}" for m in use.finditer(line)]
    assert not offenders, offenders
