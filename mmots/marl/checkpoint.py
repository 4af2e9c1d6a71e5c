"""Whole-team checkpoints at episode boundaries, written atomically, and resuming from them.

A checkpoint ``<root>/ep<NNNNNN>/`` (``NNNNNN`` = finished episodes) holds, for every learner, its SB3
zip (``<agent_id>.zip``: networks, optimisers, entropy coefficient, counters), its replay buffer
(``<agent_id>.replay.npz``, only the filled part) and the episode-info buffers SB3 would pickle
(``<agent_id>.sb3.json``), plus ``rng.json`` (python ``random``, numpy's global generator, torch's CPU
generator, each learner's action-space generator and action noise, the env's ``np_random``),
``manager.json`` (the manager's counters and the team callbacks' state) and, written last,
``manifest.json`` with the SHA-256 of every file. Everything goes into a temporary sibling directory
first, which is renamed into place only when complete, so a run killed at any moment leaves either the
old set of checkpoints or the new one.

SB3's own ``save``/``save_replay_buffer`` write in place and keep no RNG state; this
module wraps them into one unit.

Nothing is unpickled on resume (format 2, the only one read): every learner is built afresh from the
run's configuration and its zip's weights, optimisers and step count are put back by
:func:`mmots.marl._sb3.restore_sac` (``*.pth`` read with ``torch.load(weights_only=True)``, the plain JSON
of ``data``), the learners' own counters (episodes, gradient steps) from ``manager.json``; RNG states are JSON, replay buffers ``np.load(allow_pickle=False)``. A checkpoint of any other
format is refused by :func:`verify_checkpoint` (a change of layout bumps :data:`FORMAT_VERSION`).
:func:`latest_checkpoint` returns the newest checkpoint that verifies,
warning about (and skipping) incomplete or corrupt newer ones; :func:`verify_checkpoint` raises
:class:`CheckpointError` naming what is wrong.
"""

from __future__ import annotations

import json
import os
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

from mmots._fs import (
    MANIFEST,
    atomic_dir,
    atomic_write_json,
    bad_listed_file,
    file_sha256,
    remove_dead_temporaries,
)
from mmots.marl._sb3 import restore_sac, sb3_episode_state
from mmots.marl.manager import MultiAgentSAC

FORMAT_VERSION = 2
#: checkpoint formats :func:`verify_checkpoint` accepts
READABLE_FORMATS = (FORMAT_VERSION,)
RNG_FILE = "rng.json"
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


#: the largest counter a checkpoint may hold (joint steps, episodes): far above any run, far below overflow
MAX_COUNTER = 2**53


def _int_field(value: Any, where: str, field: str, low: int, high: int) -> int:
    """``value`` as an int in ``[low, high]`` (a 0-d integer array counts), else :class:`CheckpointError`."""
    v = value.item() if isinstance(value, np.ndarray) and value.ndim == 0 else value
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or not low <= int(v) <= high:
        raise CheckpointError(
            f"{where}: field {field}: expected an integer in [{low}, {high}], got {value!r}"
        )
    return int(v)


