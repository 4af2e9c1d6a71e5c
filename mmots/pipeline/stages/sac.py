"""The ``sac`` stage: stage 1, the MAISAC experts (:mod:`mmots.marl`)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any


def stage_sac(config: Mapping[str, Any], work: Path) -> Path:
    """Stage 1: train the MAISAC experts (``mmots.marl.train_sac``); returns the ``train-sac`` directory.

    An interrupted run resumes from its last whole-team checkpoint inside ``work``.
    """
    from mmots.marl.config import TrainSACConfig
    from mmots.marl.train import train_sac

    opts = dict(config["options"])
    arena = {**dict(opts.pop("arena", {})), **dict(config["arena"])}
    cfg = TrainSACConfig.from_dict(
        {
            **opts,
            "arena": arena,
            "seed": int(config["seed"]),
            "progress_bar": bool(config.get("progress", False)),
        }
    )
    from mmots.marl.outputs import run_complete

    out = work / "run"
    if not run_complete(out):
        train_sac(cfg, out, resume=True)  # with no checkpoint yet, resume=True starts fresh
    return out
