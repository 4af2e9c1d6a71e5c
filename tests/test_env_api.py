"""The PettingZoo contract, spaces, registration and exact multi-step determinism of the arena."""

import gymnasium
import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test
from pettingzoo.utils import parallel_to_aec

from mmots.envs import ENV_ID, ArenaConfig, pursuit_evasion_v0


@pytest.mark.parametrize("mode,n_p,n_e", [("game", 3, 1), ("train", 2, 2)])
def test_parallel_api_contract(mode, n_p, n_e):
    env = pursuit_evasion_v0.parallel_env(n_pursuers=n_p, n_evaders=n_e, mode=mode, max_steps=200)
    parallel_api_test(env, num_cycles=200)


def test_aec_api_contract():
    env = parallel_to_aec(pursuit_evasion_v0.parallel_env(n_pursuers=2, mode="game", max_steps=100))
    api_test(env, num_cycles=100)


def test_aec_constructor_gives_an_aec_env():
    env = pursuit_evasion_v0.env(n_pursuers=2, max_steps=20)
    env.reset(seed=0)
    assert env.agent_selection == "pursuer_0"


def test_spaces_are_the_same_object_and_hold_every_observation():
    env = pursuit_evasion_v0.parallel_env(n_pursuers=4, mode="game", max_steps=300)
    assert env.observation_space("pursuer_0") is env.observation_space("pursuer_0")
    assert env.action_space("evader_0") is env.action_space("evader_0")
    assert env.observation_space("pursuer_0").shape == (28,)
    assert env.action_space("pursuer_0").shape == (2,)
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    while env.agents:
        for a, o in obs.items():
            assert o.dtype == np.float32 and np.all(np.isfinite(o))
            assert env.observation_space(a).contains(o), (a, o)
        obs, rew, *_ = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents if a.startswith("pursuer")})
        assert all(np.isfinite(r) for r in rew.values())


def test_gymnasium_registration_makes_the_single_agent_view():
    env = gymnasium.make(ENV_ID, agent="pursuer_0", n_pursuers=2, max_steps=10)
    obs, info = env.reset(seed=0)
    assert obs.shape == (28,) and "position" in info


def _rollout(seed, steps=500, **kw):
    env = pursuit_evasion_v0.parallel_env(**kw)
    obs, infos = env.reset(seed=seed)
    rng = np.random.default_rng(123)  # the actions are the same for both runs; only the env seed varies
    chunks = []
    for _ in range(steps):
        if not env.agents:
            obs, infos = env.reset()
        acts = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents if a.startswith("pursuer")}
        obs, rew, term, trunc, infos = env.step(acts)
        for a in sorted(obs):
            chunks.append(obs[a].tobytes())
            chunks.append(np.float64(rew[a]).tobytes())
            chunks.append(repr(sorted((k, str(v)) for k, v in infos[a].items())).encode())
    return b"".join(chunks)


@pytest.mark.parametrize(
    "kw",
    [
        dict(n_pursuers=3, mode="game", evader="avoid", obstacles="random"),
        dict(n_pursuers=2, n_evaders=2, mode="train"),
    ],
)
def test_same_seed_gives_byte_identical_streams_over_500_steps(kw):
    assert _rollout(7, **kw) == _rollout(7, **kw)


def test_different_seed_gives_a_different_stream():  # the negative control of the test above
    kw = dict(n_pursuers=3, mode="game", evader="avoid")
    assert _rollout(7, **kw) != _rollout(8, **kw)


def test_config_round_trips_through_a_dict():
    cfg = ArenaConfig(n_pursuers=3, obstacles=[{"type": "circle", "center": [0, 0], "radius": 5}])
    again = ArenaConfig.from_dict(cfg.to_dict())
    assert again == cfg
    assert pursuit_evasion_v0.parallel_env(cfg).config is cfg
