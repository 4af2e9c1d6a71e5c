"""K-step windows of the offline table, as the Decision Transformer sees them.

The table (one row per episode x agent, see ``docs/CONTRACTS.md``) is flattened once into contiguous arrays
(:class:`Trajectories`): states normalised with the stored statistics, actions clipped to ``[-1, 1]``,
returns-to-go divided by the return scale. A *window* is named by the global index of its last step; it
covers the ``K`` steps ending there, and steps before the start of its trajectory are left padding
(zeros, ``attention_mask == 0``), exactly as the flying policy pads an episode's first steps.

:class:`WindowCollator` turns a list of window indices (what the ``Trainer``'s sampler draws from a
:class:`WindowDataset`) into the model's batch; :meth:`WindowCollator.sample` draws a seeded batch directly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from mmots.policy import ACT_DIM, OBS_DIM

#: the std floor used when normalising states (a constant feature would divide by zero)
STD_FLOOR = 1e-6


def normalise_stats(
    obs_mean: Sequence[float] | np.ndarray, obs_std: Sequence[float] | np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Validate the stored statistics and return ``float32 [28]`` mean and floored std."""
    mean = np.asarray(obs_mean, dtype=np.float32).reshape(-1)
    std = np.asarray(obs_std, dtype=np.float32).reshape(-1)
    if mean.shape != (OBS_DIM,) or not np.all(np.isfinite(mean)):
        raise ValueError(f"obs_mean: expected {OBS_DIM} finite values, got shape {mean.shape}")
    if std.shape != (OBS_DIM,) or not np.all(np.isfinite(std)) or np.any(std < 0):
        raise ValueError(f"obs_std: expected {OBS_DIM} finite values >= 0, got shape {std.shape}")
    return mean, np.maximum(std, STD_FLOOR).astype(np.float32)


