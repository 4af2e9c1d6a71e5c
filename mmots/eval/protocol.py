"""The evaluation protocol of Table 2: which episodes every policy is flown on.

An evaluation *cell* is one capture distance x one team size. Its episodes are fixed by a
:class:`Protocol` alone, as a list of :class:`EpisodeSpec` (an environment seed and ``reset`` options):

- ``start="fig6"``: explicit start states, the paper's Fig. 6 positions (``mmots.envs.FIG6_PURSUERS``, the
  first ``n``, and ``FIG6_EVADER``, all facing +y) each moved by a uniform jitter of ``start_jitter_m`` per
  coordinate, by :func:`mmots.envs.starts.fig6_starts` (the env's ``start="fig6"`` draws the same): the
  jitter is drawn from the episode seed's own generator for all four pursuers and the evader, so an
  ``n``-pursuer episode is the 4-pursuer episode with pursuers ``n..3`` left out: along the grid only the
  capture distance and the team size change.
- ``start="random"``: no start options; the environment draws clear random starts from the episode seed.

The environment draws the obstacle layout and the evader's own randomness from the episode seed at
``reset``, before any pursuer acts, so every policy flown on the same :class:`Protocol` meets the same start
states, and the same evader stream for as long as its pursuers do the same thing.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Annotated, Any

import numpy as np
from pydantic import Field

from mmots._config import NonNegativeInt, PositiveInt, check_planned_bytes, config
from mmots.envs.config import DEFAULT_EVADER, FIG6_PURSUERS, ArenaConfig, ArenaOverrides, Start
from mmots.envs.starts import fig6_starts
from mmots.registry import EVADER_BEHAVIOURS

#: memory an evaluated episode holds per UAV and step while its cell flies (``record=False``: the float64
#: position, 16 B, and the acting flag, 1 B, of every UAV, and the 8 B episode index of the step) and per step
CELL_BYTES_PER_UAV_STEP, CELL_BYTES_PER_STEP = 17, 8


def check_cell_memory(protocol: Protocol, n_pursuers: int) -> None:
    """``ValueError`` naming ``episodes`` when one cell of ``n_pursuers`` (its episodes fly in one batch, with
    one evader) would not fit in memory (:func:`mmots._config.check_planned_bytes`)."""
    uavs = n_pursuers + 1
    per_episode = protocol.max_steps * (CELL_BYTES_PER_UAV_STEP * uavs + CELL_BYTES_PER_STEP)
    check_planned_bytes(
        "episodes",
        protocol.episodes,
        protocol.episodes * per_episode,
        f"a cell's {protocol.episodes} episodes of up to {protocol.max_steps} steps and {uavs} UAVs fly in "
        "one batch",
    )


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode of a cell: ``env.reset(seed=seed, options=options)``."""

    seed: int
    options: dict[str, Any] | None = None

    def starts(self) -> dict[str, tuple[float, float, float]] | None:
        """The explicit start states ``{agent: (x m, y m, heading rad)}``, or ``None`` (random starts)."""
        return None if self.options is None else self.options["start"]


@config
class Protocol:
    """The seeded episodes of one evaluation (identical for every policy evaluated with it)."""

    episodes: PositiveInt = 100
    """episodes per cell"""
    seed: NonNegativeInt = 0
    """protocol seed; the per-episode environment seeds are derived from it"""
    start: Start = "fig6"
    """``"fig6"``: the paper's Fig. 6 starts with per-episode jitter; ``"random"``: random clear starts"""
    start_jitter_m: Annotated[float, Field(ge=0, lt=50)] = 5.0
    """``"fig6"`` only: uniform jitter (m) of each start coordinate, drawn per episode from its seed"""
    evader: str = DEFAULT_EVADER
    """evader behaviour (a :data:`mmots.registry.EVADER_BEHAVIOURS` name): ``"avoid"`` (the default protocol),
    ``"flee"``, ``"static"``, ..."""
    max_steps: PositiveInt = 3000
    """step limit of an episode (0.5 s steps; 3000 as in the paper)"""
    arena: ArenaOverrides = field(default_factory=dict)
    """further ``ArenaConfig`` fields (e.g. ``{"obstacles": "empty"}``); the grid sets the rest"""

    def _check(self) -> None:
        check_cell_memory(self, 1)  # the smallest team; a Grid checks its own team sizes
        if self.evader not in EVADER_BEHAVIOURS:
            raise ValueError(
                f"evader: unknown behaviour {self.evader!r}; known: {', '.join(EVADER_BEHAVIOURS.names())}"
            )
        reserved = {"capture_distance", "n_pursuers", "n_evaders", "mode", "start", "evader", "max_steps"}
        clash = sorted(reserved & set(self.arena))
        if clash:
            raise ValueError(
                f"arena: {clash[0]!r} is set by the protocol, not by arena (value {self.arena[clash[0]]!r})"
            )

    def episode_seeds(self) -> list[int]:
        """The ``episodes`` environment seeds (uint32), the same for every cell and every policy."""
        # SeedSequence decorrelates neighbouring protocol seeds (seed 0 and 1 share no episodes).
        state = np.random.SeedSequence([self.seed, 0x7AB1E2]).generate_state(self.episodes, dtype=np.uint32)
        return [int(s) for s in state]

    def check_team_size(self, n_pursuers: Any) -> None:
        """Raise ``ValueError`` unless the start layout has room for ``n_pursuers`` (Fig. 6 has four starts)."""
        limit = len(FIG6_PURSUERS) if self.start == "fig6" else None
        if (
            not isinstance(n_pursuers, int)
            or isinstance(n_pursuers, bool)
            or n_pursuers < 1
            or (limit is not None and n_pursuers > limit)
        ):
            allowed = f"1..{limit} (the {self.start} start has {limit} pursuers)" if limit else ">= 1"
            raise ValueError(f"n_pursuers: expected an integer in {allowed}, got {n_pursuers!r}")

    def episode_specs(self, n_pursuers: int) -> list[EpisodeSpec]:
        """The episodes of an ``n_pursuers`` cell (the capture distance does not change them)."""
        self.check_team_size(n_pursuers)
        seeds = self.episode_seeds()
        if self.start == "random":
            return [EpisodeSpec(s) for s in seeds]
        specs = []
        for s in seeds:
            # its own stream (not the env's), so the jitter does not depend on the team size
            xyh = fig6_starts(s, n_pursuers, 1, self.start_jitter_m)
            start = {f"pursuer_{i}": xyh[i] for i in range(n_pursuers)}
            start["evader_0"] = xyh[-1]
            specs.append(EpisodeSpec(s, {"start": start}))
        return specs

    def arena_config(self, capture_distance_m: float, n_pursuers: int) -> ArenaConfig:
        """The game-mode :class:`ArenaConfig` of one cell (start states come from :meth:`episode_specs`)."""
        return ArenaConfig(
            **self.arena,
            mode="game",
            n_pursuers=n_pursuers,
            n_evaders=1,
            capture_distance=capture_distance_m,
            start=self.start,
            evader=self.evader,
            max_steps=self.max_steps,
        )

    def replace(self, **changes: Any) -> Protocol:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable dict (the protocol's part of a cache key)."""
        return dataclasses.asdict(self)
