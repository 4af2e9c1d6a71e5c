"""The physics backends of the arena: which class flies a batch of episodes.

A backend is named by a spec string: ``"pymunk"`` (the default: the 2-D arena,
:class:`~mmots.envs.batched.BatchedArena`) or ``"mujoco"`` (6-DoF quadrotors in a 3-D extrusion of the same
arena, :class:`mmots.envs.mujoco.MujocoArena`; the ``mujoco`` extra), optionally followed by ``:`` and
comma-separated ``FIELD=VALUE`` settings of :class:`mmots.envs.mujoco.MujocoConfig`
(``"mujoco:wind_speed=3,wind_gust=1"``; values are JSON, or a bare word for a string field). Both backends
share the rules of the game (rewards, captures, collisions, starts, evaders, observations): the 3-D one only
replaces the physics step and the lidar, so every policy flies either unchanged.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

BACKENDS = ("pymunk", "mujoco")
DEFAULT_BACKEND = "pymunk"


def parse_backend(spec: str | None) -> tuple[str, dict[str, Any]]:
    """``(name, settings)`` of a backend spec (``None`` or ``""``: the default); ``ValueError`` naming the spec
    for an unknown backend or a malformed setting (the settings' values are checked by the backend)."""
    if spec is None or spec == "":
        return DEFAULT_BACKEND, {}
    if not isinstance(spec, str):
        raise ValueError(f"backend: expected a string such as 'mujoco', got {spec!r}")
    name, _, rest = spec.partition(":")
    if name not in BACKENDS:
        raise ValueError(f"backend: unknown backend {name!r}; known: {', '.join(BACKENDS)}")
    settings: dict[str, Any] = {}
    for pair in filter(None, (p.strip() for p in rest.split(","))):
        key, eq, raw = pair.partition("=")
        if not eq or not key:
            raise ValueError(f"backend: expected FIELD=VALUE in {spec!r}, got {pair!r}")
        try:
            settings[key.strip()] = json.loads(raw)
        except json.JSONDecodeError:
            settings[key.strip()] = raw.strip()
    if settings and name == DEFAULT_BACKEND:
        raise ValueError(f"backend: {name!r} takes no settings, got {spec!r}")
    return name, settings


def check_backend(spec: str | None) -> str:
    """``spec`` once it names a known backend with valid settings and the backend's package is installed;
    else a one-line ``ValueError`` (checked before any episode runs)."""
    name, settings = parse_backend(spec)
    if name == "mujoco":
        from mmots.envs.mujoco import MujocoConfig, require_mujoco

        MujocoConfig.from_settings(settings)
        require_mujoco()
    return spec or DEFAULT_BACKEND


def make_arena(config: Any, n_episodes: int, backend: str | None = None) -> Any:
    """The batched arena of ``backend`` (a spec, see the module docstring) for ``n_episodes`` episodes of the
    ``ArenaConfig`` (or dict) ``config``."""
    name, settings = parse_backend(backend)
    if name == "mujoco":
        from mmots.envs.mujoco import MujocoArena, MujocoConfig

        return MujocoArena(config, n_episodes, MujocoConfig.from_settings(settings))
    from mmots.envs.batched import BatchedArena

    return BatchedArena(config, n_episodes)


def backend_settings(spec: str | None) -> Mapping[str, Any]:
    """The settings of a backend spec as a dict (``{}`` for the default), e.g. for a results file."""
    return parse_backend(spec)[1]
