"""One registry per extension point: policy kinds, evader behaviours, obstacle layouts, pipeline policies and stages.

Each registry maps a name to an entry. An entry may be the object itself or a ``"pkg.module:attr"`` string
(``attr`` may be dotted, ``"pkg.module:Class.method"``) that is imported the first time :meth:`Registry.get`
asks for it, as Gymnasium's ``register(id, entry_point=...)`` does: registering costs no import, so this
module imports nothing of the project and every layer may look names up here.

This module holds the mechanism only and names no implementation. The built-in names are registered by
the package that implements each, in its ``__init__`` (as Gymnasium's ``envs/__init__.py`` makes its
``register()`` calls while ``registration.py`` holds the mechanism; ``docs/ARCHITECTURE.md`` lists which
package registers what). Those packages are the library's own entries of the entry-point group
``mmots.plugins`` (``setup.cfg``), so they are loaded exactly as a third party's plugin is: on the first
lookup, with no import by the user. Adding a behaviour, a layout, a policy kind or an
offline algorithm is one new module plus one registration, from inside the package or from outside it::

    # my_plugin.py
    import numpy as np
    from mmots.policy import Policy
    from mmots.registry import POLICY_KINDS

    class Straight(Policy):
        name = "straight"
        def act(self, obs, infos=None):
            return np.tile(np.float32([1.0, 0.0]), (len(obs), 1))

    POLICY_KINDS.register("straight", Straight)   # now `mmots evaluate --policy straight` flies it

A plugin module is loaded by :func:`load_plugins`: the modules of installed packages' entry-point group
``mmots.plugins`` (this distribution's own first, so that a plugin's ``overwrite=True`` replaces a built-in
name) and those named in the environment variable ``MMOTS_PLUGINS`` (comma-separated). ``mmots`` calls it at
start-up, and a registry calls it when it misses a name or lists its names, so worker processes (which
start fresh, with ``MMOTS_PLUGINS`` inherited) find the plugins' names too. A source checkout must be
installed (``pip install -e .``, again after the entry points change) for its built-in names to be found.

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
from typing import TYPE_CHECKING, Any, Generic, TypeVar, cast

if TYPE_CHECKING:  # pragma: no cover
    from mmots.policy import Policy

T = TypeVar("T")

#: the entry-point group whose plugins :func:`load_plugins` loads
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

    def register_default(self, name: str, entry: T | str) -> None:
        """Add a built-in ``name`` unless it is registered already (a plugin's ``overwrite=True`` keeps its
        own entry); so a package's registration function may run more than once."""
        if name not in self._entries:
            self.register(name, entry)

    def get(self, name: str) -> T:
        """The entry of ``name`` (importing it on first use); an unknown name raises ``ValueError``."""
        if name not in self:
            hint = (
                "" if _entry_points() else f" (no {PLUGIN_GROUP} entry points: reinstall, pip install -e .)"
            )
            raise ValueError(f"unknown {self.concept} {name!r}; known: {', '.join(self.names())}{hint}")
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

        own = __name__.partition(".")[0]  # this library's own plugins (its built-in names) load first
        values = [ep.value for ep in metadata.entry_points(group=PLUGIN_GROUP)]
        _entry_point_modules = sorted(values, key=lambda v: v.partition(":")[0].split(".")[0] != own)
    return _entry_point_modules


def _load_entry_point(value: str) -> None:
    """``pkg.module`` is imported (its import registers); ``pkg.module:fn`` is imported and ``fn()`` called."""
    if ":" in value:
        _resolve(value)()
    else:
        importlib.import_module(value)


def load_plugins() -> None:
    """Load the plugins of entry-point group ``mmots.plugins`` and the modules of ``$MMOTS_PLUGINS``, once each.

    An entry point's value is a module (imported) or ``module:function`` (imported and called with no
    arguments, as Gymnasium's plugin entry points are). A module named in ``MMOTS_PLUGINS`` that cannot be
    imported raises ``ValueError`` (it was asked for); a broken installed entry point only warns, so that one
    bad package does not stop mmots.
    """
    for value in (v.strip() for v in _entry_points()):
        if value and value not in _loaded:
            _loaded.add(value)
            try:
                _load_entry_point(value)
            except Exception as exc:  # a third-party package's bug must not break mmots
                warnings.warn(
                    f"mmots plugin {value!r} (entry point {PLUGIN_GROUP}) failed: {exc!r}", stacklevel=2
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
#: a pipeline stage function: ``fn(config, work_dir) -> artefact_dir`` (a stage of the pipeline)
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
    versus_paper: bool = False
    """whether Table 2 sets this column against the paper's MAIDT numbers (its ``MAIDT − paper`` column: the
    first such policy in registration order that the table holds)"""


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
    and ``default[:SEED]`` (the shipped flight).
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
