"""Whole-team checkpoints at episode boundaries, written atomically, and resuming from them.

A checkpoint ``<root>/ep<NNNNNN>/`` (``NNNNNN`` = finished episodes) holds, for every learner, its SB3
zip (``<agent_id>.zip``: networks, optimisers, entropy coefficient, counters) and its replay buffer
(``<agent_id>.replay.npz``, only the filled part), plus ``rng.pkl`` (python ``random``, numpy's global
generator, torch's CPU generator, each learner's action-space generator and action noise, the env's
``np_random``), ``manager.json`` (the manager's counters and the team callbacks' state) and, written
last, ``manifest.json`` with the SHA-256 of every file. Everything goes into a temporary sibling
directory first, which is renamed into place only when complete, so a run killed at any moment leaves
either the old set of checkpoints or the new one.

SB3's own ``save``/``save_replay_buffer`` write in place and keep no RNG state; this
module wraps them into one unit. :func:`latest_checkpoint` returns the newest checkpoint that verifies,
warning about (and skipping) incomplete or corrupt newer ones; :func:`verify_checkpoint` raises
:class:`CheckpointError` naming what is wrong.
"""

from __future__ import annotations

import json
import os
import pickle
import random
import re
import shutil
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer

from mmots._fs import MANIFEST, atomic_dir, atomic_write_json, file_sha256
from mmots.marl.manager import MultiAgentSAC, placeholder_env

FORMAT_VERSION = 1
_NAME = re.compile(r"^ep(\d{6,})$")
_BUFFER_FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


class CheckpointError(ValueError):
    """A checkpoint is missing, incomplete or corrupt (the message says which file and why)."""


def save_replay_buffer(buffer: ReplayBuffer, path: str | os.PathLike) -> None:
    """Save the filled part of an SB3 ``ReplayBuffer`` (``.npz``; unfilled rows are zeros and skipped)."""
    n = buffer.buffer_size if buffer.full else buffer.pos
    arrays = {k: getattr(buffer, k)[:n] for k in _BUFFER_FIELDS if getattr(buffer, k, None) is not None}
    with open(path, "wb") as f:
        np.savez(f, pos=np.int64(buffer.pos), full=np.bool_(buffer.full), **arrays)


def load_replay_buffer(buffer: ReplayBuffer, path: str | os.PathLike) -> None:
    """Fill an SB3 ``ReplayBuffer`` of the same size and spaces from :func:`save_replay_buffer`'s file."""
    with np.load(path) as z:
        pos, full = int(z["pos"]), bool(z["full"])
        for k in _BUFFER_FIELDS:
            if k in z.files:
                arr = z[k]
                target = getattr(buffer, k)
                if arr.shape[1:] != target.shape[1:] or len(arr) > len(target):
                    raise CheckpointError(
                        f"{path}: replay field {k} has shape {arr.shape}, buffer {target.shape}"
                    )
                target[: len(arr)] = arr
    buffer.pos, buffer.full = pos, full


def rng_state(manager: MultiAgentSAC) -> dict[str, Any]:
    """Every random state the run draws from (see the module docstring)."""
    env_rng = getattr(manager.env, "np_random", None)
    return {
        "python": random.getstate(),
        "numpy": np.random.get_state(),
        "torch": torch.get_rng_state(),
        "action_space": {a: m.action_space.np_random.bit_generator.state for a, m in manager.models.items()},
        "action_noise": {a: m.action_noise for a, m in manager.models.items()},
        "env": env_rng.bit_generator.state if isinstance(env_rng, np.random.Generator) else None,
    }


def set_rng_state(manager: MultiAgentSAC, state: Mapping[str, Any]) -> None:
    """Restore what :func:`rng_state` captured (after every ``SAC.load``, which reseeds the globals)."""
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])
    for a, m in manager.models.items():
        m.action_space.np_random.bit_generator.state = state["action_space"][a]
        m.action_noise = state["action_noise"][a]
    env_rng = getattr(manager.env, "np_random", None)
    if state.get("env") is not None and isinstance(env_rng, np.random.Generator):
        env_rng.bit_generator.state = state["env"]


