"""Team callbacks of the multi-agent manager: episodes.csv, best policy, checkpoints, TensorBoard, progress.

They see the joint episode (an :class:`mmots.marl.manager.EpisodeRecord`) after every finished episode.
Per-agent events go to ordinary SB3 callbacks (``agent_callbacks`` of :meth:`MultiAgentSAC.learn`).
Each team callback's ``state_dict`` is stored in checkpoints so that a resumed run carries on exactly
(the best return so far, the number of CSV rows committed).
"""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mmots._fs import atomic_write_text
from mmots._util import progress_bar
from mmots.marl.checkpoint import purge_tensorboard_from, save_checkpoint
from mmots.marl.manager import EpisodeRecord, TeamCallback
from mmots.marl.outputs import BEST_MANIFEST, save_models  # noqa: F401 - re-exported (mmots.marl.save_models)

if TYPE_CHECKING:  # pragma: no cover
    from stable_baselines3.common.logger import Logger


def episode_columns(agents: Sequence[str]) -> list[str]:
    """Column names of ``episodes.csv`` for these agents."""
    cols = ["episode", "seed", "length", "total_reward", "terminated", "truncated", "num_timesteps", "wall_s"]
    for a in agents:
        cols += [f"return_{a}", f"captures_{a}", f"collisions_{a}"]
    return cols


def episode_row(record: EpisodeRecord, agents: Sequence[str]) -> dict[str, Any]:
    """One ``episodes.csv`` row for a finished episode."""
    row: dict[str, Any] = {
        "episode": record.episode,
        "seed": record.seed,
        "length": record.length,
        "total_reward": record.total_reward,
        "terminated": int(record.terminated),
        "truncated": int(record.truncated),
        "num_timesteps": record.num_timesteps,
        "wall_s": round(record.wall_s, 3),
    }
    for a in agents:
        row[f"return_{a}"] = record.returns.get(a, 0.0)
        row[f"captures_{a}"] = record.captures.get(a, 0)
        row[f"collisions_{a}"] = record.collisions.get(a, 0)
    return row


class EpisodeCSVLogger(TeamCallback):
    """Append one row per finished episode to ``path`` (flushed each time; truncated back on resume)."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.rows = 0

    def on_training_start(self) -> None:
        self.agents = list(self.manager.env.possible_agents)
        self.columns = episode_columns(self.agents)
        if self.rows == 0 or not self.path.exists():
            self._rewrite([])
        else:
            # keep exactly the rows committed at the checkpoint we resumed from (later ones are replayed)
            with open(self.path, newline="") as f:
                kept = list(csv.DictReader(f))[: self.rows]
            self._rewrite(kept)

    def _rewrite(self, rows: list[dict[str, Any]]) -> None:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=self.columns)
        w.writeheader()
        w.writerows(rows)
        atomic_write_text(self.path, buf.getvalue())
        self.rows = len(rows)

    def on_episode_end(self, record: EpisodeRecord) -> bool:
        with open(self.path, "a", newline="") as f:
            csv.DictWriter(f, fieldnames=self.columns).writerow(episode_row(record, self.agents))
            f.flush()
        self.rows += 1
        return True

    def state_dict(self) -> dict[str, Any]:
        return {"rows": self.rows}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.rows = int(state.get("rows", 0))


def episode_info(record: EpisodeRecord, seed: int | None) -> dict[str, Any]:
    """What a saved policy set's manifest records about the training episode it was saved after."""
    return {
        "episode": record.episode,
        "total_reward": record.total_reward,
        "returns": record.returns,
        "captures": record.captures,
        "collisions": record.collisions,
        "length": record.length,
        "num_timesteps": record.num_timesteps,
        "seed": seed,
    }


