"""The paper's Fig. 6 start states with a seeded jitter: one implementation for the env and the protocol.

:func:`fig6_starts` draws the jitter of *all four* Fig. 6 pursuers and of every evader from its own
generator, ``np.random.default_rng([seed, FIG6_STREAM])``, whatever the team size, so an ``n``-pursuer
start is the 4-pursuer start of the same seed with pursuers ``n..3`` left out: along the evaluation grid
only the capture distance and the team size change. The stream is the one the evaluation protocol has
always drawn (``mmots.eval.protocol``; Table 2's committed episodes were flown from it).
"""

from __future__ import annotations

import math

import numpy as np

from mmots.envs.config import FIG6_EVADER, FIG6_PURSUERS

#: heading of every Fig. 6 start (rad): facing +y, toward the evader
FIG6_HEADING = math.pi / 2
#: second word of the jitter generator's seed, ``default_rng([seed, FIG6_STREAM])``
FIG6_STREAM = 0x5747


def fig6_starts(
    seed: int, n_pursuers: int, n_evaders: int = 1, jitter_m: float = 0.0
) -> list[tuple[float, float, float]]:
    """``[(x m, y m, heading rad)]`` of ``n_pursuers`` pursuers then ``n_evaders`` evaders for one episode.

    Every coordinate of the Fig. 6 positions (``FIG6_PURSUERS``, then ``FIG6_EVADER`` for each evader)
    moves by a uniform jitter in ``[-jitter_m, jitter_m]`` drawn from ``seed`` alone (see the module
    docstring); every heading is :data:`FIG6_HEADING`. ``ValueError`` for a team the layout cannot hold.
    """
    if not isinstance(n_pursuers, int) or not 1 <= n_pursuers <= len(FIG6_PURSUERS):
        raise ValueError(f"n_pursuers: expected an integer in 1..{len(FIG6_PURSUERS)}, got {n_pursuers!r}")
    if not isinstance(n_evaders, int) or n_evaders < 1:
        raise ValueError(f"n_evaders: expected an integer >= 1, got {n_evaders!r}")
    if not math.isfinite(jitter_m) or jitter_m < 0:
        raise ValueError(f"jitter_m: expected a finite number >= 0, got {jitter_m!r}")
    base = np.array([*FIG6_PURSUERS, *[FIG6_EVADER] * n_evaders], dtype=np.float64)
    xy = base + np.random.default_rng([seed, FIG6_STREAM]).uniform(-jitter_m, jitter_m, base.shape)
    rows = [*range(n_pursuers), *range(len(FIG6_PURSUERS), len(base))]
    return [(float(xy[i, 0]), float(xy[i, 1]), FIG6_HEADING) for i in rows]
