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


def register_builtins() -> None:
    """Register this package's names: the evader behaviours, the obstacle layouts and the scripted, random and
    hover policy kinds (strings, imported on first use; called by :func:`mmots.registry.load_plugins`)."""
    from mmots.registry import EVADER_BEHAVIOURS, OBSTACLE_LAYOUTS, POLICY_KINDS

    POLICY_KINDS.register_default("scripted", "mmots.envs.behaviours:ScriptedPursuer")
    POLICY_KINDS.register_default("random", "mmots.policy:RandomPolicy")
    POLICY_KINDS.register_default("hover", "mmots.policy:HoverPolicy")
    POLICY_KINDS.register_default("scripted-detour", "mmots.envs.behaviours:DetourPursuer")  # around clutter
    # registration order is the row order of the tables (the default protocol's evader first)
    EVADER_BEHAVIOURS.register_default("avoid", "mmots.envs.behaviours:AvoidBehaviour")
    EVADER_BEHAVIOURS.register_default("flee", "mmots.envs.behaviours:FleeBehaviour")
    EVADER_BEHAVIOURS.register_default("static", "mmots.envs.behaviours:StaticBehaviour")
    OBSTACLE_LAYOUTS.register_default("default", "mmots.envs.layouts:default_layout")
    OBSTACLE_LAYOUTS.register_default("random", "mmots.envs.layouts:random_layout")
    OBSTACLE_LAYOUTS.register_default("empty", "mmots.envs.layouts:empty_layout")
    OBSTACLE_LAYOUTS.register_default("cluttered", "mmots.envs.layouts_clutter:cluttered_layout")
    OBSTACLE_LAYOUTS.register_default(
        "cluttered_random", "mmots.envs.layouts_clutter:cluttered_random_layout"
    )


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
    "register_builtins",
]
