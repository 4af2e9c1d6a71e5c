"""Stage 1, MAISAC: one stable-baselines3 ``SAC`` per UAV, trained in lock-step by a multi-agent manager.

```python
from mmots.envs import pursuit_evasion_v0
from mmots.marl import MultiAgentSAC, TrainSACConfig, train_sac

env = pursuit_evasion_v0.parallel_env(mode="train", n_pursuers=2, n_evaders=2)
team = MultiAgentSAC(env, seed=0)              # one SAC per pursuer; static evaders flown by the env
team.learn(episodes=10)
team.models["pursuer_0"]                      # a real stable_baselines3.SAC (SAC.load opens its zip)

train_sac(TrainSACConfig(seed=0, timesteps=100_000), "runs/sac0")   # what `mmots train-sac` runs
```

Modules: ``manager`` (the lock-step loop, :class:`MultiAgentSAC`, :class:`TeamCallback`; independent
learners or one shared network, ``sharing``), ``_sb3`` (one SB3 ``SAC`` stepped through SB3's public API,
and reading its zips without unpickling), ``outputs`` (the run directory, policy sets), ``callbacks``
(episodes.csv, best policy, checkpoints, TensorBoard, progress bar), ``checkpoint`` (atomic whole-team
checkpoints and resume), ``normalize`` (the fixed observation scaling inside each policy), ``policy``
(:class:`SACExpertPolicy`, the stage-1 experts behind the shared ``Policy`` interface), ``config``
(:class:`TrainSACConfig`), ``train`` (:func:`train_sac`, ``touch DIR/STOP`` ends a run cleanly), ``report``
(the Fig. 4-style curve and check flights of a set of ``train-sac`` runs).

Hyper-parameters. The paper's Table 1: learning rate 3e-4, gamma 0.99, tau 0.01, initial entropy
coefficient 0.2 with automatic tuning (``ent_coef="auto_0.2"``, target entropy -2), replay buffer 5e5,
batch 256. Our choices for a CPU, by measurement (the sweep is in ``results/sizing.md``):
**[64, 64] hidden units, train_freq=1, gradient_steps=1** (one update per environment step, as in the paper's
Algorithm 1), cheaper than SB3's default width for an observation of only 28 numbers; **one torch thread** per
process (more threads were slower, ``results/sizing.md``), so seeds run as parallel processes instead.
``learning_starts=1000`` uniform random steps fill the buffers first.

Scaling a trained team to more pursuers: :class:`SACExpertPolicy` routes ``pursuer_i`` to the model of
trained pursuer ``i mod n_trained`` (and likewise for evaders).

Names are imported lazily, so that reading a ``TrainSACConfig`` does not pay for stable-baselines3 and torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mmots._lazy import lazy_exports

if TYPE_CHECKING:  # the names as type checkers see them
    from mmots.marl.callbacks import (
        BestPolicyCallback,
        EpisodeCSVLogger,
        TeamCheckpointCallback,
        TeamProgressBar,
        TeamTensorBoard,
    )
    from mmots.marl.checkpoint import (
        CheckpointError,
        latest_checkpoint,
        load_checkpoint,
        save_checkpoint,
        verify_checkpoint,
    )
    from mmots.marl.config import STAGE1_ARENA, TrainSACConfig
    from mmots.marl.manager import DEFAULT_SAC_KWARGS, EpisodeRecord, MultiAgentSAC, TeamCallback
    from mmots.marl.normalize import ObsNormalizer
    from mmots.marl.outputs import save_models
    from mmots.marl.policy import SACExpertPolicy
    from mmots.marl.train import train_sac

_EXPORTS = {
    "BestPolicyCallback": "mmots.marl.callbacks",
    "TeamCheckpointCallback": "mmots.marl.callbacks",
    "EpisodeCSVLogger": "mmots.marl.callbacks",
    "TeamProgressBar": "mmots.marl.callbacks",
    "TeamTensorBoard": "mmots.marl.callbacks",
    "save_models": "mmots.marl.outputs",
    "CheckpointError": "mmots.marl.checkpoint",
    "latest_checkpoint": "mmots.marl.checkpoint",
    "load_checkpoint": "mmots.marl.checkpoint",
    "save_checkpoint": "mmots.marl.checkpoint",
    "verify_checkpoint": "mmots.marl.checkpoint",
    "STAGE1_ARENA": "mmots.marl.config",
    "TrainSACConfig": "mmots.marl.config",
    "DEFAULT_SAC_KWARGS": "mmots.marl.manager",
    "EpisodeRecord": "mmots.marl.manager",
    "MultiAgentSAC": "mmots.marl.manager",
    "TeamCallback": "mmots.marl.manager",
    "ObsNormalizer": "mmots.marl.normalize",
    "SACExpertPolicy": "mmots.marl.policy",
    "train_sac": "mmots.marl.train",
}
__getattr__ = lazy_exports(__name__, _EXPORTS)

__all__ = [
    "DEFAULT_SAC_KWARGS",
    "STAGE1_ARENA",
    "BestPolicyCallback",
    "CheckpointError",
    "EpisodeCSVLogger",
    "EpisodeRecord",
    "MultiAgentSAC",
    "ObsNormalizer",
    "SACExpertPolicy",
    "TeamCallback",
    "TeamCheckpointCallback",
    "TeamProgressBar",
    "TeamTensorBoard",
    "TrainSACConfig",
    "latest_checkpoint",
    "load_checkpoint",
    "save_checkpoint",
    "save_models",
    "train_sac",
    "verify_checkpoint",
]


def register_builtins() -> None:
    """Register this package's policy kind ``sac`` (a string, imported on first use; called by
    :func:`mmots.registry.load_plugins`)."""
    from mmots.registry import POLICY_KINDS

    POLICY_KINDS.register_default("sac", "mmots.marl.policy:SACExpertPolicy")
