"""Choosing π* by evaluation (the "choosing π*" lever; ``TeamData.expert="evaluated"``).

The paper's π* is the stage-1 policy set of the highest training return (``RUN/best/``). A training episode
is one draw of a noisy game, and that policy set crashes in about half of fresh starts, so
:func:`select_expert` flies every saved candidate (:func:`mmots.marl.outputs.policy_candidates`: ``best/``,
the ``top/`` sets a run with ``TrainSACConfig.keep_top`` keeps, and ``final/``) deterministically on the
games the data will be collected in (``n`` pursuers against one evader, for every team size) and takes the
one with the highest mean success; ties go to fewer teammate collisions, then to the earlier candidate
(``best`` first). The episodes come from protocol seed :data:`SELECTION_SEED`, which no Table 2 cell and no
collection uses (``tests/test_expert_selection.py``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

#: protocol seed of the selection episodes (Table 2 uses the pipeline seeds 0-2; the target-return
#: sweep of ``results/stage2_levers/stage2_levers.py`` uses 100 as well, and is a selection on the same footing)
SELECTION_SEED = 100


def select_expert(
    run: str | Path,
    n_pursuers: Sequence[int],
    *,
    episodes: int,
    capture_distance_m: float,
    evader: str,
    start: Literal["fig6", "random"] = "fig6",
    start_jitter_m: float = 5.0,
    max_steps: int = 3000,
    arena: Mapping[str, Any] | None = None,
    seed: int = SELECTION_SEED,
    progress: bool = False,
) -> tuple[Path, list[dict[str, Any]]]:
    """The chosen policy set of stage-1 run ``run`` and one row per candidate and team size.

    Each row: ``candidate``, ``dir``, ``episode`` (the training episode it was saved after), ``n_pursuers``,
    ``success_rate``, ``uav_collision_rate``, ``chosen`` (bool). ``arena`` are ``ArenaConfig`` overrides of
    the games (the pipeline's shared arena). ``progress``: one bar over the candidates (with the best mean
    success so far), not one per candidate's grid.
    """
    from mmots._util import progress_bar
    from mmots.eval.grid import Grid, evaluate_grid
    from mmots.eval.protocol import Protocol
    from mmots.marl.outputs import policy_candidates, policy_manifest

    protocol = Protocol(
        episodes=episodes,
        seed=seed,
        start=start,
        start_jitter_m=start_jitter_m,
        evader=evader,
        max_steps=max_steps,
        arena=dict(arena or {}),
    )
    grid = Grid((float(capture_distance_m),), tuple(int(n) for n in n_pursuers), protocol)
    rows: list[dict[str, Any]] = []
    scores: list[tuple[float, float]] = []
    candidates = policy_candidates(run)
    bar = progress_bar(len(candidates), "select-expert", unit="candidate", enabled=progress, leave=True)
    for name, path in candidates:
        result = evaluate_grid(f"sac:{path}", grid, name=name, progress=False, sample_cells=())
        cells = result.rows()
        episode = policy_manifest(path).get("episode")
        for c in cells:
            rows.append(
                {
                    "candidate": name,
                    "dir": str(path),
                    "episode": episode,
                    "n_pursuers": int(c["n_pursuers"]),
                    "success_rate": float(c["success_rate"]),
                    "uav_collision_rate": float(c["uav_collision_rate"]),
                }
            )
        scores.append(
            (
                float(np.mean([float(c["success_rate"]) for c in cells])),
                float(np.nanmean([float(c["uav_collision_rate"]) for c in cells] + [0.0])),
            )
        )
        bar.set_postfix(best_success=f"{max(s for s, _ in scores):.0%}")
        bar.update(1)
    bar.close()
    # highest success, then fewest teammate collisions, then the earlier candidate
    best = min(range(len(candidates)), key=lambda i: (-scores[i][0], scores[i][1], i))
    for r in rows:
        r["chosen"] = r["candidate"] == candidates[best][0]
    return candidates[best][1], rows
