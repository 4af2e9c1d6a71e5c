"""The pursuit-evasion arena: configuration, physics, lidar, obstacle layouts, behaviours and views.

- :class:`ArenaConfig` — one validated frozen dataclass with every setting (units in the field docs)
- :mod:`pursuit_evasion_v0` — the PettingZoo ``ParallelEnv`` (``parallel_env``) and its AEC ``env``;
  its module docstring is the environment's documentation page
- :class:`SingleAgentView` — a Gymnasium env over one UAV (registered as ``mmots/PursuitEvasion-v0``)
- :mod:`behaviours` — ``static``/``avoid``/``flee`` evaders and the scripted pursuer, as policies
- :func:`plot_trajectories` — a Fig. 6-style trajectory plot
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import gymnasium

from mmots._lazy import lazy_exports

if TYPE_CHECKING:  # pragma: no cover
    from mmots.envs import pursuit_evasion_v0
    from mmots.envs.behaviours import make_behaviour
    from mmots.envs.config import FIG6_EVADER, FIG6_PURSUERS, ArenaConfig, make_config
    from mmots.envs.render import plot_trajectories
    from mmots.envs.single_agent import SingleAgentView

_EXPORTS = {
    "make_behaviour": "mmots.envs.behaviours",
    "FIG6_EVADER": "mmots.envs.config",
    "FIG6_PURSUERS": "mmots.envs.config",
    "ArenaConfig": "mmots.envs.config",
    "make_config": "mmots.envs.config",
    "plot_trajectories": "mmots.envs.render",
    "SingleAgentView": "mmots.envs.single_agent",
}
__getattr__ = lazy_exports(__name__, _EXPORTS, submodules=("pursuit_evasion_v0",))

ENV_ID = "mmots/PursuitEvasion-v0"
if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="mmots.envs.single_agent:SingleAgentView")

__all__ = [
    "ArenaConfig",
    "ENV_ID",
    "FIG6_EVADER",
    "FIG6_PURSUERS",
    "SingleAgentView",
    "make_behaviour",
    "make_config",
    "plot_trajectories",
    "pursuit_evasion_v0",
]
