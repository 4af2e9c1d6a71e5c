"""How often stage 1's clutter arena starts a target hidden from its pursuer (stage 1's clutter switch).

For ``hidden_target_fraction`` 0, 0.5 and 1 in ``CLUTTER_STAGE1_ARENA`` (train mode, 2 pursuers, 2 paired
static evaders), resets 100 seeds and prints the % of (pursuer i, evader i) start pairs whose straight line
crosses an obstacle (:func:`mmots.envs.layouts_clutter.line_of_sight_blocked`).

    python results/clutter/clutter_hidden_share.py
"""

from __future__ import annotations

import numpy as np

from mmots.envs import pursuit_evasion_v0
from mmots.envs.layouts_clutter import CLUTTER_STAGE1_ARENA, line_of_sight_blocked


def hidden_share(frac: float, seeds: int = 100) -> float:
    """% of the start pairs of ``seeds`` resets with the target hidden."""
    env = pursuit_evasion_v0.parallel_env(
        **{**CLUTTER_STAGE1_ARENA, "hidden_target_fraction": frac},
        mode="train",
        n_pursuers=2,
        n_evaders=2,
        evader="static",
    )
    hits: list[bool] = []
    for s in range(seeds):
        env.reset(seed=s)
        pos = env.world.pos
        hits += line_of_sight_blocked(env.world.scene, pos[:2], pos[2:4]).tolist()
    return 100.0 * float(np.mean(hits))


if __name__ == "__main__":
    for frac in (0.0, 0.5, 1.0):
        print(f"hidden_target_fraction {frac}: {hidden_share(frac):.1f} % of start pairs hidden")
