"""``train_sac``: a complete, resumable stage-1 run writing the ``train-sac`` output directory.

Layout of ``out_dir``::

    config.json            the resolved TrainSACConfig
    episodes.csv           one row per finished episode (per-agent return, length, captures, collisions)
    best/                  <agent_id>.zip + normalization.json + manifest.json: the episode with the
                           highest total reward (pi*)
    final/                 the learners at the end of training (same layout)
    checkpoints/epNNNNNN/  whole-team checkpoints (models, replay buffers, RNG states, counters)
    tensorboard/<agent_id>/ and tensorboard/team/
    manifest.json          written last: status, budget, counts, best, wall-clock
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from stable_baselines3.common.type_aliases import MaybeCallback

from mmots._fs import atomic_write_json
from mmots._util import set_torch_threads
from mmots.marl.callbacks import (
    BestPolicyCallback,
    EpisodeCSVLogger,
    StopFileCallback,
    TeamCheckpointCallback,
    TeamProgressBar,
    TeamTensorBoard,
    callback_key,
    save_models,
)
from mmots.marl.checkpoint import latest_checkpoint, list_checkpoints, load_checkpoint
from mmots.marl.config import TrainSACConfig
from mmots.marl.manager import MultiAgentSAC, TeamCallback

log = logging.getLogger(__name__)

#: ``touch DIR/STOP`` ends a running ``train-sac`` cleanly at the next episode end (removed on resume)
STOP_FILE = "STOP"


def make_env(config: TrainSACConfig) -> Any:
    """The PettingZoo env of a run."""
    from mmots.envs import pursuit_evasion_v0

    return pursuit_evasion_v0.parallel_env(config=config.arena_config())


def train_sac(
    config: TrainSACConfig,
    out_dir: str | os.PathLike,
    resume: bool = False,
    agent_callbacks: Mapping[str, MaybeCallback] | None = None,
    extra_callbacks: Sequence[TeamCallback] = (),
    env: Any | None = None,
) -> dict[str, Any]:
    """Run (or, with ``resume``, continue) stage 1 into ``out_dir``; returns the final manifest.

    ``resume`` continues from the newest complete checkpoint under ``out_dir/checkpoints`` to the
    same total budget; with no checkpoint at all it starts fresh. A fresh run refuses an ``out_dir``
    that already holds checkpoints. ``env`` overrides the environment built from ``config.arena``.
    """
    out = Path(out_dir)
    ckroot = out / "checkpoints"
    if not resume and list_checkpoints(ckroot):
        raise ValueError(
            f"out: {str(out)!r} already holds a run; pass resume=True (--resume) or another --out"
        )
    out.mkdir(parents=True, exist_ok=True)
    (out / STOP_FILE).unlink(missing_ok=True)
    set_torch_threads(config.torch_threads)
    t0 = time.perf_counter()
    env = make_env(config) if env is None else env
    tb = str(out / "tensorboard")
    manager_kwargs = dict(
        sac_kwargs=config.sac,
        agent_sac_kwargs=config.agent_sac,
        fixed_policies=dict(config.fixed_policies),
        arena=config.arena_config(),
    )
    csv_cb = EpisodeCSVLogger(out / "episodes.csv")
    best_cb = BestPolicyCallback(out / "best")
    tb_cb = TeamTensorBoard(out / "tensorboard" / "team")
    total = config.episodes if config.episodes is not None else config.timesteps
    assert total is not None  # TrainSACConfig sets episodes when neither is given
    bar_cb = TeamProgressBar(
        total, "episode" if config.episodes is not None else "step", disable=not config.progress_bar
    )
    ck_cb = TeamCheckpointCallback(ckroot, config.checkpoint_every, config.keep_checkpoints)
    stop_cb = StopFileCallback(out / STOP_FILE)
    team: list[TeamCallback] = [csv_cb, best_cb, tb_cb, bar_cb, *extra_callbacks, stop_cb, ck_cb]
    resumed_from = None
    if resume and list_checkpoints(ckroot):
        path = latest_checkpoint(ckroot)
        manager, extra = load_checkpoint(path, env, tensorboard_log=tb, **manager_kwargs)
        states = extra.get("callbacks", {})
        for i, cb in enumerate(team):
            cb.load_state_dict(states.get(callback_key(cb, i), {}))
        resumed_from = path.name
        log.info(
            "resumed from %s (episode %d, %d joint steps)", path, manager.num_episodes, manager.num_timesteps
        )
    else:
        manager = MultiAgentSAC(
            env, learners=config.learners, seed=config.seed, tensorboard_log=tb, **manager_kwargs
        )
    atomic_write_json(out / "config.json", config.to_dict())
    manager.learn(
        total_timesteps=config.timesteps,
        episodes=config.episodes,
        callbacks=team,
        agent_callbacks=agent_callbacks,
        log_interval=config.log_interval,
    )
    return finish_run(out, manager, best_cb, stop_cb, resumed_from, t0)


def finish_run(
    out: Path,
    manager: Any,
    best_cb: Any,
    stop_cb: Any,
    resumed_from: Any,
    t0: float,
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Save ``final/`` and write the run's ``manifest.json`` (last): what every stage-1 trainer ends with.

    ``manager`` is a :class:`~mmots.marl.manager.MultiAgentSAC` or anything with its counters, ``models`` and
    ``wall_s``/``wall_offset_s`` (the shared learner of :mod:`mmots.marl.shared`); ``t0`` the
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
    }
    atomic_write_json(out / "manifest.json", manifest)
    return manifest
