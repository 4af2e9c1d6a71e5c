"""The ``dt`` and ``bc`` stages: stage 2, MAIDT, and the behaviour-cloning baseline on the ``data`` table
(:mod:`mmots.dt`; the paper-literal reading: one model for every team size).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from mmots.pipeline.cache import input_dir


def _train_stage2(config: Mapping[str, Any], work: Path, bc: bool) -> Path:
    from mmots.dt.config import DTConfig
    from mmots.dt.train import train_bc, train_dt

    fields = {**config["options"], "seed": int(config["seed"])}
    train = train_bc if bc else train_dt
    from mmots.dt.model import is_model_dir

    out = work / "model"
    if not is_model_dir(out):  # train_dt commits atomically: a manifest means a finished model
        train(
            str(input_dir(config, "data")),
            out,
            DTConfig(**fields),
            progress=bool(config.get("progress", False)),
        )
    return out


def stage_dt(config: Mapping[str, Any], work: Path) -> Path:
    """Stage 2: train MAIDT on the dataset; returns the model directory ``dt:DIR`` loads."""
    return _train_stage2(config, work, bc=False)


def stage_bc(config: Mapping[str, Any], work: Path) -> Path:
    """The behaviour-cloning baseline on the same dataset; returns the model directory ``bc:DIR`` loads."""
    return _train_stage2(config, work, bc=True)
