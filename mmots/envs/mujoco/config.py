"""Settings of the 3-D backend and the physical constants of its quadrotor.

:data:`QUADROTOR` is the AscTec Hummingbird as identified for the RotorS Gazebo simulator (F. Furrer,
M. Burri, M. Achtelik, R. Siegwart, "RotorS — A Modular Gazebo MAV Simulator Framework", in *Robot Operating
System (ROS): The Complete Reference*, vol. 1, Springer, 2016; the values of its
``rotors_description/urdf/hummingbird.xacro``): a 0.68 kg airframe with four 0.009 kg rotors in "+"
configuration on 0.17 m arms. The rotors' first-order lag, thrust and moment constants, speed limit and rotor
drag are RotorS's; the airframe's quadratic drag is the 2-D arena's (``ArenaConfig.drag_coefficient``, as a
deceleration), so the two backends brake alike in still air.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Annotated, Any, Literal

from pydantic import Field

from mmots._config import NonNegativeFloat, PositiveFloat, config


@dataclass(frozen=True)
class Quadrotor:
    """Physical constants of one quadrotor (SI units; see the module docstring for the source)."""

    mass_kg: float = 0.68 + 4 * 0.009
    """airframe and rotors"""
    inertia_kg_m2: tuple[float, float, float] = (0.007, 0.007, 0.012)
    """principal moments about the body x (forward), y (left), z (up) axes"""
    arm_m: float = 0.17
    """rotor axis to centre of mass; rotors 0..3 at body +x, +y, -x, -y"""
    motor_constant: float = 8.54858e-06
    """rotor thrust / rotor speed^2 (N s^2 / rad^2)"""
    moment_constant: float = 0.016
    """rotor drag torque / rotor thrust (m); rotors 0 and 2 turn counter-clockwise seen from above"""
    max_rotor_speed: float = 838.0
    """rad/s (6.0 N of thrust per rotor, 3.4 times the weight in all)"""
    time_constant_up_s: float = 0.0125
    """first-order lag of a rotor speeding up"""
    time_constant_down_s: float = 0.025
    """first-order lag of a rotor slowing down"""
    rotor_drag_coefficient: float = 8.06428e-05
    """rotor drag: force = -coefficient * rotor speed * air velocity in the rotor plane (N s / (rad m))"""

    @property
    def max_thrust_n(self) -> float:
        """The most thrust one rotor gives (N)."""
        return self.motor_constant * self.max_rotor_speed**2

    @property
    def hover_rotor_speed(self) -> float:
        """Rotor speed (rad/s) at which the four rotors hold the weight."""
        return math.sqrt(self.mass_kg * GRAVITY / (4.0 * self.motor_constant))


INSTALL_HINT = "pip install 'mmots[mujoco]'"


def require_mujoco() -> Any:
    """The ``mujoco`` module, or a one-line ``ValueError`` saying how to install the extra."""
    try:
        import mujoco
    except ImportError as e:
        raise ValueError(
            f"backend: 'mujoco' needs the mujoco package, which is not installed ({e.msg}); {INSTALL_HINT}"
        ) from None
    return mujoco


GRAVITY = 9.81
QUADROTOR = Quadrotor()


@config
class MujocoConfig:
    """The 3-D arena around the 2-D one (lengths in m, times in s): altitude, extrusion, wind, controller."""

    altitude_m: PositiveFloat = 10.0
    """the fixed altitude every UAV holds (the paper's UAVs fly at one fixed altitude; it gives none)"""
    obstacle_height_m: PositiveFloat = 30.0
    """obstacles and walls are the 2-D shapes extruded from the ground to this height"""
    timestep_s: PositiveFloat = 0.005
    """MuJoCo's integration step, which is also the controller's period (200 Hz)"""
    wind_speed: NonNegativeFloat = 0.0
    """mean horizontal wind (m/s) blowing from a direction drawn per episode from its seed; 0: no mean wind"""
    wind_gust: NonNegativeFloat = 0.0
    """standard deviation (m/s) of the gusts about the mean, per horizontal axis (an Ornstein-Uhlenbeck
    process per episode, drawn from its seed); 0: no gusts"""
    wind_tau_s: PositiveFloat = 2.0
    """correlation time of the gusts"""
    tracking: Literal["trajectory", "velocity"] = "trajectory"
    """what the cascaded controller tracks of the 2-D motion the action commands: ``"trajectory"`` (position,
    velocity and acceleration feed-forward, as PX4's offboard trajectory setpoints) or ``"velocity"``
    (velocity and acceleration only: no position loop, so a lag or a gust is never made up)"""
    lidar_mount: Literal["level", "body"] = "level"
    """``"level"``: the scan plane is horizontal at the UAV's height, turned with its yaw (a stabilised
    scanner); ``"body"``: fixed to the airframe, so the beams tilt with roll and pitch and may hit the
    ground or pass over an obstacle"""
    kp_position: NonNegativeFloat = 1.5
    """horizontal position gain (1/s) (``tracking="trajectory"``)"""
    kp_velocity: PositiveFloat = 3.0
    """horizontal velocity gain (1/s)"""
    ki_velocity: NonNegativeFloat = 1.0
    """horizontal velocity integral gain (1/s^2): holds a UAV against steady wind"""
    kp_altitude: PositiveFloat = 2.0
    """altitude gain (1/s)"""
    kp_climb: PositiveFloat = 5.0
    """climb-rate gain (1/s)"""
    ki_climb: NonNegativeFloat = 2.0
    """climb-rate integral gain (1/s^2)"""
    kp_attitude: PositiveFloat = 15.0
    """attitude gain (1/s): body-rate setpoint per radian of attitude error"""
    kp_rate: PositiveFloat = 40.0
    """body-rate gain (1/s): angular acceleration per rad/s of rate error"""
    max_tilt_rad: Annotated[float, Field(gt=0.0, lt=1.4)] = 0.7
    """the controller never asks for more tilt than this (rad)"""

    def _check(self) -> None:
        if self.wind_speed + 3.0 * self.wind_gust > 15.0:
            raise ValueError(
                f"wind_speed: {self.wind_speed:g} m/s with gusts of {self.wind_gust:g} m/s exceeds the 15 m/s "
                "this quadrotor can hold against (mean + 3 gust deviations)"
            )

    @classmethod
    def from_settings(cls, settings: Mapping[str, Any]) -> MujocoConfig:
        """Build from a backend spec's settings (ints are accepted for float fields)."""
        kw: dict[str, Any] = {
            k: float(v) if isinstance(v, int) and not isinstance(v, bool) else v for k, v in settings.items()
        }
        return cls(**kw)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)