class BestPolicyCallback(TeamCallback):
    """Save the learners after the episode with the highest total reward so far as ``directory``
    (the paper's optimal policy pi*): the weights as they are at the end of that episode."""

    def __init__(self, directory: str | os.PathLike):
        self.directory = Path(directory)
        self.best_total_reward = float("-inf")
        self.best_episode = -1
        self.saves = 0

    def on_episode_end(self, record: EpisodeRecord) -> bool:
        if record.total_reward > self.best_total_reward:
            self.best_total_reward = record.total_reward
            self.best_episode = record.episode
            save_models(self.manager, self.directory, episode_info(record, self.manager.seed))
            self.saves += 1
        return True

    def state_dict(self) -> dict[str, Any]:
        best = self.best_total_reward
        return {
            "best_total_reward": None if best == float("-inf") else best,
            "best_episode": self.best_episode,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        v = state.get("best_total_reward")
        self.best_total_reward = float("-inf") if v is None else float(v)
        self.best_episode = int(state.get("best_episode", -1))


class TopPoliciesCallback(TeamCallback):
    """Keep the policy sets after the ``k`` highest-return training episodes as ``directory/epNNNNNN/``
    (``NNNNNN``: the 0-based episode), models only, so that π* can be chosen by evaluation rather than by
    training return alone (:func:`mmots.eval.expert.select_expert`; ``TrainSACConfig.keep_top``).

    A set is saved when its episode enters the top ``k`` (ties keep the earlier episode) and deleted when
    it drops out. The list is in the checkpoints' callback state; a resumed run replays the episodes after
    its checkpoint identically, so it saves and deletes the same sets again. At the end of training any
    ``epNNNNNN`` policy set in ``directory`` that is not in the list (left by a killed run) is removed.
    """

    def __init__(self, directory: str | os.PathLike, k: int):
        if not isinstance(k, int) or isinstance(k, bool) or k < 1:
            raise ValueError(f"keep_top: expected an integer >= 1, got {k!r}")
        self.directory = Path(directory)
        self.k = k
        self.kept: list[tuple[float, int]] = []  # (total reward, episode)

    def path(self, episode: int) -> Path:
        return self.directory / f"ep{episode:06d}"

    def on_episode_end(self, record: EpisodeRecord) -> bool:
        reward, ep = float(record.total_reward), int(record.episode)
        if len(self.kept) < self.k or reward > min(r for r, _ in self.kept):
            save_models(self.manager, self.path(ep), episode_info(record, self.manager.seed))
            self.kept.append((reward, ep))
            if len(self.kept) > self.k:
                worst = min(self.kept, key=lambda t: (t[0], -t[1]))  # lowest return, then the latest
                self.kept.remove(worst)
                shutil.rmtree(self.path(worst[1]), ignore_errors=True)
        return True

    def on_training_end(self) -> None:
        keep = {self.path(ep).name for _, ep in self.kept}
        if self.directory.is_dir():
            for p in self.directory.iterdir():
                if p.is_dir() and p.name not in keep and p.name.startswith("ep") and p.name[2:].isdigit():
                    if (p / BEST_MANIFEST).is_file() or not any(p.iterdir()):
                        shutil.rmtree(p)

    def state_dict(self) -> dict[str, Any]:
        return {"kept": [[r, ep] for r, ep in self.kept]}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.kept = [(float(r), int(ep)) for r, ep in state.get("kept", [])]


class TeamCheckpointCallback(TeamCallback):
    """Write a whole-team checkpoint every ``every_episodes`` episodes and at the end of training.

    Unlike SB3's ``CheckpointCallback`` (one model's zip every n steps, in place, no RNG state), this saves
    every learner, replay buffer and RNG state as one atomic unit at an episode boundary
    (:func:`mmots.marl.checkpoint.save_checkpoint`), so a run resumes from it exactly.

    The other team callbacks of the run (``manager.team_callbacks``) have their ``state_dict`` stored in it.
    """

    def __init__(self, root: str | os.PathLike, every_episodes: int = 5, keep: int = 2):
        if not isinstance(every_episodes, int) or every_episodes < 1:
            raise ValueError(f"checkpoint_every: expected an integer >= 1, got {every_episodes!r}")
        self.root = Path(root)
        self.every = every_episodes
        self.keep = keep
        self.last_saved = -1
        self.saves = 0

    def _save(self) -> None:
        team = getattr(self.manager, "team_callbacks", [])
        extra = {"callbacks": {callback_key(cb, i): cb.state_dict() for i, cb in enumerate(team)}}
        save_checkpoint(self.manager, self.root, extra=extra, keep=self.keep)
        self.last_saved = self.manager.num_episodes
        self.saves += 1

    def on_episode_end(self, record: EpisodeRecord) -> bool:
        if self.manager.num_episodes % self.every == 0:
            self._save()
        return True

    def on_training_end(self) -> None:
        if not self.manager.in_episode and self.last_saved != self.manager.num_episodes:
            self._save()


def callback_key(cb: TeamCallback, index: int) -> str:
    """The key of a team callback's state in a checkpoint (its position and class name)."""
    return f"{index}:{type(cb).__name__}"


class TeamTensorBoard(TeamCallback):
    """TensorBoard scalars per episode under ``log_dir`` (``team/total_reward``, per-agent returns, ...)."""

    def __init__(self, log_dir: str | os.PathLike):
        self.log_dir = str(log_dir)
        self.logger: Logger | None = None

    def on_training_start(self) -> None:
        from stable_baselines3.common.logger import configure

        self.logger = configure(self.log_dir, ["tensorboard"])
        if self.manager.num_timesteps > 0:  # resumed: drop what a killed process logged after the checkpoint
            purge_tensorboard_from(self.logger, self.manager.num_timesteps + 1)

    def on_episode_end(self, record: EpisodeRecord) -> bool:
        lg = self.logger
        assert lg is not None  # set in on_training_start
        lg.record("team/total_reward", record.total_reward)
        lg.record("team/length", record.length)
        lg.record("team/captures", sum(record.captures[a] for a in self.manager.learner_ids))
        lg.record("team/collisions", sum(record.collisions.values()))
        for a in self.manager.learner_ids:
            lg.record(f"agents/{a}/return", record.returns[a])
            lg.record(f"agents/{a}/captures", record.captures[a])
        lg.dump(step=record.num_timesteps)
        return True

    def on_training_end(self) -> None:
        if self.logger is not None:
            self.logger.close()


class TeamProgressBar(TeamCallback):
    """Progress over joint steps (``unit="step"``) or episodes (``unit="episode"``): a tqdm bar on a terminal,
    at most 20 plain lines in a log file, with the last episode, its total reward and the best so far.

    One bar for the team rather than SB3's ``ProgressBarCallback``: that one counts the steps of one
    learner's ``learn`` call, and the manager drives every learner in lock-step (one bar each would repeat
    the same count), so the team bar counts joint steps and shows the team's return."""

    def __init__(self, total: int, unit: str = "step", disable: bool = False):
        if unit not in ("step", "episode"):
            raise ValueError(f"unit: expected 'step' or 'episode', got {unit!r}")
        self.total, self.unit, self.disable = total, unit, disable
        self.bar: Any = None  # a tqdm bar or mmots._util.LineProgress
        self.best = float("-inf")

    def on_training_start(self) -> None:
        done = self.manager.num_timesteps if self.unit == "step" else self.manager.num_episodes
        # a bar on a terminal, at most 20 plain lines in a log file (mmots._util.progress_bar)
        self.bar = progress_bar(
            self.total, "train-sac", unit=self.unit, enabled=not self.disable, initial=done, leave=True
        )

    def on_step(self) -> bool:
        if self.unit == "step":
            assert self.bar is not None  # set in on_training_start
            self.bar.update(1)
        return True

    def on_episode_end(self, record: EpisodeRecord) -> bool:
        self.best = max(self.best, record.total_reward)
        assert self.bar is not None  # set in on_training_start
        if self.unit == "episode":
            self.bar.update(1)
        self.bar.set_postfix(ep=record.episode, total=round(record.total_reward), best=round(self.best))
        return True

    def on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.close()


class StopFileCallback(TeamCallback):
    """Stop training cleanly at the next episode end once the file ``path`` exists (``touch DIR/STOP``):
    the run then takes its final checkpoint and writes ``final/`` and its manifest, ready to resume."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.stopped = False

    def on_episode_end(self, record: EpisodeRecord) -> bool:
        if self.path.exists():
            self.stopped = True
            return False
        return True


def read_best_manifest(directory: str | os.PathLike) -> dict[str, Any]:
    """The manifest of a saved policy set (``best/`` or ``final/``)."""
    return json.loads((Path(directory) / BEST_MANIFEST).read_text())