def save_checkpoint(
    manager: MultiAgentSAC, root: str | os.PathLike, extra: Mapping[str, Any] | None = None, keep: int = 2
) -> Path:
    """Write a complete checkpoint of ``manager`` under ``root`` and prune to the newest ``keep``.

    Call at an episode boundary. ``extra`` (JSON-able, e.g. team callback states) goes into
    ``manager.json``. Returns the checkpoint directory.
    """
    if manager.in_episode:
        raise ValueError("manager: checkpoints are taken at episode boundaries (an episode is running)")
    if not isinstance(keep, int) or keep < 1:
        raise ValueError(f"keep: expected an integer >= 1, got {keep!r}")
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    name = f"ep{manager.num_episodes:06d}"
    # a checkpoint of the same episode (e.g. taken again after a resume) is swapped out whole
    with atomic_dir(root / name) as staged:
        tmp = staged.path
        for a, m in manager.models.items():
            m.save(tmp / f"{a}.zip")
            assert m.replay_buffer is not None  # SAC builds its buffer in _setup_model
            save_replay_buffer(m.replay_buffer, tmp / f"{a}.replay.npz")
        with open(tmp / "rng.pkl", "wb") as f:
            pickle.dump(rng_state(manager), f)
        atomic_write_json(tmp / "manager.json", {"manager": manager.state(), "extra": dict(extra or {})})
        files = sorted(p.name for p in tmp.iterdir() if not p.name.startswith("."))
        staged.manifest = {
            "format": FORMAT_VERSION,
            "kind": "mmots.marl.checkpoint",
            "episode": manager.num_episodes,
            "num_timesteps": manager.num_timesteps,
            "learners": list(manager.learner_ids),
            "files": {fn: file_sha256(tmp / fn) for fn in files},
        }
    final = root / name
    for stale in list_checkpoints(root)[:-keep]:
        shutil.rmtree(stale, ignore_errors=True)
    return final


def list_checkpoints(root: str | os.PathLike) -> list[Path]:
    """Checkpoint directories under ``root`` (complete or not), oldest first."""
    root = Path(root)
    if not root.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in root.iterdir() if p.is_dir() and (m := _NAME.match(p.name))]
    return [p for _, p in sorted(found)]


def verify_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """Return the manifest of a complete, intact checkpoint; else raise :class:`CheckpointError`."""
    path = Path(path)
    if not path.is_dir():
        raise CheckpointError(f"checkpoint {path}: no such directory")
    mpath = path / MANIFEST
    if not mpath.is_file():
        raise CheckpointError(f"checkpoint {path}: incomplete, {MANIFEST} is missing")
    try:
        manifest = json.loads(mpath.read_text())
        files = manifest["files"]
    except (ValueError, KeyError, TypeError) as e:
        raise CheckpointError(f"checkpoint {path}: unreadable {MANIFEST} ({e})") from e
    if manifest.get("format") != FORMAT_VERSION:
        raise CheckpointError(
            f"checkpoint {path}: format {manifest.get('format')!r}, expected {FORMAT_VERSION}"
        )
    for fn, digest in files.items():
        fp = path / fn
        if not fp.is_file():
            raise CheckpointError(f"checkpoint {path}: file {fn} is missing")
        if file_sha256(fp) != digest:
            raise CheckpointError(f"checkpoint {path}: file {fn} is corrupt (SHA-256 mismatch)")
    return manifest


def latest_checkpoint(root: str | os.PathLike) -> Path:
    """The newest checkpoint under ``root`` that verifies; newer broken ones are skipped with a warning.

    Raises :class:`CheckpointError` when there is none.
    """
    candidates = list_checkpoints(root)
    for path in reversed(candidates):
        try:
            verify_checkpoint(path)
            return path
        except CheckpointError as e:
            warnings.warn(f"{e}; falling back to the previous checkpoint", stacklevel=2)
    raise CheckpointError(
        f"checkpoints {Path(root)}: no complete checkpoint to resume from"
        + (f" ({len(candidates)} found, all incomplete or corrupt)" if candidates else " (none found)")
    )


def load_checkpoint(
    path: str | os.PathLike,
    env: Any,
    tensorboard_log: str | None = None,
    device: str = "cpu",
    **manager_kwargs: Any,
) -> tuple[MultiAgentSAC, dict[str, Any]]:
    """Rebuild the manager saved in checkpoint ``path`` on ``env``; returns ``(manager, extra)``.

    ``manager_kwargs`` are the :class:`MultiAgentSAC` arguments of the original run (``sac_kwargs``,
    ``fixed_policies``, ...); learners, seed and counters come from the checkpoint.
    """
    path = Path(path)
    verify_checkpoint(path)
    saved = json.loads((path / "manager.json").read_text())
    state = saved["manager"]
    models: dict[str, SAC] = {}
    for a in state["learners"]:
        m = SAC.load(path / f"{a}.zip", env=placeholder_env(env, a), device=device)
        assert m.replay_buffer is not None  # SAC.load builds the (empty) buffer in _setup_model
        load_replay_buffer(m.replay_buffer, path / f"{a}.replay.npz")
        models[a] = m
    manager = MultiAgentSAC(
        env,
        learners=state["learners"],
        seed=int(state["seed"]),
        models=models,
        tensorboard_log=tensorboard_log,
        device=device,
        **manager_kwargs,
    )
    manager.load_state(state)
    with open(path / "rng.pkl", "rb") as f:
        set_rng_state(manager, pickle.load(f))
    return manager, dict(saved.get("extra", {}))
