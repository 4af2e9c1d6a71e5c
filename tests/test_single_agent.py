"""The per-agent Gymnasium view passes both checkers and flies the other UAVs with given policies."""

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from mmots.envs import SingleAgentView
from mmots.policy import ConstantPolicy


@pytest.mark.parametrize("mode", ["train", "game"])
def test_view_passes_the_gymnasium_checker(mode):
    env = SingleAgentView(
        agent="pursuer_0", n_pursuers=2, n_evaders=2 if mode == "train" else 1, mode=mode, max_steps=50
    )
    gym_check_env(env, skip_render_check=True)


def test_view_passes_the_sb3_checker():
    sb3_check_env(SingleAgentView(agent="pursuer_1", n_pursuers=2, max_steps=50), warn=True)


def test_others_are_flown_by_the_given_policies():
    still = SingleAgentView(
        agent="pursuer_0",
        n_pursuers=2,
        others={"pursuer": ConstantPolicy((-1.0, 0.0))},
        max_steps=20,
        evader="static",
    )
    still.reset(seed=0)
    for _ in range(5):
        still.step(np.zeros(2, dtype=np.float32))
    assert still.parallel.world.speed[1] == 0.0  # pursuer_1 braked all along
    scripted = SingleAgentView(agent="pursuer_0", n_pursuers=2, max_steps=20, evader="static")
    scripted.reset(seed=0)
    for _ in range(5):
        scripted.step(np.zeros(2, dtype=np.float32))
    assert scripted.parallel.world.speed[1] > 1.0  # the default scripted pursuer flies


def test_unknown_agent_is_refused():
    with pytest.raises(ValueError, match="agent: 'pursuer_5'"):
        SingleAgentView(agent="pursuer_5", n_pursuers=2)


def test_episode_ends_when_the_viewed_agent_is_done():
    env = SingleAgentView(agent="pursuer_0", n_pursuers=2, max_steps=7, evader="static")
    env.reset(seed=0)
    for _t in range(7):
        _, _, term, trunc, _ = env.step(np.array([-1.0, 0.0], dtype=np.float32))
    assert trunc and not term
