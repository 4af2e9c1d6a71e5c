"""Safety layers that wrap any :class:`~mmots.policy.Policy`.

- :mod:`mmots.safety.shield` — :class:`Shielded`, a decentralised collision shield (each UAV from its own
  lidar, speed and heading), with its parameters in :class:`ShieldConfig`.

``load_policy("shielded:dt:DIR")`` (or ``mmots evaluate --shield``) flies a policy behind the shield.
"""

from mmots.safety.shield import ShieldConfig, Shielded

__all__ = ["ShieldConfig", "Shielded"]
