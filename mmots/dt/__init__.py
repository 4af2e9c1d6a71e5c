"""Stage 2 of MMOTS: MAIDT, a GPT-2 Decision Transformer per UAV trained on the offline table, and its baseline.

- :mod:`mmots.dt.config`    ``DTConfig``, the run's settings (frozen, validated, one-line help per field)
- :mod:`mmots.dt.collator`  ``Trajectories`` and ``WindowCollator``: K-step windows of the table
- :mod:`mmots.dt.model`     ``build_model``/``load_model``: ``DecisionTransformerModel`` with flight metadata
- :mod:`mmots.dt.train`     ``train_dt``/``train_bc``: a Hugging Face ``Trainer`` on eq. (21), atomic save
- :mod:`mmots.dt.policy`    ``DecisionTransformerPolicy``/``BCPolicy``: stateful, batched flying policies

Names are imported lazily so that ``import mmots.dt`` does not pay for ``transformers``.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "DTConfig": "mmots.dt.config",
    "Trajectories": "mmots.dt.collator",
    "WindowCollator": "mmots.dt.collator",
    "WindowDataset": "mmots.dt.collator",
    "ModelMeta": "mmots.dt.model",
    "build_model": "mmots.dt.model",
    "load_model": "mmots.dt.model",
    "model_meta": "mmots.dt.model",
    "train_dt": "mmots.dt.train",
    "train_bc": "mmots.dt.train",
    "TrainResult": "mmots.dt.train",
    "action_mse": "mmots.dt.train",
    "DecisionTransformerPolicy": "mmots.dt.policy",
    "BCPolicy": "mmots.dt.policy",
    "synthetic_table": "mmots.dt.synthetic",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'mmots.dt' has no attribute {name!r}")


def register_builtins() -> None:
    """Register this package's policy kinds ``dt``, ``bc`` and ``team`` (``team:DIR``, one dt/bc model per team
    size; strings, imported on first use; called by :func:`mmots.registry.load_plugins`)."""
    from mmots.registry import POLICY_KINDS

    POLICY_KINDS.register_default("dt", "mmots.dt.policy:DecisionTransformerPolicy")
    POLICY_KINDS.register_default("bc", "mmots.dt.policy:BCPolicy")
    POLICY_KINDS.register_default("team", "mmots.dt.team:TeamPolicy")
