"""Stage 2 training: a Decision Transformer (or the behaviour-cloning baseline) fitted with a Hugging Face ``Trainer``.

The loss is eq. (21) of the paper: the mean squared error between the predicted and the recorded actions,
averaged over every real (unpadded) step and action component of the batch. Whole episodes are held out
(``DTConfig.eval_fraction``) and a fixed, seeded set of their windows gives ``eval_loss`` every
``eval_steps``; a ``Trainer`` whose model returns no loss would report none, so :class:`DTTrainer` computes
it in ``compute_loss`` and ``label_names=["actions"]`` tells the ``Trainer`` the batch has labels.

The run writes, atomically (a temporary sibling renamed into place, ``manifest.json`` last)::

    OUT/config.json, model.safetensors   the model; config.json carries the flight metadata (mmots.dt.model)
    OUT/train_config.json                the DTConfig of the run
    OUT/log_history.json                 the Trainer's log (train loss, eval_loss, learning rate per step)
    OUT/loss_curve.png                   Fig. 5-style training / held-out loss curve
    OUT/tensorboard/                     TensorBoard event files (train/loss, eval/loss, ...)
    OUT/manifest.json                    what was trained on, final losses, timings (written last)

While it runs, Trainer checkpoints (weights, optimiser, scheduler, RNG states) go every ``save_steps`` to the
work directory ``.OUT.mmots-work`` beside ``OUT``, each marked complete once written; a killed run started again
with the same settings and data resumes from the newest complete one and ends with the same weights as an
uninterrupted run. The work directory is deleted once the model is committed.

Its cost is measured by ``benchmarks/perf_dt.py`` (``results/sizing.md``).
Training is bit-identical for a seed on one machine.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import torch
from transformers import PrinterCallback, Trainer, TrainerCallback, TrainingArguments, set_seed
from transformers.integrations import TensorBoardCallback
from transformers.trainer_utils import PREFIX_CHECKPOINT_DIR

from mmots._fs import (
    atomic_dir,
    atomic_write_json,
    atomic_write_text,
    claim_replaced_dir,
    json_default,
    releases_locks,
    remove_scratch,
    scratch_dir,
)
from mmots._util import progress_bar, resolve_device
from mmots.data import load_dataset, read_manifest
from mmots.dt.collator import Trajectories, WindowCollator, WindowDataset, normalise_stats
from mmots.dt.config import DTConfig
from mmots.dt.model import ModelMeta, build_model, hf_progress_bars_off, model_file_hashes

if TYPE_CHECKING:  # pragma: no cover
    from transformers import PreTrainedModel

MANIFEST_KIND = {True: "mmots-maidt", False: "mmots-bc"}
#: written into a Trainer checkpoint once it is complete
COMPLETE_MARK = "COMPLETE"


def action_mse(
    action_preds: torch.Tensor, actions: torch.Tensor, attention_mask: torch.Tensor
) -> torch.Tensor:
    """Eq. (21): mean of ``(a - a_hat)^2`` over real steps (``attention_mask == 1``) and action components.

    ``action_preds``/``actions``: ``[B, K, 2]``; ``attention_mask``: ``[B, K]``.
    """
    mask = attention_mask.to(action_preds.dtype).unsqueeze(-1)
    denom = mask.sum() * action_preds.shape[-1]
    return (((action_preds - actions) ** 2) * mask).sum() / denom.clamp_min(1.0)


class DTTrainer(Trainer):
    """A ``Trainer`` whose loss is :func:`action_mse` of the model's ``action_preds``."""

    def compute_loss(self, model, inputs, return_outputs=False, num_items_in_batch=None):
        outputs = model(**inputs, return_dict=True)
        loss = action_mse(outputs.action_preds, inputs["actions"], inputs["attention_mask"])
        return (loss, outputs) if return_outputs else loss

    def floating_point_ops(self, inputs) -> int:
        # The Trainer's FLOP estimate counts ``input_ids`` tokens, which a Decision Transformer has none of
        # (it would always report 0), yet walks every module on every step to count parameters: skip it.
        return 0


