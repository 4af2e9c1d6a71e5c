"""Small synthetic tables in the dataset schema (docs/CONTRACTS.md), for tests, benchmarks and the example.

The actions are a fixed smooth function of the observation (steer toward the bearing, brake near
obstacles), so a model can learn them; rewards are ``+2``/``-2`` by whether the distance to the target shrank.
"""

from __future__ import annotations

from typing import Any, cast

import datasets
import numpy as np

from mmots.policy import ACT_DIM, OBS_DIM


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
    cols: dict[str, list[Any]] = {
        k: []
        for k in (
            "observations",
            "actions",
            "rewards",
            "returns_to_go",
            "timesteps",
            "terminals",
            "episode_id",
            "agent_id",
            "role",
            "seed",
            "captures",
            "collided",
            "length",
            "episode_return",
        )
    }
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
            act = expert_action(obs)
            dist = obs[:, 24]
            rew = np.where(np.diff(dist, append=dist[-1]) < 0, 2.0, -2.0).astype(np.float32)
            rtg = np.cumsum(rew[::-1].astype(np.float64))[::-1].astype(np.float32)
            terminals = np.zeros(T, dtype=bool)
            cols["observations"].append(obs)
            cols["actions"].append(act)
            cols["rewards"].append(rew)
            cols["returns_to_go"].append(rtg)
            cols["timesteps"].append(np.arange(T, dtype=np.int64))
            cols["terminals"].append(terminals)
            cols["episode_id"].append(ep)
            cols["agent_id"].append(agent_id)
            cols["role"].append(role)
            cols["seed"].append(seed * 1000 + ep)
            cols["captures"].append(0)
            cols["collided"].append(False)
            cols["length"].append(T)
            cols["episode_return"].append(float(rtg[0]))
            if role == "pursuer":
                pursuer_obs.append(obs)
    features = datasets.Features(
        {
            "observations": datasets.Array2D(shape=(None, OBS_DIM), dtype="float32"),
            "actions": datasets.Array2D(shape=(None, ACT_DIM), dtype="float32"),
            "rewards": datasets.Sequence(datasets.Value("float32")),
            "returns_to_go": datasets.Sequence(datasets.Value("float32")),
            "timesteps": datasets.Sequence(datasets.Value("int64")),
            "terminals": datasets.Sequence(datasets.Value("bool")),
            "episode_id": datasets.Value("int64"),
            "agent_id": datasets.Value("string"),
            "role": datasets.Value("string"),
            "seed": datasets.Value("int64"),
            "captures": datasets.Value("int64"),
            "collided": datasets.Value("bool"),
            "length": datasets.Value("int64"),
            "episode_return": datasets.Value("float32"),
        }
    )
    table = datasets.Dataset.from_dict(cols, features=features)
    allobs = np.concatenate(pursuer_obs).astype(np.float64)
    pursuer_returns = [r for r, role in zip(cols["episode_return"], cols["role"]) if role == "pursuer"]
    stats = {
        "obs_mean": allobs.mean(axis=0).astype(np.float32),
        "obs_std": allobs.std(axis=0).astype(np.float32),
        "max_return": float(max(pursuer_returns)),
    }
    return table, stats
