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
"""

__version__ = "0.1.0"