def load_replay_buffer(buffer: ReplayBuffer, path: str | os.PathLike) -> None:
    """Fill an SB3 ``ReplayBuffer`` of the same size and spaces from :func:`save_replay_buffer`'s file.

    Every field is checked before the buffer changes: ``pos`` an integer in ``[0, buffer_size]`` (below it
    when ``full``), ``full`` a boolean, each array numeric, finite, of the buffer's shape and exactly as long
    as the filled part; else :class:`CheckpointError` naming the file and the field.
    """
    size = int(buffer.buffer_size)
    try:
        with np.load(path, allow_pickle=False) as z:
            full_arr = z["full"]
            if full_arr.dtype != np.bool_ or full_arr.ndim != 0:
                raise CheckpointError(f"{path}: field full: expected a boolean, got {full_arr!r}")
            full = bool(full_arr)
            pos = _int_field(z["pos"], str(path), "pos", 0, size - 1 if full else size)
            n = size if full else pos
            arrays = {}
            for k in _BUFFER_FIELDS:
                if k in z.files:
                    arr = z[k]
                    target = getattr(buffer, k)
                    if arr.dtype.kind not in "biuf":
                        raise CheckpointError(f"{path}: field {k}: expected numbers, got dtype {arr.dtype}")
                    if arr.shape[1:] != target.shape[1:] or len(arr) != n:
                        raise CheckpointError(
                            f"{path}: field {k}: shape {arr.shape}, expected {(n, *target.shape[1:])} "
                            f"(pos {pos}, full {full})"
                        )
                    if arr.dtype.kind == "f" and not np.isfinite(arr).all():
                        raise CheckpointError(f"{path}: field {k}: holds NaN or inf")
                    arrays[k] = arr
    except CheckpointError:
        raise
    except (OSError, ValueError, KeyError, EOFError) as e:  # allow_pickle=False refuses object arrays
        raise CheckpointError(f"{path}: not a valid replay buffer ({type(e).__name__}: {e})") from e
    for k, arr in arrays.items():
        getattr(buffer, k)[: len(arr)] = arr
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


def _noise_json(noise: Any) -> Any:
    if noise is None:
        return None
    fields: dict[str, Any] = {}
    for k, v in vars(noise).items():
        if v is None:
            fields[k] = None
            continue
        if isinstance(v, type) and issubclass(v, np.generic):  # e.g. OrnsteinUhlenbeckActionNoise._dtype
            fields[k] = {"numpy_type": np.dtype(v).str}
            continue
        arr = np.asarray(v)
        if arr.dtype.kind not in "biuf":
            raise ValueError(f"action_noise: cannot checkpoint {type(noise).__name__}.{k} = {v!r}")
        fields[k] = {"dtype": arr.dtype.str, "shape": list(arr.shape), "values": arr.ravel().tolist()}
    return {"class": type(noise).__name__, "fields": fields}


def rng_state_json(manager: MultiAgentSAC) -> dict[str, Any]:
    """:func:`rng_state` as plain JSON (lists, ints, hex), what ``rng.json`` holds."""
    st = rng_state(manager)
    version, internal, gauss = st["python"]
    name, keys, pos, has_gauss, cached = st["numpy"]
    return {
        "python": [version, list(internal), gauss],
        "numpy": [name, [int(k) for k in keys], int(pos), int(has_gauss), float(cached)],
        "torch": bytes(st["torch"].numpy().tobytes()).hex(),
        "action_space": st["action_space"],
        "action_noise": {a: _noise_json(n) for a, n in st["action_noise"].items()},
        "env": st["env"],
    }


def _set_noise(model: SAC, saved: Any, where: str) -> None:
    if saved is None:
        model.action_noise = None
        return
    noise = model.action_noise
    if noise is None or type(noise).__name__ != saved.get("class"):
        raise CheckpointError(f"{where}: action noise {saved.get('class')!r} is not the configured {noise!r}")
    for k, f in saved["fields"].items():
        if f is None:
            setattr(noise, k, None)
            continue
        if "numpy_type" in f:
            setattr(noise, k, np.dtype(f["numpy_type"]).type)
            continue
        arr = np.asarray(f["values"], dtype=np.dtype(f["dtype"])).reshape(f["shape"])
        setattr(noise, k, arr if arr.ndim else arr.dtype.type(arr))


def _check_mt19937(keys: Any, pos: Any, where: str, field: str) -> None:
    """An MT19937 state: 624 words in ``[0, 2**32)`` and a position in ``[0, 624]``."""
    if not isinstance(keys, (list, tuple)) or len(keys) != 624:
        raise CheckpointError(f"{where}: field {field}: expected 624 state words")
    for i, k in enumerate(keys):
        _int_field(k, where, f"{field}[{i}]", 0, 2**32 - 1)
    _int_field(pos, where, f"{field} position", 0, 624)