@dataclasses.dataclass
class TrainResult:
    """What :func:`train_dt` produced: the model directory, final losses (eq. 21 units) and timings."""

    path: Path
    train_loss: float
    eval_loss: float
    steps: int
    wall_s: float
    steps_per_s: float
    log_history: list[dict[str, Any]]


# --------------------------------------------------------------------------------------------- the dataset
@dataclasses.dataclass
class TableSource:
    """A table with its stored statistics: ``obs_mean``/``obs_std [28]``, ``max_return`` (highest episode return)."""

    table: Any
    obs_mean: np.ndarray
    obs_std: np.ndarray
    max_return: float
    arena: dict[str, Any]
    provenance: dict[str, Any]


def _read_dataset_dir(path: Path) -> tuple[Any, dict[str, Any]]:
    """``(table, manifest)`` of a dataset directory, loaded and checked by :func:`mmots.data.load_dataset`."""
    return load_dataset(path), read_manifest(path)


def resolve_dataset(
    dataset: Any,
    obs_mean: Sequence[float] | None = None,
    obs_std: Sequence[float] | None = None,
    max_return: float | None = None,
    arena: dict[str, Any] | None = None,
) -> TableSource:
    """Accept a dataset directory (``str``/``Path``) or a ``datasets.Dataset`` plus its statistics.

    Explicit ``obs_mean``/``obs_std``/``max_return``/``arena`` override what a directory's manifest holds.
    """
    provenance: dict[str, Any] = {}
    manifest: dict[str, Any] = {}
    if isinstance(dataset, (str, os.PathLike)):
        path = Path(dataset)
        table, manifest = _read_dataset_dir(path)
        provenance = {"path": str(path.resolve()), "content_sha256": manifest.get("content_sha256")}
    else:
        table = dataset
        provenance = {"path": None, "content_sha256": None}
    obs_mean = manifest.get("obs_mean") if obs_mean is None else obs_mean
    obs_std = manifest.get("obs_std") if obs_std is None else obs_std
    max_return = manifest.get("max_return") if max_return is None else max_return
    for name, value in (("obs_mean", obs_mean), ("obs_std", obs_std), ("max_return", max_return)):
        if value is None:
            raise ValueError(f"dataset: {name} is missing; pass it explicitly or use a dataset directory")
    assert obs_mean is not None and obs_std is not None and max_return is not None  # checked just above
    mean, std = normalise_stats(obs_mean, obs_std)
    if not np.isfinite(float(max_return)):
        raise ValueError(f"max_return: must be finite, got {max_return!r}")
    if arena is None:
        # the collection config keeps the env settings under "env" (mmots.data.io.save_dataset)
        collection = manifest.get("config") or {}
        arena = manifest.get("arena") or collection.get("env") or collection.get("arena") or {}
    return TableSource(table, mean, std, float(max_return), dict(arena), provenance)


# --------------------------------------------------------------------------------------------- helpers
def _check_replaceable(out: Path, overwrite: bool) -> None:
    """Refuse to train into ``out`` unless it is free, or a model mmots wrote (holding nothing else) and
    ``overwrite`` is set (:func:`mmots._fs.claim_replaced_dir`, which also locks it against a second writer)."""
    claim_replaced_dir(out, MANIFEST_KIND.values(), overwrite=overwrite, what="model")


