"""A per-agent Gymnasium view of the arena: one UAV learns or acts, the others are flown by given policies.

```python
from mmots.envs import SingleAgentView
env = SingleAgentView(agent="pursuer_0", n_pursuers=2, n_evaders=2, mode="train")
obs, info = env.reset(seed=0)
obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
```

``others`` maps agent ids (or the roles ``"pursuer"``/``"evader"``) to the :class:`~mmots.policy.Policy`
that flies them; other pursuers default to the scripted pursuer and evaders to the arena's ``evader``
behaviour. The episode ends when the viewed agent is terminated or truncated (in train mode any collision
ends it for everyone). This is the view that a single SB3 learner trains on; it is also registered with
Gymnasium as ``mmots/PursuitEvasion-v0``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from mmots.envs.batched import EVADER_INFO_KEYS, INFO_KEYS
from mmots.envs.behaviours import ScriptedPursuer
from mmots.envs.config import ArenaConfig
from mmots.envs.pursuit_evasion_v0 import PursuitEvasionEnv
from mmots.policy import Policy, as_policy, check_infos


class SingleAgentView(gym.Env):
    """Gymnasium env over one agent of a :class:`PursuitEvasionEnv` (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(
        self,
        config: ArenaConfig | Mapping[str, Any] | None = None,
        agent: str = "pursuer_0",
        others: Mapping[str, Policy | Any] | None = None,
        **kwargs: Any,
    ):
        self.parallel = PursuitEvasionEnv(config, **kwargs)
        if agent not in self.parallel.possible_agents:
            raise ValueError(f"agent: {agent!r} is not one of {self.parallel.possible_agents}")
        self.agent = agent
        self.render_mode = self.parallel.render_mode
        self.observation_space = self.parallel.observation_space(agent)
        self.action_space = self.parallel.action_space(agent)
        others = dict(others or {})
        self._drivers: dict[str, Policy] = {}
        for a in self.parallel.possible_agents:
            if a == agent:
                continue
            role = "pursuer" if a.startswith("pursuer") else "evader"
            pol = others.get(a, others.get(role))
            if pol is None and role == "pursuer":
                pol = ScriptedPursuer()
            if pol is not None:
                self._drivers[a] = as_policy(pol)
                served = INFO_KEYS if role == "pursuer" else EVADER_INFO_KEYS
                check_infos(self._drivers[a], served, f"the info of {a}")
        self._obs: dict[str, np.ndarray] = {}
        self._infos: dict[str, dict[str, Any]] = {}

    # read-only on purpose (gymnasium's is settable): the single generator is the arena's
    @property  # type: ignore[misc]
    def np_random(self) -> np.random.Generator:
        return self.parallel.np_random

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._obs, self._infos = self.parallel.reset(seed=seed, options=options)
        for a, pol in self._drivers.items():
            pol.reset([a], self.parallel.np_random)
        return self._obs[self.agent], self._infos[self.agent]

    def step(self, action: Any):
        actions = {self.agent: action}
        for a, pol in self._drivers.items():
            if a in self.parallel.agents:
                actions[a] = pol.act(self._obs[a][None], [self._infos[a]])[0]
        obs, rew, term, trunc, infos = self.parallel.step(actions)
        self._obs.update(obs)
        self._infos.update(infos)
        me = self.agent
        return obs[me], rew[me], bool(term[me]), bool(trunc[me]), infos[me]

    def render(self):
        return self.parallel.render()

    def close(self) -> None:
        self.parallel.close()
