"""One registry per extension point: policy kinds, evader behaviours, obstacle layouts, pipeline policies and stages.

Each registry maps a name to an entry. An entry may be the object itself or a ``"pkg.module:attr"`` string
(``attr`` may be dotted, ``"pkg.module:Class.method"``) that is imported the first time :meth:`Registry.get`
asks for it, as Gymnasium's ``register(id, entry_point=...)`` does: registering costs no import, so this
module imports nothing of the project and every layer may look names up here.

The built-in entries at the bottom of this module are registered through the same
:meth:`Registry.register` call a third party uses. Adding a behaviour, a layout, a policy kind or an offline
algorithm is one new module plus one registration, from inside the package or from outside it::

    # my_plugin.py
    import numpy as np
    from mmots.policy import Policy
    from mmots.registry import POLICY_KINDS

    class Straight(Policy):
        name = "straight"
        def act(self, obs, infos=None):
            return np.tile(np.float32([1.0, 0.0]), (len(obs), 1))

    POLICY_KINDS.register("straight", Straight)   # now `mmots evaluate --policy straight` flies it

A plugin module is loaded by :func:`load_plugins`: the modules named in the environment variable
``MMOTS_PLUGINS`` (comma-separated) and those of installed packages' entry-point group ``mmots.plugins``.
``mmots`` calls it at start-up, and a registry calls it once more when it misses a name, so worker processes
(which start fresh, with ``MMOTS_PLUGINS`` inherited) find the plugins' names too.

What an entry is, per registry:

:data:`POLICY_KINDS`
    a :class:`mmots.policy.Policy` subclass; :func:`load_policy` builds ``KIND[:PATH]`` with
    ``cls.from_spec(PATH, **kwargs)`` (the default calls ``cls(**kwargs)``; a kind whose ``needs_path`` is
    true, one that loads saved weights, overrides it).
:data:`EVADER_BEHAVIOURS`
    a :class:`~mmots.policy.Policy` subclass built as ``cls(**kwargs)`` by the environment for the
    ``ArenaConfig.evader`` name; every behaviour is also a policy kind of :func:`load_policy`.
:data:`OBSTACLE_LAYOUTS`
    ``fn(config: ArenaConfig, rng: numpy.random.Generator) -> sequence of obstacle dicts`` for the
    ``ArenaConfig.obstacles`` name, called at every reset (a random layout draws from ``rng``, the
    environment's generator); the environment validates what it returns.
:data:`PIPELINE_STAGES`
    a :class:`PipelineStage`: a training stage of ``reproduce`` (``sac``, ``data``, ``dt``, ``bc``).
:data:`PIPELINE_POLICIES`
    a :class:`PipelinePolicy`: a column of Table 2 that ``reproduce`` can evaluate (``dt``, ``bc``, ``sac``,
    ``scripted``): its label, the policy spec it flies and the stage whose artefact that spec reads.
"""

from __future__ import annotations

import importlib
import os
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from operator import methodcaller
from typing import TYPE_CHECKING, Any, Generic, TypeVar, cast

if TYPE_CHECKING:  # pragma: no cover
    from mmots.policy import Policy

T = TypeVar("T")

#: the entry-point group whose modules :func:`load_plugins` imports
PLUGIN_GROUP = "mmots.plugins"
#: the environment variable naming plugin modules (comma-separated) for :func:`load_plugins`
PLUGIN_ENV = "MMOTS_PLUGINS"


def _resolve(target: str) -> Any:
    module, sep, attr = target.partition(":")
    if not sep or not module or not attr:
        raise ValueError(f"entry: expected 'pkg.module:attr', got {target!r}")
    obj: Any = importlib.import_module(module)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


