"""The ``data`` stage: the offline dataset collected with the best stage-1 experts (:mod:`mmots.data`)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from mmots.pipeline.cache import input_dir


def stage_data(config: Mapping[str, Any], work: Path) -> Path:
    """Collect the offline dataset with the best stage-1 experts (``mmots.data.collect``); returns its directory."""
    from mmots.data.collect import CollectConfig, collect_to_disk

    opts = dict(config["options"])
    arena = {**dict(opts.pop("arena", {})), **dict(config["arena"])}
    cfg = CollectConfig(
        **{**opts, "policies": str(input_dir(config, "sac")), "seed": int(config["seed"]), "arena": arena}
    )
    from mmots.data.io import is_dataset_dir

    out = work / "dataset"
    if not is_dataset_dir(out):  # saved atomically: a manifest means a complete table
        collect_to_disk(cfg, out, overwrite=True, progress=bool(config.get("progress", False)))
    return out
