"""mmots: multi-UAV pursuit-evasion trained with offline reinforcement learning (a reproduction of MMOTS).

The pipeline, one sub-package per stage:

- :mod:`mmots.envs`   the 2-D pymunk arena as a PettingZoo ``ParallelEnv`` (``pursuit_evasion_v0``)
- :mod:`mmots.marl`   stage 1, MAISAC: one stable-baselines3 ``SAC`` per UAV, trained in lock-step
- :mod:`mmots.data`   the offline dataset (a Hugging Face ``datasets`` table with returns-to-go)
- :mod:`mmots.dt`     stage 2, MAIDT: a GPT-2 Decision Transformer flown by each pursuer
- :mod:`mmots.eval`   the Table 2 grid, metrics, tables and figures
- :mod:`mmots.pipeline` the reproduce pipeline over all of them, cached stage by stage

:mod:`mmots.policy` holds the one policy interface that all of them share, :mod:`mmots.registry` the
registries of policy kinds, evader behaviours, obstacle layouts and pipeline stages and policies (the
extension points), and :mod:`mmots.rollout` the one batched episode loop used by collection and evaluation.

The names a script needs first are here, imported on first use so that ``import mmots`` stays cheap:
:func:`load_policy` (a ``KIND:PATH`` spec to a policy), :func:`evaluate_grid` (the Table 2 grid) and
:func:`parallel_env` (the PettingZoo environment).
"""

from __future__ import annotations

from mmots._lazy import lazy_exports

__version__ = "0.1.0"

#: the names exported on first use, by the module that holds them (strings, as the registries' are: the base
#: layer names the layers above without importing them)
_EXPORTS = {
    "load_policy": "mmots.registry",
    "evaluate_grid": "mmots.eval.grid",
    "parallel_env": "mmots.envs.pursuit_evasion_v0",
}
__getattr__ = lazy_exports(__name__, _EXPORTS)

__all__ = ["__version__", "evaluate_grid", "load_policy", "parallel_env"]
