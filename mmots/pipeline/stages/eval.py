"""The ``eval`` stage: one pipeline policy flown over one grid (:mod:`mmots.eval`), once per policy, evader,
layout and pipeline seed; the training stages' artefacts it flies are its inputs.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from mmots.eval.grid import Grid, evaluate_grid
from mmots.registry import PIPELINE_POLICIES


def policy_spec(policy: str, inputs: Mapping[str, str]) -> str:
    """The ``KIND:PATH`` string of pipeline policy ``policy`` given the artefact paths of its training stages."""
    entry = PIPELINE_POLICIES.get(policy)
    return entry.spec.format(artefact=inputs[entry.stage]) if entry.stage else entry.spec


def stage_eval(config: Mapping[str, Any], work: Path) -> Path:
    """Evaluate one policy over the grid; writes a :class:`~mmots.eval.grid.GridResult` into ``work``."""
    grid = Grid.from_dict(config["grid"])
    result = evaluate_grid(
        policy_spec(config["policy"], config["inputs"]),
        grid,
        name=config["policy"],
        pipeline_seed=int(config["seed"]),
        workers=int(config.get("workers_per_grid", 1)),
        checkpoint_dir=work / "cells",  # an interrupted grid resumes cell by cell
        progress=bool(config.get("progress", False)),
    )
    return result.save(work)