def check_rng_state_json(state: Any, where: str = RNG_FILE) -> None:
    """Range-check ``rng.json`` before anything is restored (an out-of-range word would raise deep inside
    numpy or ``random``): :class:`CheckpointError` naming the file and the field."""
    if not isinstance(state, dict):
        raise CheckpointError(f"{where}: expected a JSON object")
    try:
        version, internal, gauss = state["python"]
        _int_field(version, where, "python version", 3, 3)
        if not isinstance(internal, list) or len(internal) != 625:
            raise CheckpointError(f"{where}: field python: expected 625 state words")
        _check_mt19937(internal[:624], internal[624], where, "python")
        if gauss is not None and not (isinstance(gauss, float) and np.isfinite(gauss)):
            raise CheckpointError(f"{where}: field python gauss: expected a finite number or null")
        name, keys, pos, has_gauss, cached = state["numpy"]
        if name != "MT19937":
            raise CheckpointError(f"{where}: field numpy: expected 'MT19937', got {name!r}")
        _check_mt19937(keys, pos, where, "numpy")
        _int_field(has_gauss, where, "numpy has_gauss", 0, 1)
        if not isinstance(cached, (int, float)) or not np.isfinite(cached):
            raise CheckpointError(f"{where}: field numpy cached: expected a finite number, got {cached!r}")
        if not isinstance(state["torch"], str):
            raise CheckpointError(f"{where}: field torch: expected a hex string")
        for field in ("action_space", "action_noise"):
            if not isinstance(state[field], dict):
                raise CheckpointError(f"{where}: field {field}: expected an object per learner")
    except (KeyError, TypeError, ValueError) as e:
        if isinstance(e, CheckpointError):
            raise
        raise CheckpointError(f"{where}: not a valid RNG state ({type(e).__name__}: {e})") from None


def set_rng_state_json(manager: MultiAgentSAC, state: Mapping[str, Any], where: str = RNG_FILE) -> None:
    """Restore what :func:`rng_state_json` wrote (after the models are built, which reseeds the globals).
    It is range-checked first (:func:`check_rng_state_json`)."""
    check_rng_state_json(state, where)
    try:
        version, internal, gauss = state["python"]
        random.setstate((int(version), tuple(int(v) for v in internal), gauss))
        name, keys, pos, has_gauss, cached = state["numpy"]
        np.random.set_state(
            (str(name), np.asarray(keys, dtype=np.uint32), int(pos), int(has_gauss), float(cached))
        )
        torch.set_rng_state(torch.frombuffer(bytearray(bytes.fromhex(state["torch"])), dtype=torch.uint8))
        for a, m in manager.models.items():
            m.action_space.np_random.bit_generator.state = state["action_space"][a]
            _set_noise(m, state["action_noise"][a], where)
        env_rng = getattr(manager.env, "np_random", None)
        if state.get("env") is not None and isinstance(env_rng, np.random.Generator):
            env_rng.bit_generator.state = state["env"]
    except (KeyError, TypeError, ValueError, RuntimeError, OverflowError, IndexError) as e:
        raise CheckpointError(f"{where}: not a valid RNG state ({type(e).__name__}: {e})") from e


def load_rng_file(manager: MultiAgentSAC, path: Path) -> None:
    """Restore the RNG states of checkpoint ``path`` from its ``rng.json``."""
    js = path / RNG_FILE
    try:
        state = json.loads(js.read_text())
    except (OSError, ValueError) as e:
        raise CheckpointError(f"{js}: unreadable ({e})") from e
    set_rng_state_json(manager, state, str(js))


