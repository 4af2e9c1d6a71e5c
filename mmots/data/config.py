"""What a collection run rolls out: :class:`CollectConfig` (kept apart from :mod:`mmots.data.collect`, so
that reading or validating it imports no ``datasets``; see that module for what each tier means)."""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import field
from typing import Annotated, Any, Literal

from pydantic import BeforeValidator

from mmots._config import Lax, NonNegativeInt, PositiveInt, check_planned_bytes, config
from mmots.envs.config import ArenaConfig, ArenaOverrides

#: the quality labels of a collection (D4RL/Minari style), the values of the table's ``tier`` column
TIERS = ("expert", "medium", "random")
#: memory a collected table holds per UAV and step: observations, actions, reward, return-to-go, timestep
#: (33 values of 4 B) twice, as rows and as the Arrow table built from them
ROW_BYTES_PER_UAV_STEP = 2 * 33 * 4
_DEFAULT_MAX_STEPS = ArenaConfig().max_steps


def _tier_tuple(value: Any) -> Any:
    return (value,) if isinstance(value, str) else value


@config
class CollectConfig:
    """What to collect (dumped into the manifest; together with the policy files it regenerates the table)."""

    policies: (
        Annotated[str, BeforeValidator(lambda v: str(v) if isinstance(v, os.PathLike) else v)] | None
    ) = None
    """stage-1 run directory (a ``train-sac`` output holding ``best/``); needed by ``expert`` and ``medium``"""
    episodes: PositiveInt = 100
    """seeded episodes per tier"""
    mode: Literal["train", "game"] = "train"
    """``"train"`` (the paper's collection setting) or ``"game"`` (the evaluation game)"""
    seed: NonNegativeInt = 0
    """base seed: episode reset seeds and stochastic policies derive from it"""
    tiers: Annotated[tuple[str, ...], Lax, BeforeValidator(_tier_tuple)] = ("expert",)
    """tiers to collect, each ``TIER`` or ``TIER=POLICY_SPEC``; several give one mixed table"""
    arena: ArenaOverrides = field(default_factory=dict)
    """``ArenaConfig`` overrides on top of the stage-1 run's arena (e.g. ``{"max_steps": 500}``)"""
    evader: str | None = None
    """policy spec flying the evaders (default: the arena's evader behaviour)"""
    evaders: Annotated[tuple[str, ...], Lax] = ()
    """evader behaviours (``ArenaConfig.evader`` names) to collect against, one block of ``episodes`` per
    behaviour in one table, each block on its own episode seeds; empty: the arena's own evader"""
    batch_episodes: PositiveInt = 8
    """episodes flown at once by one batched ``run_episodes`` call"""
    torch_threads: PositiveInt = 1
    """torch intra-op threads while collecting (1 is fastest for these small nets on 2 cores)"""
    stochastic: bool = False
    """SAC tiers sample their actions (noise from the seeded generator) instead of the deterministic tanh(mean)"""

    def _check(self) -> None:
        if not self.tiers:
            raise ValueError("tiers: expected at least one of expert, medium, random")
        names = [parse_tier(t)[0] for t in self.tiers]
        if len(set(names)) != len(names):
            raise ValueError(f"tiers: each tier at most once, got {list(self.tiers)!r}")
        if len(set(self.evaders)) != len(self.evaders):
            raise ValueError(f"evaders: each behaviour at most once, got {list(self.evaders)!r}")
        if self.evaders and self.mode != "game":
            raise ValueError(f"evaders: only the game mode flies evader behaviours, got mode={self.mode!r}")
        if self.evaders and self.evader is not None:
            raise ValueError(
                "evaders: give either evader (one policy spec) or evaders (behaviours), not both"
            )
        self._check_memory()

    def _check_memory(self) -> None:
        """The table is built in memory: refuse one that would not fit, before any episode runs (an estimate:
        the step limit and team are the ``arena`` overrides', else the defaults, 3000 steps and 2 pursuers
        against 2 evaders in train mode, 1 in game mode)."""
        steps = self.arena.get("max_steps", _DEFAULT_MAX_STEPS)
        uavs = self.arena.get("n_pursuers", 2) + self.arena.get("n_evaders", 2 if self.mode == "train" else 1)
        episodes = self.episodes * len(self.tiers) * max(1, len(self.evaders))
        if isinstance(steps, int) and isinstance(uavs, int):  # (bad types are the arena's own error)
            check_planned_bytes(
                "episodes",
                self.episodes,
                episodes * steps * uavs * ROW_BYTES_PER_UAV_STEP,
                f"{episodes} episodes of up to {steps} steps and {uavs} UAVs in one table",
            )

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["tiers"] = list(self.tiers)
        d["evaders"] = list(self.evaders)
        if not self.evaders:  # a table without evader blocks records what it always did
            del d["evaders"]
        return json.loads(json.dumps(d))


def parse_tier(text: str) -> tuple[str, str | None]:
    """``"expert"`` -> ``("expert", None)``; ``"expert=scripted"`` -> ``("expert", "scripted")``."""
    if not isinstance(text, str):
        raise ValueError(f"tiers: expected strings like 'expert' or 'expert=SPEC', got {text!r}")
    tier, sep, spec = text.partition("=")
    tier = tier.strip().lower()
    if tier not in TIERS:
        raise ValueError(f"tiers: unknown tier {tier!r} in {text!r}; expected one of {', '.join(TIERS)}")
    spec = spec.strip()
    if sep and not spec:
        raise ValueError(f"tiers: empty policy spec in {text!r}")
    return tier, (spec or None)