class Registry(Generic[T]):
    """Names of one ``concept`` mapped to entries (objects, or ``"pkg.module:attr"`` strings imported lazily)."""

    def __init__(self, concept: str) -> None:
        self.concept = concept
        self._entries: dict[str, T | str] = {}

    def register(self, name: str, entry: T | str, *, overwrite: bool = False) -> None:
        """Add ``name``; a second registration of a name raises ``ValueError`` unless ``overwrite``."""
        if not isinstance(name, str) or not name or name != name.strip() or ":" in name:
            raise ValueError(
                f"name: expected a non-empty {self.concept} name without ':' or spaces, got {name!r}"
            )
        if isinstance(entry, str) and ":" not in entry:
            raise ValueError(f"entry: expected an object or 'pkg.module:attr' for {name!r}, got {entry!r}")
        if name in self._entries and not overwrite:
            raise ValueError(f"name: {self.concept} {name!r} is already registered (pass overwrite=True)")
        self._entries[name] = entry

    def get(self, name: str) -> T:
        """The entry of ``name`` (importing it on first use); an unknown name raises ``ValueError``."""
        if name not in self:
            raise ValueError(f"unknown {self.concept} {name!r}; known: {', '.join(self.names())}")
        entry = self._entries[name]
        if isinstance(entry, str):
            entry = cast(T, _resolve(entry))
            self._entries[name] = entry
        return entry

    def names(self) -> tuple[str, ...]:
        """Every registered name, in registration order (plugins included)."""
        load_plugins()
        return tuple(self._entries)

    def __contains__(self, name: object) -> bool:
        if not isinstance(name, str):
            return False
        if name not in self._entries:
            load_plugins()  # a fresh worker process: the plugin that registers it may not be loaded yet
        return name in self._entries

    def __repr__(self) -> str:
        return f"Registry({self.concept!r}, names={list(self._entries)})"


# ------------------------------------------------------------------------------------------------ plugins
_loaded: set[str] = set()
_entry_point_modules: list[str] | None = None


def _entry_points() -> list[str]:
    global _entry_point_modules
    if _entry_point_modules is None:
        from importlib import metadata

        _entry_point_modules = [ep.value for ep in metadata.entry_points(group=PLUGIN_GROUP)]
    return _entry_point_modules


def load_plugins() -> None:
    """Import the plugin modules of entry-point group ``mmots.plugins`` and of ``$MMOTS_PLUGINS``, once each.

    A module named in ``MMOTS_PLUGINS`` that cannot be imported raises ``ValueError`` (it was asked for); a
    broken installed entry point only warns, so that one bad package does not stop mmots.
    """
    for value in _entry_points():
        module = value.partition(":")[0].strip()
        if module and module not in _loaded:
            _loaded.add(module)
            try:
                importlib.import_module(module)
            except Exception as exc:  # a third-party package's bug must not break mmots
                warnings.warn(
                    f"mmots plugin {module!r} (entry point {PLUGIN_GROUP}) failed: {exc!r}", stacklevel=2
                )
    for module in (m.strip() for m in os.environ.get(PLUGIN_ENV, "").split(",")):
        if module and module not in _loaded:
            _loaded.add(module)
            try:
                importlib.import_module(module)
            except ImportError as exc:
                _loaded.discard(module)
                raise ValueError(f"{PLUGIN_ENV}: cannot import plugin module {module!r}: {exc}") from exc


# ------------------------------------------------------------------------------------------------ records
#: a pipeline stage function: ``fn(config, work_dir) -> artefact_dir`` (see ``mmots.pipeline.stages``)
StageFn = Callable[..., Any]


@dataclass(frozen=True)
class PipelineStage:
    """A training stage of ``reproduce``, run once per pipeline seed and cached by a hash of its config.

    Its config (the cache key) is ``{"seed", "arena" (if ``arena``), "options", "inputs"}``, where
    ``options`` is ``options(profile)`` and ``inputs`` the keys of the stages named in ``inputs``; ``fn`` gets
    the same config with the inputs' artefact directories and returns its own artefact directory.
    """

    fn: StageFn | str
    """``fn(config, work_dir) -> artefact_dir``, or ``"pkg.module:attr"`` (imported when the stage runs)"""
    inputs: tuple[str, ...] = ()
    """the stages whose artefacts it reads (they run first)"""
    options: Callable[[Any], Mapping[str, Any]] | None = None
    """``options(profile) -> dict`` of the stage's options (``None``: no options)"""
    arena: bool = False
    """whether the profile's shared ``arena`` fields are part of its config"""

    def function(self) -> StageFn:
        """``fn``, imported if it was given as a string."""
        return _resolve(self.fn) if isinstance(self.fn, str) else self.fn


