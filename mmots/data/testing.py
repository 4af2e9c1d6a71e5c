"""Small synthetic datasets for tests (here and in stage 2): valid rows without running the environment."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from mmots.data.schema import make_row


def synthetic_rows(
    n_episodes: int = 3,
    seed: int = 0,
    agents: Sequence[str] = ("pursuer_0", "pursuer_1", "evader_0"),
    min_len: int = 5,
    max_len: int = 12,
    tier: str = "expert",
) -> list[dict[str, Any]]:
    """Rows of ``n_episodes`` fake episodes (lengths ``min_len .. max_len``, integer rewards as in eq. 22).

    Observations are uniform in ``[0, 50]`` (m / rad are not respected), actions uniform in ``[-1, 1]``;
    odd episodes end terminal (with a collision), even ones truncated. Deterministic in ``seed``.
    """
    if n_episodes < 1:
        raise ValueError(f"n_episodes: must be >= 1, got {n_episodes}")
    rng = np.random.default_rng(seed)
    rows = []
    for e in range(n_episodes):
        T = int(rng.integers(min_len, max_len + 1))
        for agent in agents:
            rows.append(
                make_row(
                    observations=rng.uniform(0.0, 50.0, size=(T, 28)),
                    actions=rng.uniform(-1.0, 1.0, size=(T, 2)),
                    rewards=rng.choice([-2.0, 0.0, 2.0, 80.0], size=T),
                    terminated=bool(e % 2),
                    truncated=not bool(e % 2),
                    episode_id=e,
                    agent_id=agent,
                    role=agent.split("_")[0],
                    tier=tier,
                    seed=100 + e,
                    captures=int(rng.integers(0, 3)),
                    collided=bool(e % 2),
                )
            )
    return rows
