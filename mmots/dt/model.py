"""The MAIDT network: ``transformers.DecisionTransformerModel`` (GPT-2 blocks) with our metadata inside its config.

Everything needed to fly a saved model lives in its ``config.json`` under the key ``mmots`` (see
:class:`ModelMeta`): state mean/std, return scale, context length, the default target return (the highest
stage-1 episode return, as in the paper), the arena settings it was trained for, and whether it is
return-conditioned (MAIDT) or behaviour cloning. So ``DecisionTransformerModel.from_pretrained(path)`` alone
is enough; :func:`load_model` adds validation.

Upstream traps handled here: the width is set through ``hidden_size`` (not ``n_embd``); ``action_tanh=True``
keeps predicted actions in ``[-1, 1]``; ``max_ep_len`` (timestep embedding size) exceeds the 3000-step episode
limit; ``bos/eos_token_id`` are cleared because the default 50256 lies outside the size-1 vocabulary and
makes transformers warn on every load.

Verified when read (:func:`load_model`): a model directory's ``manifest.json`` lists under ``files`` the
SHA-256 of every file ``train-dt``/``train-bc`` wrote into it (:func:`model_file_hashes`): ``config.json``
(the metadata above, the architecture), ``model.safetensors``, the training config, log and curve (the
TensorBoard logs aside: :data:`UNHASHED`), so a flipped byte or an edited number is a one-line ``ValueError``
naming the file. A ``files`` that leaves out a file the loader reads (:data:`MODEL_FILES`) is refused too. A truncated file, weights that do not fit the
configured architecture (a wrong layer count) or a ``context_length`` the position table cannot hold are
one-line ``ValueError`` s, never a traceback or a silently re-initialised layer; so is a manifest without
``files``. A directory with no ``manifest.json`` is loaded with a ``UserWarning`` saying it is unverified,
not refused: ``save_pretrained`` alone writes such a directory and
``DecisionTransformerPolicy.from_pretrained`` documents it as enough (the tests and ``benchmarks/perf_dt.py``
fly them); ``train-dt``/``train-bc`` always write the manifest, last.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch
from transformers import DecisionTransformerConfig, DecisionTransformerModel

from mmots._fs import MANIFEST, describe_dir, tree_sha256
from mmots._manifest import check_listed_files, load_manifest
from mmots.dt.config import DTConfig
from mmots.policy import ACT_DIM, OBS_DIM

#: version of the ``mmots`` metadata block stored in the model config
META_VERSION = 1
#: the files of a model directory that :func:`load_model` reads: its manifest's ``files`` must list them
MODEL_FILES = ("config.json", "model.safetensors")
#: names in a model directory that its manifest does not cover: the manifest itself, the pipeline's stage
#: record (``mmots.pipeline.cache`` writes ``stage.json`` beside a finished model, after its manifest) and the
#: TensorBoard logs (nothing loads them; ``benchmarks/publish_run.py`` leaves them out of ``results/``)
UNHASHED = (MANIFEST, "stage.json", "tensorboard")


@dataclasses.dataclass(frozen=True)
class ModelMeta:
    """What a saved model needs to act, stored as ``config.mmots``.

    ``state_mean``/``state_std``: ``[28]`` normalisation (physical units); ``return_scale``: returns-to-go are
    divided by it; ``target_return``: the default flight target (unscaled reward units); ``context_length``: K;
    ``return_conditioned``: False for the behaviour-cloning baseline; ``arena``: the arena settings of the
    training data (a dict, possibly empty); ``extra``: free-form provenance (dataset hash, training config).
    """

    state_mean: tuple[float, ...]
    state_std: tuple[float, ...]
    return_scale: float
    target_return: float
    context_length: int
    return_conditioned: bool = True
    arena: dict[str, Any] = dataclasses.field(default_factory=dict)
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        if len(self.state_mean) != OBS_DIM or not np.all(np.isfinite(self.state_mean)):
            raise ValueError(
                f"ModelMeta.state_mean: expected {OBS_DIM} finite values, got {self.state_mean!r}"
            )
        if len(self.state_std) != OBS_DIM or not np.all(np.asarray(self.state_std) > 0):
            raise ValueError(f"ModelMeta.state_std: expected {OBS_DIM} values > 0, got {self.state_std!r}")
        if not (np.isfinite(self.return_scale) and self.return_scale > 0):
            raise ValueError(
                f"ModelMeta.return_scale: must be a finite number > 0, got {self.return_scale!r}"
            )
        if not np.isfinite(self.target_return):
            raise ValueError(f"ModelMeta.target_return: must be finite, got {self.target_return!r}")
        if int(self.context_length) < 1:
            raise ValueError(f"ModelMeta.context_length: must be >= 1, got {self.context_length!r}")

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["state_mean"] = [float(x) for x in self.state_mean]
        d["state_std"] = [float(x) for x in self.state_std]
        d["version"] = META_VERSION
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ModelMeta:
        d = dict(d)
        version = d.pop("version", META_VERSION)
        if version != META_VERSION:
            raise ValueError(f"config.mmots.version: expected {META_VERSION}, got {version!r}")
        return cls(
            state_mean=tuple(float(x) for x in d["state_mean"]),
            state_std=tuple(float(x) for x in d["state_std"]),
            return_scale=float(d["return_scale"]),
            target_return=float(d["target_return"]),
            context_length=int(d["context_length"]),
            return_conditioned=bool(d.get("return_conditioned", True)),
            arena=dict(d.get("arena") or {}),
            extra=dict(d.get("extra") or {}),
        )


def build_model(config: DTConfig, meta: ModelMeta) -> DecisionTransformerModel:
    """A freshly initialised model (weights from the global torch RNG: seed it first) carrying ``meta``."""
    if meta.context_length != config.context_length:
        raise ValueError(
            f"ModelMeta.context_length: {meta.context_length!r} differs from DTConfig.context_length "
            f"{config.context_length!r}"
        )
    # the @strict dataclass stub lists no extra fields; at runtime ``mmots`` is kept as a config attribute
    hf_config = DecisionTransformerConfig(  # type: ignore[call-arg]
        state_dim=OBS_DIM,
        act_dim=ACT_DIM,
        hidden_size=config.hidden_size,
        n_layer=config.n_layer,
        n_head=config.n_head,
        n_inner=4 * config.hidden_size,
        max_ep_len=config.max_ep_len,
        # 3 tokens per step; GPT-2's position table is unused (DT adds timestep embeddings) but must fit
        n_positions=max(1024, 3 * config.context_length),
        action_tanh=True,
        resid_pdrop=config.dropout,
        embd_pdrop=config.dropout,
        attn_pdrop=config.dropout,
        bos_token_id=None,
        eos_token_id=None,
        use_cache=False,
        mmots=meta.to_dict(),
    )
    return DecisionTransformerModel(hf_config)


def model_meta(model: DecisionTransformerModel) -> ModelMeta:
    """The :class:`ModelMeta` stored in ``model.config`` (``ValueError`` if the model has none)."""
    d = getattr(model.config, "mmots", None)
    if not isinstance(d, dict):
        raise ValueError("model config: no 'mmots' metadata; was it saved by mmots.dt.train?")
    return ModelMeta.from_dict(d)


@contextlib.contextmanager
def hf_progress_bars_off() -> Iterator[None]:
    """transformers' own progress bars ("Loading weights", "Writing model shards") off inside the block: for a
    model of a few MB they only add redraws to every log; restored after."""
    from transformers.utils import logging as hf_logging

    bar_was_on = hf_logging.is_progress_bar_enabled()
    hf_logging.disable_progress_bar()
    try:
        yield
    finally:
        if bar_was_on:
            hf_logging.enable_progress_bar()


def _model_type(path: Path) -> str | None:
    """``config.json``'s ``model_type`` (``None`` when there is no readable one): tells a DT/BC model from a
    SAC run, whose ``config.json`` is its training configuration."""
    try:
        config = json.loads((path / "config.json").read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    return config.get("model_type") if isinstance(config, dict) else None


def model_file_hashes(path: str | Path) -> dict[str, str]:
    """``{relative path: sha256}`` of every file under the model directory ``path`` but :data:`UNHASHED`: the
    ``files`` of a model manifest (``train_dt`` computes it in the staged directory, before the manifest)."""
    return tree_sha256(path, exclude=UNHASHED)


def _unverified(mpath: Path, why: str) -> None:
    warnings.warn(
        f"model: {str(mpath)!r} {why}, so {' and '.join(MODEL_FILES)} are loaded unverified "
        "(a save_pretrained directory, not a train-dt/train-bc output)",
        UserWarning,
        stacklevel=4,
    )


def verify_model_dir(path: str | Path) -> dict[str, Any]:
    """Check a model directory against its manifest's ``files`` hashes; return the manifest (``{}`` if none).

    ``ValueError`` (one line, naming the file) when the manifest is unreadable, leaves out a file of
    :data:`MODEL_FILES` (or has no ``files``), or a listed file is missing or differs from its SHA-256. No
    manifest: a ``UserWarning`` naming it (see the module docstring).
    """
    manifest = load_manifest(path, "model")
    if manifest is None:
        _unverified(Path(path) / MANIFEST, "is missing")
        return {}
    check_listed_files(path, "model", manifest.get("files"), MODEL_FILES)
    return manifest


def load_model(path: str | Path, device: str | torch.device = "cpu") -> DecisionTransformerModel:
    """Load a saved model directory in eval mode, checking its hashes, metadata and sizes (module docstring)."""
    path = Path(path)
    if _model_type(path) != "decision_transformer":
        raise ValueError(
            f"model: {str(path)!r} is {describe_dir(path)}; expected a DT/BC model directory written by "
            "train-dt/train-bc (a config.json with model_type 'decision_transformer')"
        )
    verify_model_dir(path)
    # A tiny local model: transformers' per-load "Loading weights" bar would only clutter every worker's output.
    try:
        with hf_progress_bars_off():
            loaded = DecisionTransformerModel.from_pretrained(str(path), output_loading_info=True)
        model: DecisionTransformerModel = loaded[0]  # type: ignore[index]  # (model, info) with loading info
        info: dict[str, Any] = loaded[1]  # type: ignore[index]
    except Exception as e:  # transformers/safetensors raise many types for a truncated or garbled file
        first = str(e).strip().splitlines()[0] if str(e).strip() else ""
        raise ValueError(f"model: {str(path)!r} cannot be loaded ({type(e).__name__}: {first})") from e
    bad = {k: list(v) for k, v in info.items() if k != "error_msgs" and v}
    if bad or info.get("error_msgs"):
        kind, keys = next(iter(bad.items())) if bad else ("error_msgs", info["error_msgs"])
        raise ValueError(
            f"model: the weights in {str(path)!r} do not fit its config.json ({kind}: {len(keys)}, e.g. "
            f"{str(keys[0])[:120]})"
        )
    try:
        meta = model_meta(model)
    except (ValueError, KeyError, TypeError) as e:
        raise ValueError(f"model: {str(path / 'config.json')!r}: invalid mmots metadata ({e})") from e
    if model.config.state_dim != OBS_DIM or model.config.act_dim != ACT_DIM:
        raise ValueError(
            f"model: state_dim/act_dim {model.config.state_dim}/{model.config.act_dim} do not match the "
            f"arena's {OBS_DIM}/{ACT_DIM}"
        )
    if 3 * meta.context_length > int(model.config.n_positions):
        raise ValueError(
            f"model: {str(path / 'config.json')!r}: context_length {meta.context_length} needs "
            f"{3 * meta.context_length} positions, the model has n_positions={model.config.n_positions}"
        )
    return model.to(device).eval()  # type: ignore[arg-type]  # transformers' @wraps(Module.to) hides self


def is_model_dir(path: str | Path) -> bool:
    """Whether ``path`` is a finished model directory of ``train_dt``/``train_bc`` (committed with its manifest
    last, so a manifest means a complete model)."""
    return (Path(path) / "manifest.json").is_file()


def training_history(path: str | Path) -> list[dict[str, Any]]:
    """The Trainer's log of a model directory (``log_history.json``: loss, eval_loss, learning rate per
    logged step); empty when it has none."""
    import json

    f = Path(path) / "log_history.json"
    if not f.is_file():
        return []
    data = json.loads(f.read_text())
    return list(data) if isinstance(data, list) else []
