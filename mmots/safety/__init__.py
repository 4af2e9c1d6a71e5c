"""Safety layers that wrap any :class:`~mmots.policy.Policy`.

- :mod:`mmots.safety.shield` — :class:`Shielded`, a decentralised collision shield (each UAV from its own
  lidar, speed and heading), with its parameters in :class:`ShieldConfig`.
- :mod:`mmots.safety.radar` — :class:`RadarFiltered`, a teammate-aware safety filter (teammates' states by
  radar, obstacles by lidar; a discrete-time barrier per pair), with its parameters in
  :class:`RadarFilterConfig`.

``load_policy("shielded:dt:DIR")`` (or ``mmots evaluate --shield``) flies a policy behind the shield,
``load_policy("radar:dt:DIR")`` behind the radar filter, ``load_policy("radar-memory:dt:DIR")`` behind the radar
filter that remembers its lidar returns (:class:`RadarMemoryFiltered`), ``load_policy("radar-corners:dt:DIR")``
with memory and corner guards (:class:`RadarCornersFiltered`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mmots._lazy import lazy_exports

if TYPE_CHECKING:  # pragma: no cover
    from mmots.safety.radar import (
        RadarCornersFiltered,
        RadarFilterConfig,
        RadarFiltered,
        RadarMemoryFiltered,
    )
    from mmots.safety.shield import ShieldConfig, Shielded

#: imported on first use: the layers import the arena's lidar (numba), which registering names should not pay
_EXPORTS = {
    "RadarFilterConfig": "mmots.safety.radar",
    "RadarFiltered": "mmots.safety.radar",
    "RadarMemoryFiltered": "mmots.safety.radar",
    "RadarCornersFiltered": "mmots.safety.radar",
    "ShieldConfig": "mmots.safety.shield",
    "Shielded": "mmots.safety.shield",
}
__getattr__ = lazy_exports(__name__, _EXPORTS)

__all__ = [
    "RadarFilterConfig",
    "RadarFiltered",
    "RadarMemoryFiltered",
    "RadarCornersFiltered",
    "ShieldConfig",
    "Shielded",
    "register_builtins",
]


def register_builtins() -> None:
    """Register this package's policy kinds ``shielded:SPEC`` (the collision shield around SPEC),
    ``radar:SPEC`` (the teammate-aware filter around SPEC), ``radar-memory:SPEC`` (the filter that remembers
    its lidar returns) and ``radar-corners:SPEC`` (with memory, guarding the corners between its beams); strings, imported on first use; called by :func:`mmots.registry.load_plugins`."""
    from mmots.registry import POLICY_KINDS

    POLICY_KINDS.register_default("shielded", "mmots.safety.shield:Shielded")
    POLICY_KINDS.register_default("radar", "mmots.safety.radar:RadarFiltered")
    POLICY_KINDS.register_default("radar-memory", "mmots.safety.radar:RadarMemoryFiltered")
    POLICY_KINDS.register_default("radar-corners", "mmots.safety.radar:RadarCornersFiltered")
