"""Observation normalisation for the SAC learners: a fixed physical scaling, saved inside each policy.

The environment gives observations in physical units (lidar metres up to 50 m, a target distance up to
the site diagonal, angles in rad), which differ by two orders of magnitude. The learners see them mapped
affinely onto about ``[-1, 1]``::

    normalised = (obs - offset) / scale,   offset = (high + low) / 2,   scale = (high - low) / 2

with ``low``/``high`` the observation space bounds of the environment. Where a bound is infinite the
arena's physical bound is used instead (lidar range for distances read by the lidar, the site diagonal
for the target distance, pi for angles).

Why fixed and not running statistics: the scaling is known exactly from the arena, it is the same for
every seed and every agent, it never drifts during training (so replay-buffer samples collected early are
scaled the same way as late ones), and it needs no state in checkpoints.

Where it lives: the scaling is a tiny ``torch`` module, :class:`ObsNormalizer`, used as the SB3
``features_extractor_class`` of every learner. Its ``offset``/``scale`` are registered buffers, so they
travel inside the SAC ``.zip`` (policy ``state_dict`` and ``policy_kwargs``): ``SAC.load(zip).predict(obs)``
takes raw physical observations, and the replay buffers hold observations exactly as the environment
produced them. ``normalization.json`` beside the zips records the same numbers for other tools.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from mmots._fs import atomic_write_json
from mmots.policy import OBS_DIM

NORMALIZATION_FILE = "normalization.json"


class ObsNormalizer(BaseFeaturesExtractor):
    """SB3 features extractor: ``float32 [B, 28]`` physical observations -> ``(obs - offset) / scale``."""

    # registered buffers (``register_buffer`` in ``__init__``)
    offset: torch.Tensor
    scale: torch.Tensor

    def __init__(self, observation_space: spaces.Box, offset: Sequence[float], scale: Sequence[float]):
        dim = int(np.prod(observation_space.shape))
        super().__init__(observation_space, features_dim=dim)
        off = torch.as_tensor(np.asarray(offset, dtype=np.float32).reshape(dim))
        sc = torch.as_tensor(np.asarray(scale, dtype=np.float32).reshape(dim))
        if not bool(torch.all(sc > 0)):
            raise ValueError(f"scale: every entry must be > 0, got {sc.tolist()}")
        self.register_buffer("offset", off)
        self.register_buffer("scale", sc)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return ((observations.flatten(1) - self.offset) / self.scale).float()


def physical_bounds(arena: Any | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Physical ``(low, high)`` of the 28 observation entries for an ``ArenaConfig`` (default arena if None).

    Entries: 24 lidar distances (m, ``[0, lidar_range]``), target distance (m, ``[0, site diagonal]``),
    min lidar (m), heading (rad), bearing to target (rad).
    """
    lidar_range = float(getattr(arena, "lidar_range", 50.0))
    diag = math.hypot(float(getattr(arena, "site_width", 610.0)), float(getattr(arena, "site_height", 430.0)))
    low = np.zeros(OBS_DIM, dtype=np.float64)
    high = np.full(OBS_DIM, lidar_range, dtype=np.float64)
    high[24] = diag
    low[26:] = -math.pi
    high[26:] = math.pi
    return low, high


def scaling_from_space(space: spaces.Space, arena: Any | None = None) -> tuple[list[float], list[float]]:
    """``(offset, scale)`` lists (28 each) from a Box's bounds; infinite bounds use :func:`physical_bounds`."""
    if not isinstance(space, spaces.Box) or tuple(space.shape) != (OBS_DIM,):
        raise ValueError(f"observation_space: expected Box of shape ({OBS_DIM},), got {space!r}")
    plow, phigh = physical_bounds(arena)
    low = np.where(np.isfinite(space.low), space.low, plow).astype(np.float64)
    high = np.where(np.isfinite(space.high), space.high, phigh).astype(np.float64)
    # A bound far beyond the physics (e.g. 1e6) would squash the entry to ~0: clip to the physical bound.
    low = np.maximum(low, plow)
    high = np.minimum(high, phigh)
    bad = np.flatnonzero(high <= low)
    if bad.size:
        raise ValueError(f"observation_space: empty range at entries {bad.tolist()}")
    offset = (high + low) / 2.0
    scale = (high - low) / 2.0
    return [float(v) for v in offset], [float(v) for v in scale]


def normalizer_policy_kwargs(offset: Sequence[float], scale: Sequence[float]) -> dict[str, Any]:
    """The SB3 ``policy_kwargs`` entries that install :class:`ObsNormalizer` with these numbers."""
    return {
        "features_extractor_class": ObsNormalizer,
        "features_extractor_kwargs": {"offset": list(offset), "scale": list(scale)},
    }


def normalization_of(model: Any) -> dict[str, list[float]]:
    """``{"offset": [...], "scale": [...]}`` of an SB3 model whose actor uses :class:`ObsNormalizer`."""
    fe = model.policy.actor.features_extractor
    if not isinstance(fe, ObsNormalizer):
        raise ValueError(f"model: its features extractor is {type(fe).__name__}, not ObsNormalizer")
    return {"offset": fe.offset.tolist(), "scale": fe.scale.tolist()}


def apply_normalization(obs: np.ndarray, norm: Mapping[str, Sequence[float]]) -> np.ndarray:
    """Apply a saved normalisation to ``float32 [..., 28]`` observations (what the networks see)."""
    off = np.asarray(norm["offset"], dtype=np.float32)
    sc = np.asarray(norm["scale"], dtype=np.float32)
    return ((np.asarray(obs, dtype=np.float32) - off) / sc).astype(np.float32)


def write_normalization(directory: str | os.PathLike, norm: Mapping[str, Sequence[float]]) -> Path:
    """Write ``normalization.json`` (kind, formula, offset, scale) into ``directory``; returns the path."""
    path = Path(directory) / NORMALIZATION_FILE
    payload = {
        "kind": "fixed_physical_bounds",
        "formula": "(obs - offset) / scale",
        "offset": [float(v) for v in norm["offset"]],
        "scale": [float(v) for v in norm["scale"]],
    }
    return atomic_write_json(path, payload)


def read_normalization(directory: str | os.PathLike) -> dict[str, list[float]]:
    """Read ``normalization.json`` from ``directory`` (``ValueError`` when missing or malformed)."""
    path = Path(directory) / NORMALIZATION_FILE
    try:
        d = json.loads(path.read_text())
        return {"offset": [float(v) for v in d["offset"]], "scale": [float(v) for v in d["scale"]]}
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(f"normalization: cannot read {path}: {e}") from e
