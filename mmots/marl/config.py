"""The whole configuration of a stage-1 run in one frozen dataclass (dumped as ``config.json`` beside it)."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mmots.marl.manager import SAC_PARAMS, merge_sac_kwargs

#: the paper's stage-1 setting: train mode, 2 pursuers each chasing its own static evader
STAGE1_ARENA: dict[str, Any] = {"mode": "train", "n_pursuers": 2, "n_evaders": 2, "evader": "static"}


@dataclass(frozen=True)
class TrainSACConfig:
    """A stage-1 MAISAC run: arena, SAC hyper-parameters, who learns, budget and run settings."""

    arena: Mapping[str, Any] = field(default_factory=lambda: dict(STAGE1_ARENA))
    """``ArenaConfig`` fields over :data:`STAGE1_ARENA` (the paper's stage-1 2 v 2 train setting)"""
    sac: Mapping[str, Any] = field(default_factory=dict)
    """SAC keyword arguments shared by all learners, over ``mmots.marl.DEFAULT_SAC_KWARGS``"""
    agent_sac: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """per-agent SAC overrides ``{agent_id: {...}}``"""
    learners: tuple[str, ...] | None = None
    """agent ids that learn (default: every pursuer)"""
    fixed_policies: Mapping[str, str] = field(default_factory=dict)
    """``{agent_id: "KIND[:PATH]"}`` for agents flown by fixed policies (others: the env's behaviour)"""
    seed: int = 0
    """run seed: learners, global generators and per-episode reset seeds derive from it"""
    episodes: int | None = None
    """budget in finished joint episodes (default 150, the paper's, when ``timesteps`` is unset too)"""
    timesteps: int | None = None
    """budget in joint environment steps"""
    checkpoint_every: int = 5
    """write a whole-team checkpoint every this many episodes (and at the end)"""
    keep_checkpoints: int = 2
    """how many complete checkpoints to keep"""
    log_interval: int = 1
    """SB3 ``dump_logs`` every this many episodes of a learner"""
    torch_threads: int = 1
    """torch intra-op threads (1 measured fastest for these small nets on 2 shared cores)"""
    progress_bar: bool = True
    """show a tqdm progress bar"""

    def __post_init__(self) -> None:
        from mmots.envs import ArenaConfig

        if not isinstance(self.arena, Mapping):
            raise ValueError(f"arena: expected a mapping of ArenaConfig fields, got {self.arena!r}")
        # the stage-1 setting is the base: a config names only what it changes
        object.__setattr__(self, "arena", {**STAGE1_ARENA, **dict(self.arena)})
        try:
            ArenaConfig.from_dict(dict(self.arena))
        except ValueError as e:
            raise ValueError(f"arena.{e}") from e
        merge_sac_kwargs(self.sac)
        if not isinstance(self.agent_sac, Mapping):
            raise ValueError(f"agent_sac: expected a mapping {{agent_id: {{...}}}}, got {self.agent_sac!r}")
        for a, kw in self.agent_sac.items():
            try:
                merge_sac_kwargs(kw)
            except ValueError as e:
                raise ValueError(f"agent_sac.{a}.{e}") from e
        if self.learners is not None:
            if isinstance(self.learners, str) or not all(isinstance(a, str) for a in self.learners):
                raise ValueError(f"learners: expected a list of agent ids, got {self.learners!r}")
            object.__setattr__(self, "learners", tuple(self.learners))
        if not isinstance(self.fixed_policies, Mapping) or not all(
            isinstance(v, str) for v in self.fixed_policies.values()
        ):
            raise ValueError(
                f"fixed_policies: expected {{agent_id: 'KIND[:PATH]'}}, got {self.fixed_policies!r}"
            )
        for name in ("seed",):
            _int(self, name, 0)
        for name in ("checkpoint_every", "keep_checkpoints", "log_interval", "torch_threads"):
            _int(self, name, 1)
        for name in ("episodes", "timesteps"):
            if getattr(self, name) is not None:
                _int(self, name, 1)
        if self.episodes is not None and self.timesteps is not None:
            raise ValueError(
                f"episodes: give episodes or timesteps, not both (episodes={self.episodes}, timesteps={self.timesteps})"
            )
        if self.episodes is None and self.timesteps is None:
            object.__setattr__(self, "episodes", 150)
        if not isinstance(self.progress_bar, bool):
            raise ValueError(f"progress_bar: expected true or false, got {self.progress_bar!r}")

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
        """Read a ``.json`` or ``.yaml``/``.yml`` file (see :meth:`from_dict`)."""
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"config: no such file {str(path)!r}")
        text = path.read_text()
        if path.suffix.lower() in (".yaml", ".yml"):
            try:
                import yaml
            except ImportError as e:  # pragma: no cover - PyYAML ships with most environments
                raise ValueError(
                    "config: reading YAML needs PyYAML (pip install pyyaml); use JSON instead"
                ) from e
            data = yaml.safe_load(text) or {}
        elif path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            raise ValueError(f"config: expected a .json, .yaml or .yml file, got {str(path)!r}")
        return cls.from_dict(data)


def _int(cfg: TrainSACConfig, name: str, minimum: int) -> None:
    v = getattr(cfg, name)
    if not isinstance(v, int) or isinstance(v, bool) or v < minimum:
        raise ValueError(f"{name}: expected an integer >= {minimum}, got {v!r}")


def _jsonable(o: Any) -> Any:
    if isinstance(o, tuple):
        return list(o)
    return getattr(o, "__name__", repr(o))