def restore_learner(model: SAC, path: Path, name: str, stats_window_size: int = 100) -> dict[str, Any]:
    """Put learner ``name`` of checkpoint ``path`` back into the freshly built ``model`` (no pickle).
    Returns its zip's plain ``data`` entries (:func:`mmots.marl._sb3.restore_sac`)."""
    state_file = path / f"{name}.sb3.json"
    try:
        episode_state = json.loads(state_file.read_text())
    except (OSError, ValueError) as e:
        raise CheckpointError(f"{state_file}: unreadable ({e})") from e
    try:
        data = restore_sac(model, path / f"{name}.zip", episode_state, stats_window_size)
    except ValueError as e:
        raise CheckpointError(str(e)) from e
    assert model.replay_buffer is not None  # SAC builds its buffer in _setup_model
    load_replay_buffer(model.replay_buffer, path / f"{name}.replay.npz")
    return data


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
    remove_dead_temporaries(root)  # checkpoints a killed writer left half-written, under any name
    name = f"ep{manager.num_episodes:06d}"
    # a checkpoint of the same episode (e.g. taken again after a resume) is swapped out whole
    with atomic_dir(root / name) as staged:
        tmp = staged.path
        for a, m in manager.models.items():
            m.save(tmp / f"{a}.zip")
            assert m.replay_buffer is not None  # SAC builds its buffer in _setup_model
            save_replay_buffer(m.replay_buffer, tmp / f"{a}.replay.npz")
            atomic_write_json(tmp / f"{a}.sb3.json", sb3_episode_state(m))
        atomic_write_json(tmp / RNG_FILE, rng_state_json(manager))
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
    if manifest.get("format") not in READABLE_FORMATS:
        raise CheckpointError(
            f"checkpoint {path}: format {manifest.get('format')!r}, expected one of {READABLE_FORMATS}"
        )
    if not isinstance(files, dict):
        raise CheckpointError(f"checkpoint {path}: unreadable {MANIFEST} (files is not an object)")
    bad = bad_listed_file(path, files)
    if bad is not None:
        fn, why = bad
        detail = " (SHA-256 mismatch)" if why == "corrupt" else ""
        raise CheckpointError(f"checkpoint {path}: file {fn} is {why}{detail}")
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
        + (
            f" ({len(candidates)} found, all incomplete, corrupt or of another format)"
            if candidates
            else " (none found)"
        )
    )


def purge_tensorboard_from(logger: Any, step: int) -> None:
    """Restart the TensorBoard writers of an SB3 ``logger`` with ``purge_step=step``.

    A resumed run logs again the steps between its checkpoint and the moment the earlier process died;
    the writer's first event then tells TensorBoard to drop what earlier event files hold at ``step`` or
    later (``torch.utils.tensorboard.SummaryWriter(purge_step=...)``), so no step is shown twice.
    """
    from stable_baselines3.common.logger import TensorBoardOutputFormat
    from torch.utils.tensorboard import SummaryWriter

    for fmt in getattr(logger, "output_formats", []):
        if isinstance(fmt, TensorBoardOutputFormat):
            log_dir = fmt.writer.get_logdir()
            fmt.writer.close()
            fmt.writer = SummaryWriter(log_dir=log_dir, purge_step=int(step))


