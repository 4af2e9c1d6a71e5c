"""The whole configuration of a stage-1 run in one frozen dataclass (dumped as ``config.json`` beside it)."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import field
from pathlib import Path
from typing import Annotated, Any, Literal

from mmots._config import Lax, NonNegativeInt, PositiveInt, config, read_config_file
from mmots.envs.config import STAGE1_ARENA, ArenaOverrides


@config
class TrainSACConfig:
    """A stage-1 MAISAC run: arena, SAC hyper-parameters, who learns, budget and run settings."""

    arena: ArenaOverrides = field(default_factory=lambda: dict(STAGE1_ARENA))
    """``ArenaConfig`` fields over :data:`STAGE1_ARENA` (the paper's stage-1 2 v 2 train setting). Training on
    random clutter (``mmots.envs.layouts_clutter.CLUTTER_STAGE1_ARENA``) is row ``clutter-experts`` of
    ``results/stage2_levers/levers.md``: fewer obstacle crashes on the cluttered rows, lower success on Table
    2's cells, so the fixed layout stays the default (``results/clutter/README.md``)"""
    sac: Mapping[str, Any] = field(default_factory=dict)
    """SAC keyword arguments shared by all learners, over ``mmots.marl.DEFAULT_SAC_KWARGS``"""
    agent_sac: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """per-agent SAC overrides ``{agent_id: {...}}``"""
    learners: Annotated[tuple[str, ...], Lax] | None = None
    """agent ids that learn (default: every pursuer)"""
    fixed_policies: Mapping[str, str] = field(default_factory=dict)
    """``{agent_id: "KIND[:PATH]"}`` for agents flown by fixed policies (others: the env's behaviour)"""
    seed: NonNegativeInt = 0
    """run seed: learners, global generators and per-episode reset seeds derive from it"""
    episodes: PositiveInt | None = None
    """budget in finished joint episodes (default 150, the paper's, when ``timesteps`` is unset too)"""
    timesteps: PositiveInt | None = None
    """budget in joint environment steps (the ``full`` profile: 100k, chosen over the paper's 150 episodes
    from ``results/stage2_levers/levers.md``, rows ``sac-150-episodes`` and ``sac-150-experts``)"""
    checkpoint_every: PositiveInt = 5
    """write a whole-team checkpoint every this many episodes (and at the end)"""
    keep_checkpoints: PositiveInt = 2
    """how many complete checkpoints to keep"""
    keep_top: NonNegativeInt = 0
    """also keep the policy sets after the ``keep_top`` highest-return training episodes as
    ``top/epNNNNNN/`` (models only; the candidates when π* is chosen by evaluation, ``TeamData.expert``);
    0: only ``best/`` and ``final/`` (the default; the training itself is the same whatever ``keep_top``:
    row ``expert-top5`` of ``results/stage2_levers/levers.md``)"""
    sharing: Literal["independent", "shared"] = "independent"
    """independent: one SAC per pursuer (MAISAC, the paper's); shared: ONE SAC for every pursuer, each
    pursuer a row of its steps (the parameter-sharing baseline, :mod:`mmots.marl.manager`). Independent is
    the default, chosen from ``results/stage2_levers/levers.md``, rows ``shared-sac-experts`` and
    ``shared-sac-data``. Left out of a pipeline stage's cache key when independent"""
    log_interval: PositiveInt = 1
    """SB3 ``dump_logs`` every this many episodes of a learner"""
    torch_threads: PositiveInt = 1
    """torch intra-op threads (1: the fastest for these small nets, ``results/sizing.md``)"""
    progress_bar: bool = True
    """show a tqdm progress bar"""

    def _check(self) -> None:
        from mmots.envs import ArenaConfig

        # the stage-1 setting is the base: a config names only what it changes
        object.__setattr__(self, "arena", {**STAGE1_ARENA, **dict(self.arena)})
        try:
            ArenaConfig.from_dict(dict(self.arena))
        except ValueError as e:
            raise ValueError(f"arena.{e}") from e
        if self.sac or self.agent_sac:  # SAC's own argument names: needs stable-baselines3
            from mmots.marl.manager import merge_sac_kwargs

            merge_sac_kwargs(self.sac)
            for a, kw in self.agent_sac.items():
                try:
                    merge_sac_kwargs(kw)
                except ValueError as e:
                    raise ValueError(f"agent_sac.{a}.{e}") from e
        if self.sharing == "shared":  # one network for every pursuer: nothing per agent to set
            if self.learners is not None:
                raise ValueError(f"learners: a shared run trains every pursuer, got {self.learners!r}")
            if self.fixed_policies:
                raise ValueError(
                    f"fixed_policies: not supported with sharing='shared', got {dict(self.fixed_policies)!r}"
                )
            if self.agent_sac:
                raise ValueError(
                    f"agent_sac: one shared network has no per-agent settings, got {dict(self.agent_sac)!r}"
                )
        if self.episodes is not None and self.timesteps is not None:
            raise ValueError(
                f"episodes: give episodes or timesteps, not both (episodes={self.episodes}, timesteps={self.timesteps})"
            )
        if self.episodes is None and self.timesteps is None:
            object.__setattr__(self, "episodes", 150)

    def arena_config(self):
        """The validated :class:`mmots.envs.ArenaConfig`."""
        from mmots.envs import ArenaConfig

        return ArenaConfig.from_dict(dict(self.arena))

    def replace(self, **changes: Any) -> TrainSACConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["learners"] = list(self.learners) if self.learners is not None else None
        return json.loads(json.dumps(d, default=_jsonable))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> TrainSACConfig:
        """Build from nested ``{"arena": {...}, "sac": {...}, "seed": ...}`` or flat keys: an ArenaConfig
        field goes to ``arena``, a SAC argument to ``sac``; anything else raises ``ValueError``."""
        from mmots.envs import ArenaConfig
        from mmots.marl.manager import SAC_PARAMS

        if not isinstance(d, Mapping):
            raise ValueError(f"config: expected a mapping, got {type(d).__name__}")
        own = {f.name for f in dataclasses.fields(cls)}
        arena_fields = {f.name for f in dataclasses.fields(ArenaConfig)}
        kwargs: dict[str, Any] = {}
        arena = dict(STAGE1_ARENA)
        arena.update(dict(d.get("arena", {}) or {}))
        sac = dict(d.get("sac", {}) or {})
        for k, v in d.items():
            if k in ("arena", "sac"):
                continue
            if k in own:
                kwargs[k] = v
            elif k in arena_fields:
                arena[k] = v
            elif k in SAC_PARAMS:
                sac[k] = v
            else:
                raise ValueError(
                    f"{k}: unknown config key (value {v!r}); expected a run setting, an ArenaConfig "
                    "field or a SAC argument"
                )
        if "train_freq" in sac and isinstance(sac["train_freq"], list):
            sac["train_freq"] = tuple(sac["train_freq"])
        return cls(arena=arena, sac=sac, **kwargs)

    @classmethod
    def from_file(cls, path: str | Path) -> TrainSACConfig:
        """Read a ``.json``, ``.toml`` or ``.yaml``/``.yml`` file (see :meth:`from_dict`)."""
        return cls.from_dict(read_config_file(path))


def _jsonable(o: Any) -> Any:
    if isinstance(o, tuple):
        return list(o)
    return getattr(o, "__name__", repr(o))