@dataclass(frozen=True)
class PipelinePolicy:
    """A policy that ``reproduce`` evaluates (a column of Table 2)."""

    label: str
    """display name in tables and figures"""
    spec: str
    """the ``KIND[:PATH]`` spec it flies; ``{artefact}`` is replaced by the artefact directory of ``stage``"""
    stage: str | None = None
    """the pipeline stage whose artefact it flies (``None``: it needs no training)"""


# ------------------------------------------------------------------------------------------------ registries
POLICY_KINDS: Registry[type[Policy]] = Registry("policy kind")
EVADER_BEHAVIOURS: Registry[type[Policy]] = Registry("evader behaviour")
OBSTACLE_LAYOUTS: Registry[Callable[..., Any]] = Registry("obstacle layout")
PIPELINE_STAGES: Registry[PipelineStage] = Registry("pipeline stage")
PIPELINE_POLICIES: Registry[PipelinePolicy] = Registry("pipeline policy")


def load_policy(spec: str, **kwargs: Any) -> Policy:
    """Build a policy from ``KIND[:PATH]`` (``kwargs`` go to the kind's ``from_spec``).

    ``KIND`` is a :data:`POLICY_KINDS` or :data:`EVADER_BEHAVIOURS` name. Built in: ``scripted`` (pursuit
    with lidar avoidance), ``random``, ``hover`` (brakes and stays), ``static``/``avoid``/``flee`` (the evader
    behaviours), ``sac:DIR`` (the stage-1 experts in ``DIR``, a ``train-sac`` output or its ``best/``
    folder), ``dt:DIR`` (a saved MAIDT model), ``bc:DIR`` (a saved behaviour-cloning model), ``team:DIR``
    (one model per team size), ``shielded:SPEC`` and ``radar:SPEC`` (a safety layer around another spec)
    and ``default[:SEED]`` (the shipped flight, :mod:`mmots.eval.default_flight`).
    """
    if not isinstance(spec, str):
        raise ValueError(f"policy: expected a 'KIND[:PATH]' string, got {spec!r}")
    kind, _, path = spec.partition(":")
    kind = kind.strip().lower()
    if kind in POLICY_KINDS:
        cls = POLICY_KINDS.get(kind)
    elif kind in EVADER_BEHAVIOURS:
        cls = EVADER_BEHAVIOURS.get(kind)
    else:
        known = ", ".join((*POLICY_KINDS.names(), *EVADER_BEHAVIOURS.names()))
        raise ValueError(f"policy: unknown kind {kind!r} in {spec!r}; known: {known}")
    if cls.needs_path and not path:
        raise ValueError(f"policy: kind {kind!r} needs a path, as in '{kind}:DIR' (got {spec!r})")
    if path and not (cls.needs_path or getattr(cls, "takes_path", False)):
        raise ValueError(f"policy: kind {kind!r} takes no path (got {spec!r})")
    return cls.from_spec(path, **kwargs)


# ------------------------------------------------------------------------------------------------ built-ins
# Registered exactly as a plugin registers its own; the strings are imported on first use.
POLICY_KINDS.register("scripted", "mmots.envs.behaviours:ScriptedPursuer")
POLICY_KINDS.register("random", "mmots.policy:RandomPolicy")
POLICY_KINDS.register("hover", "mmots.policy:HoverPolicy")
POLICY_KINDS.register("sac", "mmots.marl.policy:SACExpertPolicy")
POLICY_KINDS.register("dt", "mmots.dt.policy:DecisionTransformerPolicy")
POLICY_KINDS.register("bc", "mmots.dt.policy:BCPolicy")
POLICY_KINDS.register("team", "mmots.dt.team:TeamPolicy")  # team:DIR, one dt/bc model per team size
POLICY_KINDS.register("shielded", "mmots.safety:Shielded")  # shielded:SPEC, the collision shield around SPEC
POLICY_KINDS.register(
    "radar", "mmots.safety:RadarFiltered"
)  # radar:SPEC, the teammate-aware filter around SPEC
POLICY_KINDS.register(
    "radar-memory", "mmots.safety:RadarMemoryFiltered"
)  # radar-memory:SPEC, the filter that remembers its lidar returns
POLICY_KINDS.register(
    "default", "mmots.eval.default_flight:DefaultFlight"
)  # the shipped flight, default[:SEED]
POLICY_KINDS.register("scripted-detour", "mmots.envs.behaviours:DetourPursuer")  # around clutter