def read_manager_json(path: Path, manifest: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The ``manager.json`` of checkpoint ``path`` (``CheckpointError`` when unreadable), its counters
    range-checked (:func:`check_counters`) when it has them."""
    where = str(path / "manager.json")
    try:
        saved = json.loads((path / "manager.json").read_text())
        saved["manager"]["learners"], saved["manager"]["seed"]  # noqa: B018 - the keys a loader needs
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise CheckpointError(f"{where}: unreadable ({type(e).__name__}: {e})") from e
    if not isinstance(saved["manager"]["learners"], list):
        raise CheckpointError(f"{where}: field learners: expected a list")
    _int_field(saved["manager"]["seed"], where, "seed", 0, 2**32 - 1)
    if "num_episodes" in saved["manager"]:
        check_counters(path, saved["manager"], manifest)
    return dict(saved)


def check_counters(path: Path, state: Mapping[str, Any], manifest: Mapping[str, Any] | None = None) -> None:
    """The counters of checkpoint ``path``'s ``manager.json``: integers in ``[0, MAX_COUNTER]``, no more
    episodes than joint steps, and the same as its directory name (``ep<episodes>``) and its manifest's
    ``episode``/``num_timesteps``; ``wall_s`` finite and >= 0. Else :class:`CheckpointError` naming the field."""
    where = str(path / "manager.json")
    steps = _int_field(state.get("num_timesteps"), where, "num_timesteps", 0, MAX_COUNTER)
    episodes = _int_field(state.get("num_episodes"), where, "num_episodes", 0, steps)
    m = _NAME.match(path.name)
    if m is not None and int(m.group(1)) != episodes:
        raise CheckpointError(f"{where}: field num_episodes: {episodes}, but the checkpoint is {path.name}")
    if manifest is not None:
        for field, mine, value in (
            ("episode", "num_episodes", episodes),
            ("num_timesteps", "num_timesteps", steps),
        ):
            if field in manifest and manifest[field] != value:
                raise CheckpointError(
                    f"{where}: field {mine}: {value}, but {MANIFEST} says {field}={manifest[field]!r}"
                )
    wall = state.get("wall_s", 0.0)
    if isinstance(wall, bool) or not isinstance(wall, (int, float)) or not (np.isfinite(wall) and wall >= 0):
        raise CheckpointError(f"{where}: field wall_s: expected a finite number >= 0, got {wall!r}")
    chunk = state.get("chunk", {})
    if not isinstance(chunk, dict) or not all(isinstance(c, list) for c in chunk.values()):
        raise CheckpointError(f"{where}: field chunk: expected lists per learner")
    for a, c in chunk.items():
        for i, v in enumerate(c):
            _int_field(v, where, f"chunk.{a}[{i}]", -MAX_COUNTER, MAX_COUNTER)
    counters = state.get("counters", {})
    if not isinstance(counters, dict) or not all(isinstance(c, dict) for c in counters.values()):
        raise CheckpointError(f"{where}: field counters: expected an object per learner")
    for a, c in counters.items():
        for k in ("episodes", "updates"):
            _int_field(c.get(k), where, f"counters.{a}.{k}", 0, MAX_COUNTER)


def load_checkpoint(
    path: str | os.PathLike,
    env: Any,
    tensorboard_log: str | None = None,
    device: str = "cpu",
    **manager_kwargs: Any,
) -> tuple[MultiAgentSAC, dict[str, Any]]:
    """Rebuild the manager saved in checkpoint ``path`` on ``env``; returns ``(manager, extra)``.

    ``manager_kwargs`` are the :class:`MultiAgentSAC` arguments of the original run (``sac_kwargs``,
    ``fixed_policies``, ...): the learners are built from them and the checkpoint's state is put back
    (nothing unpickled); learners, seed, ``sharing`` and counters come from the checkpoint.
    """
    path = Path(path)
    manifest = verify_checkpoint(path)
    saved = read_manager_json(path, manifest)
    state = saved["manager"]
    sharing = state.get("sharing", "independent")
    asked = manager_kwargs.pop("sharing", sharing)
    if asked != sharing:
        raise ValueError(
            f"sharing: checkpoint {path} is of a {sharing!r} run; resume it with --sharing {sharing}"
        )
    manager = MultiAgentSAC(
        env,
        learners=None if sharing == "shared" else state["learners"],
        seed=int(state["seed"]),
        tensorboard_log=tensorboard_log,
        device=device,
        sharing=sharing,
        **manager_kwargs,
    )
    counters = {}
    for mid, lr in manager.learners.items():
        data = restore_learner(manager.models[mid], path, mid, lr.window)
        # a checkpoint without the learners' own counters: what its zips recorded of SB3's
        counters[mid] = {"episodes": data.get("_episode_num", 0), "updates": data.get("_n_updates", 0)}
    if tensorboard_log is not None:
        for m in manager.models.values():
            purge_tensorboard_from(m.logger, m.num_timesteps + 1)  # what a killed process logged after it
    manager.load_state(state, counters)
    load_rng_file(manager, path)
    return manager, dict(saved.get("extra", {}))
