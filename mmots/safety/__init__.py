"""Safety layers that wrap any :class:`~mmots.policy.Policy`.

- :mod:`mmots.safety.shield` — :class:`Shielded`, a decentralised collision shield (each UAV from its own
  lidar, speed and heading), with its parameters in :class:`ShieldConfig`.
- :mod:`mmots.safety.radar` — :class:`RadarFiltered`, a teammate-aware safety filter (teammates' states by
  radar, obstacles by lidar; a discrete-time barrier per pair), with its parameters in
  :class:`RadarFilterConfig`.

``load_policy("shielded:dt:DIR")`` (or ``mmots evaluate --shield``) flies a policy behind the shield,
``load_policy("radar:dt:DIR")`` behind the radar filter, ``load_policy("radar-memory:dt:DIR")`` behind the radar
filter that remembers its lidar returns (:class:`RadarMemoryFiltered`).
"""

from mmots.safety.radar import RadarFilterConfig, RadarFiltered, RadarMemoryFiltered
from mmots.safety.shield import ShieldConfig, Shielded

__all__ = ["RadarFilterConfig", "RadarFiltered", "RadarMemoryFiltered", "ShieldConfig", "Shielded"]
