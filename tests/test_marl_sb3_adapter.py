"""The SB3 adapter's contract: a SAC stepped through ``mmots.marl._sb3`` ends exactly where ``SAC.learn`` ends.

On a one-agent Gymnasium env, with the same seed: the same replay buffer, counters, networks, optimiser
states and random-generator states, bit for bit; first with a loop over the adapter's functions alone,
then through :class:`MultiAgentSAC` on a one-agent ParallelEnv. If a new stable-baselines3 release changes
its off-policy loop, these tests fail before any run drifts; ``setup.cfg`` pins the minor version they
pass on.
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


def adapter_learn(model: SAC, env: gym.Env, total_timesteps: int, log_interval: int = 4) -> None:
    """``SAC.learn`` written with the adapter, stepping ``env`` by hand (no VecEnv, no automatic reset)."""
    callback = _sb3.setup_learn(model, total_timesteps, None, reset_num_timesteps=True, tb_log_name="run")
    callback.on_training_start(locals(), globals())
    obs, _ = env.reset(seed=SEED)
    _sb3.begin_episode(model, obs)
    ep_return, ep_length = 0.0, 0
    while model.num_timesteps < total_timesteps:
        _sb3.begin_rollout(model, callback)
        steps = episodes = 0
        while not _sb3.rollout_complete(model, steps, episodes):
            action, buffer_action = _sb3.sample_action(model, steps)
            new_obs, reward, term, trunc, _ = env.step(action[0])
            steps += 1
            ep_return, ep_length = ep_return + float(reward), ep_length + 1
            done = term or trunc
            info: dict[str, Any] = {"TimeLimit.truncated": trunc and not term}
            if done:
                info["episode"] = {"r": ep_return, "l": ep_length, "t": 0.0}
            assert _sb3.record_step(
                model,
                callback,
                action=action,
                buffer_action=buffer_action,
                new_obs=np.asarray(new_obs, dtype=np.float32)[None],
                reward=float(reward),
                done=done,
                info=info,
                log_interval=log_interval,
            )
            if done:
                episodes += 1
                obs, _ = env.reset()
                _sb3.begin_episode(model, obs)
                ep_return, ep_length = 0.0, 0
        _sb3.end_rollout(model, callback, steps)
    callback.on_training_end()


def snapshot(model: SAC) -> dict[str, Any]:
    """Everything a run leaves behind that the next step depends on."""
    buf = model.replay_buffer
    assert buf is not None
    n = buf.buffer_size if buf.full else buf.pos
    fields = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
    return {
        "num_timesteps": model.num_timesteps,
        "n_updates": _sb3.update_count(model),
        "episodes": _sb3.episode_count(model),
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


def reference_run(config: dict[str, Any], reseed_before_learn: bool = False) -> dict[str, Any]:
    model = make_sac(Reach1D(), config)
    if reseed_before_learn:
        set_random_seed(SEED)  # what MultiAgentSAC.learn does first on a fresh run
    model.learn(total_timesteps=STEPS, log_interval=4)
    return snapshot(model)


@pytest.mark.parametrize("config", CONFIGS.values(), ids=CONFIGS.keys())
def test_adapter_loop_ends_where_sac_learn_ends(config):
    expected = reference_run(config)
    model = make_sac(Reach1D(), config)  # a second env the model never steps (as the manager's placeholder)
    adapter_learn(model, Reach1D(), STEPS)
    got = snapshot(model)
    assert got["num_timesteps"] >= STEPS and got["n_updates"] > 0 and got["episodes"] >= 3
    assert got["buffer"]["dones"].any() and got["buffer"]["timeouts"].any()  # both kinds of episode end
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
    assert_identical(snapshot(model), expected)


def test_only_the_adapter_touches_private_members_of_sb3_objects():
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
            if path.name == "_sb3.py" or not re.search(r"stable_baselines3|mmots\.marl", text):
                continue  # the adapter itself, and code that holds no SB3 object
            for k, line in enumerate(text.splitlines(), 1):
                offenders += [f"{path.relative_to(root)}:{k}: {m.group(0)}" for m in use.finditer(line)]
    assert not offenders, offenders
