"""The 3-D backend: the same arena flown by 6-DoF quadrotors in MuJoCo (the ``mujoco`` extra).

``pip install 'mmots[mujoco]'``, then ``mmots evaluate --policy SPEC --backend mujoco`` (or
``run_episodes(..., backend="mujoco")``, :func:`mmots.envs.backends.make_arena`). What it is:

- **Arena.** The 2-D site, walls and obstacle layout (any ``ArenaConfig.obstacles``) extruded from the
  ground to ``MujocoConfig.obstacle_height_m``: circles become vertical cylinders, polygons vertical prisms
  (one thin box per edge whose outer face is the edge), walls boxes outside the site.
- **UAVs.** Every pursuer and evader is a rigid body with a free joint (6 DoF) under gravity, with the mass,
  inertia, rotor thrust, rotor torque, rotor lag and rotor drag of a real small quadrotor
  (:data:`~mmots.envs.mujoco.config.QUADROTOR`, the AscTec Hummingbird as identified for RotorS), quadratic
  airframe drag and an optional seeded wind (``wind_speed``, ``wind_gust``) acting through the drag on the
  air-relative velocity. MuJoCo's contacts are off: the game's collision rule (clearance below
  ``safe_distance``) ends a UAV's game long before two bodies could touch, and the 3-D backend refuses a
  ``safe_distance`` for which that is not so.
- **Control.** The action ``[a, s]`` (fractions of a_max and varsigma_max, the 2-D contract) drives the
  2-D arena's own unicycle model (:func:`mmots.envs.lidar.kinematics`: speed, yaw rate and heading limits,
  drag), which becomes the setpoint of a cascaded controller as PX4 has it: position and velocity loops
  (horizontal, with acceleration feed-forward) and an altitude and climb-rate loop hold the UAV on that
  motion at ``altitude_m``; the resulting thrust vector and the setpoint's heading give an attitude
  setpoint, an attitude loop gives body rates, a rate loop torques, and a mixer the four rotor thrusts,
  clipped to what the rotors can give. The controller runs at every MuJoCo step.
- **Lidar.** The 24 beams are cast with ``mujoco.mj_multiRay`` from the body's centre against the extruded
  obstacles, the walls, the ground and the other UAVs (a sphere of ``uav_radius`` each), in the horizontal
  plane turned with the body's yaw (``lidar_mount="level"``) or fixed to the airframe (``"body"``).
- **Everything else is the 2-D arena's.** :class:`MujocoArena` is a :class:`~mmots.envs.batched.BatchedArena`
  whose physics step and lidar are replaced: starts, obstacle layouts, evader behaviours, targets,
  captures, collisions (the exact horizontal clearance of the body's centre to the extruded shapes and to
  the other UAVs), rewards, observations (28 values: the 2-D layout, heading = the body's yaw), infos and
  episode ends are the same code. ``speed`` is the horizontal ground speed, ``yaw_rate`` the world-frame
  yaw rate.

Nothing here imports ``mujoco`` until an arena is built; without the extra, :func:`require_mujoco` says
how to install it in one line.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from mmots.envs.mujoco.config import INSTALL_HINT, QUADROTOR, MujocoConfig, Quadrotor, require_mujoco

if TYPE_CHECKING:  # pragma: no cover
    from mmots.envs.mujoco.arena import MujocoArena


def __getattr__(name: str) -> Any:
    if name == "MujocoArena":
        from mmots.envs.mujoco.arena import MujocoArena

        return MujocoArena
    raise AttributeError(name)


__all__ = ["INSTALL_HINT", "QUADROTOR", "MujocoArena", "MujocoConfig", "Quadrotor", "require_mujoco"]