def plot_loss_curve(log_history: Sequence[Mapping[str, Any]], path: str | Path, title: str = "MAIDT") -> None:
    """Write a Fig. 5-style PNG: training loss (and held-out ``eval_loss``) against the gradient step."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    train = [(h["step"], h["loss"]) for h in log_history if "loss" in h]
    evals = [(h["step"], h["eval_loss"]) for h in log_history if "eval_loss" in h]
    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    if train:
        ax.plot(*zip(*train), label="train loss", color="tab:blue")
    if evals:
        ax.plot(*zip(*evals), "o-", label="held-out loss", color="tab:orange", markersize=3)
    ax.set_xlabel("training step")
    ax.set_ylabel("action MSE (eq. 21)")
    ax.set_title(f"{title} training loss")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def training_arguments(config: DTConfig, output_dir: str | Path, device: str = "cpu") -> TrainingArguments:
    """The ``TrainingArguments`` of a run on ``device`` (``cpu`` or ``cuda``; checkpoints every ``save_steps``,
    our own TensorBoard callback)."""
    return TrainingArguments(
        output_dir=str(output_dir),
        max_steps=config.max_steps,
        per_device_train_batch_size=config.batch_size,
        per_device_eval_batch_size=max(config.batch_size, 256),
        learning_rate=config.learning_rate,
        weight_decay=config.weight_decay,
        warmup_steps=min(config.warmup_steps, config.max_steps),
        lr_scheduler_type="linear",
        max_grad_norm=config.max_grad_norm,
        eval_strategy="steps",
        eval_steps=config.eval_steps,
        logging_strategy="steps",
        logging_steps=config.logging_steps,
        logging_first_step=True,
        logging_nan_inf_filter=False,  # a NaN loss should show in the log, not be replaced by the running mean
        save_strategy="steps" if config.save_steps else "no",
        save_steps=config.save_steps or 500,
        save_total_limit=2,
        report_to="none",
        seed=config.seed,
        data_seed=config.seed,
        use_cpu=device == "cpu",
        dataloader_num_workers=0,
        dataloader_drop_last=False,
        remove_unused_columns=False,
        label_names=["actions"],
        prediction_loss_only=True,
        disable_tqdm=True,  # _TrainProgress shows progress (bounded lines in a log file)
    )


def prepare(source: TableSource, config: DTConfig):
    """``(trajectories, collator, train_ends, eval_ends, meta)`` for a run; shared with the benchmark."""
    return_scale = (
        config.return_scale if config.return_scale is not None else max(abs(source.max_return), 1.0)
    )
    target_return = config.target_return if config.target_return is not None else source.max_return
    traj = Trajectories.from_table(
        source.table, source.obs_mean, source.obs_std, return_scale, role=config.role
    )
    collator = WindowCollator(traj, config.context_length, config.max_ep_len, config.return_conditioned)
    train_idx, eval_idx = traj.split_by_episode(config.eval_fraction, config.seed)
    # filtered training (CORL's "x % BC"): the held-out episodes stay as they are, so eval_loss still scores
    # the model on every kind of episode
    train_idx = traj.top_episodes(train_idx, config.top_fraction)
    train_ends = traj.window_ends(train_idx)
    eval_pool = traj.window_ends(eval_idx)
    if len(eval_pool) > config.eval_windows:
        # a fixed seeded subset, so that every evaluation scores the same windows
        rng = np.random.default_rng([config.seed, 1])
        eval_pool = np.sort(rng.choice(eval_pool, size=config.eval_windows, replace=False))
    if len(train_ends) < config.batch_size:
        raise ValueError(
            f"DTConfig.batch_size: {config.batch_size} exceeds the {len(train_ends)} training windows of the table"
        )
    meta = ModelMeta(
        state_mean=tuple(float(x) for x in source.obs_mean),
        state_std=tuple(float(x) for x in np.maximum(source.obs_std, 1e-6)),
        return_scale=float(return_scale),
        target_return=float(target_return),
        context_length=config.context_length,
        return_conditioned=config.return_conditioned,
        arena=source.arena,
        extra={
            "max_return": source.max_return,
            "dataset": source.provenance,
            "train_config": config.to_dict(),
        },
    )
    return traj, collator, train_ends, eval_pool, meta


# --------------------------------------------------------------------------------------------- training
class _MarkComplete(TrainerCallback):
    """Marks each Trainer checkpoint complete once fully written (the Trainer writes them in place)."""

    def on_save(self, args, state, control, **kwargs):
        ckpt = Path(args.output_dir) / f"{PREFIX_CHECKPOINT_DIR}-{state.global_step}"
        if ckpt.is_dir():
            atomic_write_text(ckpt / COMPLETE_MARK, str(state.global_step))


class _TrainProgress(TrainerCallback):
    """Training progress as :func:`mmots._util.progress_bar` shows it: a bar on a terminal, at most 20 plain
    lines in a log file, with the last training and held-out loss, steps/s and ETA (replacing the Trainer's
    own bar, which redraws into a log file at every step, and its printer of raw log dicts)."""

    def __init__(self, desc: str) -> None:
        self.desc = desc
        self.bar: Any = None
        self.shown: dict[str, str] = {}

    def on_train_begin(self, args, state, control, **kwargs):
        self.bar = progress_bar(
            state.max_steps, self.desc, unit="step", initial=state.global_step, leave=True
        )

    def on_log(self, args, state, control, logs=None, **kwargs):
        if self.bar is not None and logs:
            self.shown.update(
                {k: f"{logs[k]:.4g}" for k in ("loss", "eval_loss") if isinstance(logs.get(k), float)}
            )
            if self.shown:
                self.bar.set_postfix(**self.shown)  # the last of each

    def on_step_end(self, args, state, control, **kwargs):
        if self.bar is not None:
            self.bar.update(state.global_step - self.bar.n)

    def on_train_end(self, args, state, control, **kwargs):
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _last_complete_checkpoint(trainer_dir: Path) -> Path | None:
    """The newest checkpoint with its completion mark; incomplete ones (a run killed mid-save) are deleted."""
    if not trainer_dir.is_dir():
        return None
    found = []
    for ckpt in trainer_dir.glob(f"{PREFIX_CHECKPOINT_DIR}-*"):
        if (ckpt / COMPLETE_MARK).is_file():
            found.append((int(ckpt.name.rsplit("-", 1)[1]), ckpt))
        else:
            shutil.rmtree(ckpt, ignore_errors=True)
    return max(found)[1] if found else None


def _work_dir(out: Path, fingerprint: dict[str, Any]) -> tuple[Path, Path | None]:
    """``(work, checkpoint)``: the persistent work directory of ``out`` and the checkpoint to resume from.

    A work directory left by a run with other settings or data is discarded, never resumed.
    """
    work = scratch_dir(out.parent / f".{out.name}.mmots-work", f"train-dt checkpoints of {out.name}")
    stamp = work / "run.json"
    same = stamp.is_file() and json.loads(stamp.read_text()) == json.loads(
        json.dumps(fingerprint, default=json_default)
    )
    if not same and stamp.is_file():
        remove_scratch(work)
        work = scratch_dir(work, f"train-dt checkpoints of {out.name}")
    if not stamp.is_file():
        atomic_write_json(stamp, fingerprint)
    return work, _last_complete_checkpoint(work / "trainer")


@releases_locks
def train_dt(
    dataset: Any,
    out: str | Path,
    config: DTConfig | None = None,
    *,
    obs_mean: Sequence[float] | None = None,
    obs_std: Sequence[float] | None = None,
    max_return: float | None = None,
    arena: dict[str, Any] | None = None,
    progress: bool = True,
    callbacks: Sequence[TrainerCallback] = (),
    device: str | None = None,
    overwrite: bool = False,
) -> TrainResult:
    """Train a model on ``dataset`` (a dataset directory, or a ``datasets.Dataset`` plus its statistics).

    ``config.return_conditioned=False`` trains the behaviour-cloning baseline. Writes ``out`` atomically
    (see the module docstring) and returns a :class:`TrainResult`. Bit-identical for a seed on one machine.
    Every ``config.save_steps`` a Trainer checkpoint goes to the work directory ``.OUT.mmots-work`` beside ``out``;
    a run that was killed resumes from its last complete checkpoint, with the same final weights as a run
    that was never interrupted. ``callbacks`` are extra ``TrainerCallback`` objects. ``device`` (``cpu``,
    ``cuda``, ``auto``; default ``$MMOTS_DEVICE``, else ``auto``: CUDA when present) is recorded in the manifest;
    it is not part of the configuration (a CUDA run is not bit-identical to a CPU one). An existing model at
    ``out`` is replaced only with ``overwrite`` and only when it holds nothing mmots did not write.
    """
    dev = resolve_device(device, default="auto")
    config = config or DTConfig()
    out = Path(out)
    _check_replaceable(out, overwrite)
    source = resolve_dataset(dataset, obs_mean, obs_std, max_return, arena)
    traj, collator, train_ends, eval_ends, meta = prepare(source, config)
    fingerprint = {
        "config": config.to_dict(),
        "dataset": source.provenance,
        "train_windows": len(train_ends),
        "states_sum": float(traj.states.sum(dtype=np.float64)),
        "returns_sum": float(traj.returns_to_go.sum(dtype=np.float64)),
    }
    work, resume = _work_dir(out, fingerprint)

    # the Trainer seeds the global RNGs again; seeding here first makes the weight init part of the seed
    set_seed(config.seed)
    model = build_model(config, meta)
    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(log_dir=str(work / "tensorboard"))
    trainer = DTTrainer(
        model=model,
        args=training_arguments(config, work / "trainer", dev),
        train_dataset=WindowDataset(train_ends),
        eval_dataset=WindowDataset(eval_ends),
        data_collator=collator,
        callbacks=[TensorBoardCallback(tb_writer=writer), _MarkComplete(), *callbacks],
    )
    trainer.remove_callback(PrinterCallback)  # it prints every log dict when tqdm is off
    if progress:  # named by the team size of its data: a team stage trains one model per size
        desc = "train-dt" if config.return_conditioned else "train-bc"
        n = source.arena.get("n_pursuers")
        trainer.add_callback(_TrainProgress(f"{desc} n{n}" if isinstance(n, int) else desc))
    t0 = time.perf_counter()
    try:
        with hf_progress_bars_off():  # its checkpoints' "Writing model shards" bars
            trainer.train(resume_from_checkpoint=str(resume) if resume else None)
        wall = time.perf_counter() - t0
        evals = [h for h in trainer.state.log_history if "eval_loss" in h]
        if not evals or evals[-1].get("step") != trainer.state.global_step:
            trainer.evaluate()  # the final model's held-out loss, unless the last evaluation already was
    finally:
        writer.close()
    history = list(trainer.state.log_history)
    train_losses = [h["loss"] for h in history if "loss" in h]
    result_train = float(train_losses[-1]) if train_losses else float("nan")
    result_eval = float([h["eval_loss"] for h in history if "eval_loss" in h][-1])
    done_here = trainer.state.global_step - (int(resume.name.rsplit("-", 1)[1]) if resume else 0)
    steps_per_s = done_here / wall if wall > 0 else float("nan")

    # temporaries of killed runs are removed first; the ownership record lets a later --overwrite replace it
    with atomic_dir(out, owner=MANIFEST_KIND[config.return_conditioned]) as staged:
        tmp = staged.path
        trained = cast("PreTrainedModel", trainer.model)  # the model given to the Trainer above
        with hf_progress_bars_off():
            trained.save_pretrained(str(tmp))
        shutil.copytree(work / "tensorboard", tmp / "tensorboard")
        atomic_write_json(tmp / "train_config.json", config.to_dict())
        atomic_write_json(tmp / "log_history.json", history)
        plot_loss_curve(history, tmp / "loss_curve.png", "MAIDT" if config.return_conditioned else "BC")
        manifest = {
            "kind": MANIFEST_KIND[config.return_conditioned],
            "format_version": 1,
            "steps": int(trainer.state.global_step),
            "train_loss": result_train,
            "eval_loss": result_eval,
            "wall_s": wall,
            "steps_per_s": steps_per_s,
            "resumed_from_step": int(resume.name.rsplit("-", 1)[1]) if resume else None,
            "train_windows": len(train_ends),
            "eval_windows": len(eval_ends),
            "train_trajectories": int(len(np.unique(traj.traj_of_step[train_ends]))),
            "dataset": source.provenance,
            "target_return": meta.target_return,
            "return_scale": meta.return_scale,
            "parameters": int(sum(p.numel() for p in trained.parameters())),
            "torch": torch.__version__,
            "device": dev,
            "files": model_file_hashes(tmp),  # checked by load_model
        }
        staged.manifest = manifest  # written last: its presence marks a complete model
    remove_scratch(work)  # the model is committed; its checkpoints are no longer needed
    return TrainResult(
        path=out,
        train_loss=result_train,
        eval_loss=result_eval,
        steps=manifest["steps"],
        wall_s=wall,
        steps_per_s=steps_per_s,
        log_history=history,
    )


def train_bc(dataset: Any, out: str | Path, config: DTConfig | None = None, **kwargs: Any) -> TrainResult:
    """:func:`train_dt` for the behaviour-cloning baseline (the same network, returns-to-go fed as zeros)."""
    config = (config or DTConfig()).replace(return_conditioned=False)
    return train_dt(dataset, out, config, **kwargs)