# Registration order is the row order of the tables (the default protocol's ``avoid`` first).
EVADER_BEHAVIOURS.register("avoid", "mmots.envs.behaviours:AvoidBehaviour")
EVADER_BEHAVIOURS.register("flee", "mmots.envs.behaviours:FleeBehaviour")
EVADER_BEHAVIOURS.register("static", "mmots.envs.behaviours:StaticBehaviour")

OBSTACLE_LAYOUTS.register("default", "mmots.envs.layouts:default_layout")
OBSTACLE_LAYOUTS.register("random", "mmots.envs.layouts:random_layout")
OBSTACLE_LAYOUTS.register("empty", "mmots.envs.layouts:empty_layout")
OBSTACLE_LAYOUTS.register("cluttered", "mmots.envs.layouts_clutter:cluttered_layout")
OBSTACLE_LAYOUTS.register("cluttered_random", "mmots.envs.layouts_clutter:cluttered_random_layout")

PIPELINE_STAGES.register(
    "sac", PipelineStage("mmots.pipeline.run:stage_sac", options=methodcaller("options", "sac"), arena=True)
)
PIPELINE_STAGES.register(
    "data",
    PipelineStage(
        "mmots.pipeline.run:stage_data", ("sac",), options=methodcaller("options", "data"), arena=True
    ),
)
PIPELINE_STAGES.register(
    "dt", PipelineStage("mmots.pipeline.run:stage_dt", ("data",), options=methodcaller("options", "dt"))
)
PIPELINE_STAGES.register(
    "bc", PipelineStage("mmots.pipeline.run:stage_bc", ("data",), options=methodcaller("options", "bc"))
)
PIPELINE_STAGES.register(
    "team_data",
    PipelineStage(
        "mmots.pipeline.run:stage_team_data", ("sac",), options=methodcaller("team_options"), arena=True
    ),
)
PIPELINE_STAGES.register(
    "team_dt",
    PipelineStage("mmots.pipeline.run:stage_team_dt", ("team_data",), options=methodcaller("options", "dt")),
)
PIPELINE_STAGES.register(
    "team_bc",
    PipelineStage("mmots.pipeline.run:stage_team_bc", ("team_data",), options=methodcaller("options", "bc")),
)
PIPELINE_STAGES.register(
    "team_bc10",
    PipelineStage(
        "mmots.pipeline.run:stage_team_bc", ("team_data",), options=methodcaller("options", "bc10")
    ),
)

# Registration order is the column order of the tables.
PIPELINE_POLICIES.register("default", PipelinePolicy("default", "radar:team:{artefact}", "team_dt"))
PIPELINE_POLICIES.register("dt-team", PipelinePolicy("MAIDT", "team:{artefact}", "team_dt"))
PIPELINE_POLICIES.register("bc-team", PipelinePolicy("BC", "team:{artefact}", "team_bc"))
PIPELINE_POLICIES.register("bc10-team", PipelinePolicy("10 % BC", "team:{artefact}", "team_bc10"))
PIPELINE_POLICIES.register("dt", PipelinePolicy("MAIDT, paper-literal", "dt:{artefact}", "dt"))
PIPELINE_POLICIES.register("bc", PipelinePolicy("BC, paper-literal", "bc:{artefact}", "bc"))
PIPELINE_POLICIES.register("sac", PipelinePolicy("SAC experts", "sac:{artefact}", "sac"))
PIPELINE_POLICIES.register("scripted", PipelinePolicy("scripted", "scripted"))
PIPELINE_POLICIES.register("scripted-detour", PipelinePolicy("scripted, detours", "scripted-detour"))
# the default MAIDT and the experts behind the collision shield (mmots.safety; the cluttered rows)
PIPELINE_POLICIES.register(
    "dt-team-shielded", PipelinePolicy("MAIDT + shield", "shielded:team:{artefact}", "team_dt")
)
PIPELINE_POLICIES.register(
    "sac-shielded", PipelinePolicy("SAC experts + shield", "shielded:sac:{artefact}", "sac")
)
