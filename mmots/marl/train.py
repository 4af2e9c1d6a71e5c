"""``train_sac``: a complete, resumable stage-1 run writing the ``train-sac`` output directory.

Layout of ``out_dir``::

    config.json            the resolved TrainSACConfig
    episodes.csv           one row per finished episode (per-agent return, length, captures, collisions)
    best/                  <agent_id>.zip + normalization.json + manifest.json: the episode with the
                           highest total reward (pi*)
    final/                 the learners at the end of training (same layout)
    checkpoints/epNNNNNN/  whole-team checkpoints (models, replay buffers, RNG states, counters)
    tensorboard/<agent_id>/ and tensorboard/team/
    manifest.json          written last: status, budget, counts, best, wall-clock, SHA-256 of config.json and
                           episodes.csv (removed when a resume starts, written again when it ends)
    .mmots-output.json     the output marker ``{"kind": "mmots.train-sac"}`` (:func:`prepare_out_dir`)
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from stable_baselines3.common.type_aliases import MaybeCallback

from mmots._fs import atomic_write_json, claim_output_dir, file_sha256, releases_locks
from mmots._util import resolve_device, set_torch_threads
from mmots.marl.callbacks import (
    BestPolicyCallback,
    EpisodeCSVLogger,
    StopFileCallback,
    TeamCheckpointCallback,
    TeamProgressBar,
    TeamTensorBoard,
    TopPoliciesCallback,
    callback_key,
)
from mmots.marl.checkpoint import latest_checkpoint, list_checkpoints, load_checkpoint
from mmots.marl.config import TrainSACConfig
from mmots.marl.manager import MultiAgentSAC, TeamCallback
from mmots.marl.outputs import save_models

log = logging.getLogger(__name__)

#: ``touch DIR/STOP`` ends a running ``train-sac`` cleanly at the next episode end (removed on resume)
STOP_FILE = "STOP"

#: the kind of a ``train-sac`` output directory (its marker and ``manifest.json`` say so)
KIND = "mmots.train-sac"
#: the top-level names a run writes: ``--overwrite`` deletes these and nothing else
OWNED = (
    "config.json",
    "manifest.json",
    "episodes.csv",
    "best",
    "final",
    "top",
    "checkpoints",
    "tensorboard",
    STOP_FILE,
)
#: the files directly in a run that its manifest hashes (``sha256``)
RUN_HASHED = ("config.json", "episodes.csv")
#: the fields a resumed run may change: its budget (a resume continues to the new total) and display
RESUMABLE_CHANGES = ("episodes", "timesteps", "progress_bar")


def _differences(saved: Any, new: Any, prefix: str = "") -> list[str]:
    """Dotted names of the fields where two JSON configurations differ (``arena.capture_distance``)."""
    if isinstance(saved, dict) and isinstance(new, dict):
        out: list[str] = []
        for k in sorted(set(saved) | set(new), key=str):
            if k not in saved or k not in new:
                out.append(f"{prefix}{k}")
            else:
                out.extend(_differences(saved[k], new[k], f"{prefix}{k}."))
        return out
    return [] if saved == new else [prefix.rstrip(".")]


def prepare_out_dir(config: TrainSACConfig, out: Path, resume: bool, overwrite: bool) -> str:
    """Claim ``out`` for a stage-1 run before any work (:func:`mmots._fs.claim_output_dir`).

    A non-empty directory that is not a ``train-sac`` run is refused; an existing run needs ``resume`` or
    ``overwrite`` (which deletes only :data:`OWNED`, refusing a directory with other files), and ``resume``
    refuses a configuration that differs from the saved ``config.json`` in anything but
    :data:`RESUMABLE_CHANGES`, naming the field. Returns ``"fresh"``, ``"resume"`` or ``"overwrite"``.
    """
    if resume and overwrite:
        raise ValueError("overwrite: give resume or overwrite, not both")
    state = claim_output_dir(out, KIND, OWNED, resume=resume, overwrite=overwrite)
    saved_path = out / "config.json"
    if state == "resume" and saved_path.is_file():
        try:
            saved = json.loads(saved_path.read_text())
        except ValueError as e:
            raise ValueError(f"resume: {str(saved_path)!r} is not valid JSON ({e})") from e
        new = config.to_dict()
        if isinstance(saved, dict):
            for k in RESUMABLE_CHANGES:
                saved.pop(k, None)
                new.pop(k, None)
        changed = _differences(saved, new)
        if "sharing" in changed and "sharing" in saved:
            raise ValueError(
                f"sharing: the run in {str(out)!r} was trained with sharing={saved['sharing']!r}; resume it "
                f"with --sharing {saved['sharing']} (got {new['sharing']!r})"
            )
        if changed:
            name = changed[0]
            raise ValueError(
                f"{name}: differs from the run's saved {str(saved_path)!r} "
                f"(changed: {', '.join(changed)}); a resumed run may change only its budget "
                "(episodes/timesteps); use another --out or --overwrite"
            )
    return state


def write_run_config(config: TrainSACConfig, out: Path) -> None:
    """Write ``config.json`` as training starts (after a resume's checkpoint loaded). A resumed run is no
    longer finished: its manifest, which hashes config.json and episodes.csv (both about to change), goes
    first and is written again, last, when the run ends. A resume refused before this keeps its manifest."""
    (out / "manifest.json").unlink(missing_ok=True)
    atomic_write_json(out / "config.json", config.to_dict())


def make_env(config: TrainSACConfig) -> Any:
    """The PettingZoo env of a run."""
    from mmots.envs import pursuit_evasion_v0

    return pursuit_evasion_v0.parallel_env(config=config.arena_config())


@releases_locks
def train_sac(
    config: TrainSACConfig,
    out_dir: str | os.PathLike,
    resume: bool = False,
    agent_callbacks: Mapping[str, MaybeCallback] | None = None,
    extra_callbacks: Sequence[TeamCallback] = (),
    env: Any | None = None,
    overwrite: bool = False,
    device: str | None = None,
) -> dict[str, Any]:
    """Run (or, with ``resume``, continue) stage 1 into ``out_dir``; returns the final manifest.

    ``resume`` continues from the newest complete checkpoint under ``out_dir/checkpoints`` to the
    same total budget; with no checkpoint at all it starts fresh. ``out_dir`` is checked first
    (:func:`prepare_out_dir`): a fresh run refuses a directory that holds a run (``overwrite`` replaces it)
    or anything else. ``env`` overrides the environment built from ``config.arena``. ``device`` (``cpu``,
    ``cuda``, ``auto``; default ``$MMOTS_DEVICE``, else ``cpu``, where stage 1 has always run) is recorded in
    the manifest and is no part of the configuration, so a run resumes on another device.
    """
    shared = config.sharing == "shared"  # the parameter-sharing baseline: one SAC, same layout and manifest
    if shared and (device == "cuda" or (device == "auto" and resolve_device(device, default="cpu") != "cpu")):
        raise ValueError(f"device: sharing='shared' trains on cpu only, got {device!r}")
    dev = resolve_device(device, default="cpu")
    out = Path(out_dir)
    ckroot = out / "checkpoints"
    prepare_out_dir(config, out, resume, overwrite)
    (out / STOP_FILE).unlink(missing_ok=True)
    set_torch_threads(config.torch_threads)
    t0 = time.perf_counter()
    env = make_env(config) if env is None else env
    tb = str(out / "tensorboard")
    manager_kwargs: dict[str, Any] = dict(
        sac_kwargs=config.sac,
        agent_sac_kwargs=config.agent_sac,
        fixed_policies=dict(config.fixed_policies),
        arena=config.arena_config(),
        sharing=config.sharing,
    )
    team = team_callbacks(config, out, extra_callbacks)
    best_cb, stop_cb = team[1], team[-2]
    resumed_from = None
    if resume and list_checkpoints(ckroot):
        path = latest_checkpoint(ckroot)
        manager, extra = load_checkpoint(path, env, tensorboard_log=tb, device=dev, **manager_kwargs)
        states = extra.get("callbacks", {})
        for i, cb in enumerate(team):
            cb.load_state_dict(states.get(callback_key(cb, i), {}))
        resumed_from = path.name
        log.info(
            "resumed from %s (episode %d, %d joint steps)", path, manager.num_episodes, manager.num_timesteps
        )
    else:
        manager = MultiAgentSAC(
            env, learners=config.learners, seed=config.seed, tensorboard_log=tb, device=dev, **manager_kwargs
        )
    write_run_config(config, out)
    manager.learn(
        total_timesteps=config.timesteps,
        episodes=config.episodes,
        callbacks=team,
        agent_callbacks=agent_callbacks,
        log_interval=config.log_interval,
    )
    if shared:
        run_extra: dict[str, Any] = {
            "sharing": "shared",
            "models": list(manager.models),
            "transitions": manager.num_timesteps * len(manager.learner_ids),
            "sac_kwargs": json.loads(
                json.dumps(manager.sac_kwargs, default=lambda o: getattr(o, "__name__", repr(o)))
            ),
        }
    else:
        run_extra = {"device": dev}
    return finish_run(out, manager, best_cb, stop_cb, resumed_from, t0, extra=run_extra)


def team_callbacks(
    config: TrainSACConfig, out: Path, extra_callbacks: Sequence[TeamCallback] = ()
) -> list[TeamCallback]:
    """The team callbacks of a stage-1 run in ``out``, in the order every trainer uses (their positions key
    their state in checkpoints): episodes.csv, best/, [top/ with ``keep_top``], TensorBoard, progress,
    ``extra_callbacks``, the stop file, checkpoints. ``[1]`` is the best-policy and ``[-2]`` the stop-file
    callback."""
    total = config.episodes if config.episodes is not None else config.timesteps
    assert total is not None  # TrainSACConfig sets episodes when neither is given
    top: list[TeamCallback] = [TopPoliciesCallback(out / "top", config.keep_top)] if config.keep_top else []
    return [
        EpisodeCSVLogger(out / "episodes.csv"),
        BestPolicyCallback(out / "best"),
        *top,
        TeamTensorBoard(out / "tensorboard" / "team"),
        TeamProgressBar(
            total, "episode" if config.episodes is not None else "step", disable=not config.progress_bar
        ),
        *extra_callbacks,
        StopFileCallback(out / STOP_FILE),
        TeamCheckpointCallback(out / "checkpoints", config.checkpoint_every, config.keep_checkpoints),
    ]


def finish_run(
    out: Path,
    manager: MultiAgentSAC,
    best_cb: Any,
    stop_cb: Any,
    resumed_from: Any,
    t0: float,
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Save ``final/`` and write the run's ``manifest.json`` (last): what every stage-1 trainer ends with.

    ``manager`` is the run's :class:`~mmots.marl.manager.MultiAgentSAC`; ``t0`` the
    ``time.perf_counter()`` at the start of the call (for ``setup_s``); ``extra`` more manifest keys.
    """
    wall = manager.wall_s
    setup_s = time.perf_counter() - t0 - (wall - manager.wall_offset_s)
    save_models(
        manager,
        out / "final",
        {"episode": manager.num_episodes - 1, "num_timesteps": manager.num_timesteps, "seed": manager.seed},
    )
    manifest = {
        "kind": "mmots.train-sac",
        **dict(extra or {}),
        "status": "stopped" if stop_cb.stopped else "complete",
        "config": "config.json",
        "learners": list(manager.learner_ids),
        "seed": manager.seed,
        "episodes": manager.num_episodes,
        "num_timesteps": manager.num_timesteps,
        "best": {
            "dir": "best",
            "episode": best_cb.best_episode,
            "total_reward": best_cb.state_dict()["best_total_reward"],
        },
        "final": "final",
        "episodes_csv": "episodes.csv",
        "checkpoints": "checkpoints",
        "tensorboard": "tensorboard",
        "resumed_from": resumed_from,
        "wall_s": round(wall, 2),
        "wall_s_note": "training wall-clock (s) over all processes of the run (resumes included)",
        "setup_s": round(setup_s, 2),
        # checked when the run is flown as sac:RUN (best/, final/ and checkpoints hash their own files)
        "sha256": {name: file_sha256(out / name) for name in RUN_HASHED if (out / name).is_file()},
    }
    atomic_write_json(out / "manifest.json", manifest)
    return manifest
