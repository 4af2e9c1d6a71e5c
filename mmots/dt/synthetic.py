"""Small synthetic tables in the dataset schema (docs/CONTRACTS.md), for tests, benchmarks and the example.

Rows are made by :func:`mmots.data.make_row` and the table by :func:`mmots.data.rows_to_dataset`, so a
synthetic table satisfies the dataset contract (:func:`mmots.data.check_dataset`) like a collected one.
The actions are a fixed smooth function of the observation (steer toward the bearing, brake near
obstacles), so a model can learn them; rewards are ``+2``/``-2`` by whether the distance to the target shrank.
Every row ends truncated (by the time limit), tier ``expert``.
"""

from __future__ import annotations

from typing import Any, cast

import datasets
import numpy as np

from mmots.data.schema import make_row, rows_to_dataset
from mmots.policy import OBS_DIM


def expert_action(obs: np.ndarray) -> np.ndarray:
    """The synthetic expert: ``float32 [..., 28] -> [..., 2]`` in ``[-1, 1]``."""
    bearing = obs[..., 27]
    min_lidar = obs[..., 25]
    accel = np.tanh(0.2 * (min_lidar - 15.0))
    yaw = np.tanh(2.0 * bearing)
    return np.stack([accel, yaw], axis=-1).astype(np.float32)


def synthetic_table(
    n_episodes: int = 4,
    n_pursuers: int = 2,
    length: int | tuple[int, int] = 30,
    seed: int = 0,
    with_evader: bool = True,
) -> tuple[datasets.Dataset, dict[str, Any]]:
    """``(table, stats)``: a table of ``n_episodes`` episodes and the ``obs_mean``/``obs_std``/``max_return`` stats.

    ``length`` is a fixed episode length or a ``(low, high)`` range drawn per episode. Each episode has
    ``n_pursuers`` pursuer rows (and one evader row with ``with_evader``).
    """
    rng = np.random.default_rng(seed)
    rows: list[dict[str, Any]] = []
    pursuer_obs = []
    for ep in range(n_episodes):
        if np.isscalar(length):
            T = int(cast(int, length))
        else:
            span = cast("tuple[int, int]", length)
            T = int(rng.integers(span[0], span[1] + 1))
        agents = [(f"pursuer_{i}", "pursuer") for i in range(n_pursuers)]
        if with_evader:
            agents.append(("evader_0", "evader"))
        for agent_id, role in agents:
            # a smooth random walk in physical units: lidar 0..50 m, distance, heading, bearing
            walk = np.cumsum(rng.normal(0.0, 0.3, size=(T, OBS_DIM)), axis=0)
            obs = np.empty((T, OBS_DIM), dtype=np.float32)
            obs[:, :24] = np.clip(25.0 + 3.0 * walk[:, :24], 0.0, 50.0)
            obs[:, 24] = np.abs(100.0 + 5.0 * walk[:, 24])
            obs[:, 25] = obs[:, :24].min(axis=1)
            obs[:, 26] = np.angle(np.exp(1j * 0.3 * walk[:, 26]))
            obs[:, 27] = np.angle(np.exp(1j * 0.3 * walk[:, 27]))
            dist = obs[:, 24]
            rows.append(
                make_row(
                    observations=obs,
                    actions=expert_action(obs),
                    rewards=np.where(np.diff(dist, append=dist[-1]) < 0, 2.0, -2.0),
                    terminated=False,
                    truncated=True,
                    episode_id=ep,
                    agent_id=agent_id,
                    role=role,
                    tier="expert",
                    seed=seed * 1000 + ep,
                    captures=0,
                    collided=False,
                )
            )
            if role == "pursuer":
                pursuer_obs.append(obs)
    table = rows_to_dataset(rows)
    allobs = np.concatenate(pursuer_obs).astype(np.float64)
    pursuer_returns = [r["episode_return"] for r in rows if r["role"] == "pursuer"]
    stats = {
        "obs_mean": allobs.mean(axis=0).astype(np.float32),
        "obs_std": allobs.std(axis=0).astype(np.float32),
        "max_return": float(max(pursuer_returns)),
    }
    return table, stats