@dataclass
class Trajectories:
    """Trajectories of one role flattened into contiguous arrays (``N`` steps in ``M`` trajectories).

    ``states float32 [N, 28]`` (normalised), ``actions float32 [N, 2]`` (in ``[-1, 1]``),
    ``returns_to_go float32 [N]`` (scaled), ``timesteps int64 [N]``, ``starts int64 [M]`` (global index of
    each trajectory's first step), ``lengths int64 [M]``, ``episode_ids int64 [M]``, ``episode_returns
    float32 [M]`` (unscaled).
    """

    states: np.ndarray
    actions: np.ndarray
    returns_to_go: np.ndarray
    timesteps: np.ndarray
    starts: np.ndarray
    lengths: np.ndarray
    episode_ids: np.ndarray
    episode_returns: np.ndarray

    @property
    def n_steps(self) -> int:
        return int(self.states.shape[0])

    @property
    def traj_of_step(self) -> np.ndarray:
        """``int64 [N]``: the trajectory each global step belongs to."""
        return np.repeat(np.arange(len(self.lengths)), self.lengths)

    @classmethod
    def from_table(
        cls,
        table,
        obs_mean: Sequence[float] | np.ndarray,
        obs_std: Sequence[float] | np.ndarray,
        return_scale: float,
        role: str | None = "pursuer",
    ) -> Trajectories:
        """Flatten the rows of ``table`` (a ``datasets.Dataset``) whose ``role`` is ``role`` (all if None)."""
        if not (np.isfinite(return_scale) and return_scale > 0):
            raise ValueError(f"return_scale: must be a finite number > 0, got {return_scale!r}")
        mean, std = normalise_stats(obs_mean, obs_std)
        missing = {"observations", "actions", "returns_to_go", "timesteps"} - set(table.column_names)
        if missing:
            raise ValueError(f"dataset: missing columns {sorted(missing)} (see docs/CONTRACTS.md)")
        if role is not None and "role" in table.column_names:
            roles = list(table["role"])
            keep = [i for i, r in enumerate(roles) if r == role]
            table = table.select(keep)
        if len(table) == 0:
            raise ValueError(f"dataset: no rows with role {role!r}")
        rows = table.with_format("numpy")
        obs, act, rtg, ts, lengths = [], [], [], [], []
        for i in range(len(rows)):
            row = rows[i]
            o = np.asarray(row["observations"], dtype=np.float32).reshape(-1, OBS_DIM)
            a = np.asarray(row["actions"], dtype=np.float32).reshape(-1, ACT_DIM)
            g = np.asarray(row["returns_to_go"], dtype=np.float32).reshape(-1)
            t = np.asarray(row["timesteps"], dtype=np.int64).reshape(-1)
            if not (len(o) == len(a) == len(g) == len(t)) or len(o) == 0:
                raise ValueError(
                    f"dataset: row {i} has unequal or empty lengths (observations {len(o)}, actions {len(a)}, "
                    f"returns_to_go {len(g)}, timesteps {len(t)})"
                )
            obs.append(o)
            act.append(a)
            rtg.append(g)
            ts.append(t)
            lengths.append(len(o))
        states = (np.concatenate(obs) - mean) / std
        actions = np.clip(np.concatenate(act), -1.0, 1.0)
        returns_to_go = np.concatenate(rtg) / np.float32(return_scale)
        for name, arr in (("observations", states), ("actions", actions), ("returns_to_go", returns_to_go)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"dataset: column {name!r} holds NaN or inf")
        lengths_arr = np.asarray(lengths, dtype=np.int64)
        starts = np.concatenate([[0], np.cumsum(lengths_arr)[:-1]]).astype(np.int64)
        if "episode_id" in table.column_names:
            episode_ids = np.asarray(list(table["episode_id"]), dtype=np.int64)
        else:
            episode_ids = np.arange(len(lengths_arr), dtype=np.int64)
        if "episode_return" in table.column_names:
            episode_returns = np.asarray(list(table["episode_return"]), dtype=np.float32)
        else:
            episode_returns = np.asarray([g[0] for g in rtg], dtype=np.float32)
        return cls(
            states=states.astype(np.float32),
            actions=actions.astype(np.float32),
            returns_to_go=returns_to_go.astype(np.float32),
            timesteps=np.concatenate(ts),
            starts=starts,
            lengths=lengths_arr,
            episode_ids=episode_ids,
            episode_returns=episode_returns,
        )

    def window_ends(self, trajectories: np.ndarray | None = None) -> np.ndarray:
        """``int64 [n]``: the global index of every step of the given trajectories (all if None)."""
        idx = np.arange(len(self.lengths)) if trajectories is None else np.asarray(trajectories)
        if len(idx) == 0:
            return np.zeros(0, dtype=np.int64)
        return np.concatenate([np.arange(self.starts[i], self.starts[i] + self.lengths[i]) for i in idx])

    def split_by_episode(self, eval_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
        """Trajectory indices ``(train, eval)``; all agents of one episode fall on the same side.

        At least one episode is held out and at least one kept, so a table of two episodes still splits.
        """
        episodes = np.unique(self.episode_ids)
        if len(episodes) < 2:
            raise ValueError(
                f"dataset: a held-out split needs at least 2 episodes, got {len(episodes)} "
                f"(episode_ids {episodes.tolist()})"
            )
        rng = np.random.default_rng(seed)
        n_eval = min(max(1, int(round(eval_fraction * len(episodes)))), len(episodes) - 1)
        held = set(rng.permutation(episodes)[:n_eval].tolist())
        is_eval = np.array([e in held for e in self.episode_ids])
        return np.flatnonzero(~is_eval), np.flatnonzero(is_eval)

    def top_episodes(self, idx: np.ndarray, fraction: float) -> np.ndarray:
        """The trajectories of ``idx`` whose episodes are the best ``fraction`` of the episodes of ``idx``.

        An episode's score is the mean return of its trajectories in ``idx``; ties go to the lower episode id.
        ``ceil(fraction * episodes)`` episodes are kept (at least one), each with all of its trajectories.
        """
        if not 0 < fraction <= 1:
            raise ValueError(f"top_fraction: expected a fraction in (0, 1], got {fraction!r}")
        idx = np.asarray(idx, dtype=np.int64)
        if fraction == 1 or len(idx) == 0:
            return idx
        eps = self.episode_ids[idx]
        episodes = np.unique(eps)
        score = np.array([self.episode_returns[idx[eps == e]].mean() for e in episodes])
        n_keep = max(1, int(np.ceil(fraction * len(episodes) - 1e-9)))
        order = np.lexsort((episodes, -score))  # best score first, then the lower episode id
        kept = set(episodes[order[:n_keep]].tolist())
        return idx[np.array([e in kept for e in eps])]


class WindowDataset(torch.utils.data.Dataset):
    """A ``torch`` dataset whose items are window indices (global last-step indices), for the ``Trainer``."""

    def __init__(self, ends: np.ndarray):
        self.ends = np.asarray(ends, dtype=np.int64)

    def __len__(self) -> int:
        return len(self.ends)

    def __getitem__(self, i: int) -> int:
        return int(self.ends[i])


class WindowCollator:
    """Build Decision Transformer batches of ``K``-step windows from :class:`Trajectories`.

    Returns ``states float32 [B, K, 28]``, ``actions float32 [B, K, 2]``, ``returns_to_go float32 [B, K, 1]``,
    ``timesteps int64 [B, K]`` and ``attention_mask float32 [B, K]`` (1 on real steps, 0 on the left padding).
    With ``return_conditioned=False`` (behaviour cloning) the returns-to-go are all zero.
    """

    def __init__(
        self,
        trajectories: Trajectories,
        context_length: int,
        max_ep_len: int,
        return_conditioned: bool = True,
    ):
        if context_length < 1:
            raise ValueError(f"context_length: must be a positive integer, got {context_length!r}")
        longest = int(trajectories.timesteps.max()) if trajectories.n_steps else 0
        if longest >= max_ep_len:
            raise ValueError(
                f"max_ep_len: must exceed the largest timestep in the table ({longest}), got {max_ep_len!r}"
            )
        self.traj = trajectories
        self.context_length = int(context_length)
        self.max_ep_len = int(max_ep_len)
        self.return_conditioned = bool(return_conditioned)
        self._start_of_step = trajectories.starts[trajectories.traj_of_step]

    def __call__(self, ends: Sequence[int]) -> dict[str, torch.Tensor]:
        """Collate the windows ending at global step indices ``ends`` (``[B]``)."""
        return self.windows(np.asarray(ends, dtype=np.int64))

    def windows(self, ends: np.ndarray) -> dict[str, torch.Tensor]:
        """The batch of windows ending at ``ends`` (``int64 [B]``), as tensors."""
        k = self.context_length
        idx = ends[:, None] - (k - 1) + np.arange(k)[None, :]  # [B, K] global step indices
        valid = idx >= self._start_of_step[ends][:, None]
        idx = np.where(valid, idx, 0)
        mask = valid.astype(np.float32)
        states = self.traj.states[idx] * mask[..., None]
        actions = self.traj.actions[idx] * mask[..., None]
        if self.return_conditioned:
            rtg = self.traj.returns_to_go[idx] * mask
        else:
            rtg = np.zeros_like(mask)
        timesteps = np.where(valid, self.traj.timesteps[idx], 0)
        return {
            "states": torch.from_numpy(np.ascontiguousarray(states, dtype=np.float32)),
            "actions": torch.from_numpy(np.ascontiguousarray(actions, dtype=np.float32)),
            "returns_to_go": torch.from_numpy(np.ascontiguousarray(rtg[..., None], dtype=np.float32)),
            "timesteps": torch.from_numpy(np.ascontiguousarray(timesteps, dtype=np.int64)),
            "attention_mask": torch.from_numpy(mask),
        }

    def sample(self, rng: np.random.Generator, batch_size: int, ends: np.ndarray | None = None):
        """A batch of ``batch_size`` windows drawn uniformly (with replacement) from ``ends`` (all if None)."""
        pool = np.arange(self.traj.n_steps) if ends is None else np.asarray(ends)
        return self.windows(pool[rng.integers(0, len(pool), size=batch_size)])
