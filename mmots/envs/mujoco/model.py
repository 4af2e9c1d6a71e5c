"""MJCF of the 3-D backend: the quadrotor bodies (one dynamics model) and the extruded scene (lidar models).

The dynamics model holds every UAV of every episode of a batch as a free body (its rotors' wrench is applied
by the controller, :func:`dynamics_xml`); it has no geoms, because the bodies never touch anything (contacts are off; the game's
collision rule is judged on the exact clearances) and the episodes must not see each other. Each episode's
lidar is cast in a scene model of its own obstacle layout (the 2-D shapes extruded to a height, the walls,
the ground), in which the episode's UAVs are mocap spheres placed where the dynamics put them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from mmots.envs.mujoco.config import GRAVITY, Quadrotor

#: half-thickness (m) of the boxes that extrude a polygon's edges (their outer faces are the edges)
EDGE_HALF_THICKNESS = 0.05
_WALL_HALF_THICKNESS = 10.0
#: where a UAV that left the game is put in its episode's lidar scene (out of every beam's reach)
PARKED_Z = -1.0e4


def dynamics_xml(n_bodies: int, quad: Quadrotor, timestep_s: float, altitude_m: float) -> str:
    """MJCF of ``n_bodies`` quadrotors (body ``b + 1``, free joint ``b``). The four rotor thrusts act through
    the body's ``xfrc_applied`` as the wrench they exert about the centre of mass (their sum along body z,
    the arms' moments, the rotors' drag torques), which is exactly what four site actuators would apply; site
    actuators would cost MuJoCo a Jacobian over every degree of freedom of the batch each."""
    ix, iy, iz = quad.inertia_kg_m2
    bodies = [
        f'<body name="uav{b}" pos="0 0 {altitude_m:.6g}"><freejoint/>'
        f'<inertial pos="0 0 0" mass="{quad.mass_kg:.9g}" diaginertia="{ix:.9g} {iy:.9g} {iz:.9g}"/></body>'
        for b in range(n_bodies)
    ]
    return (
        '<mujoco model="mmots-quadrotors">'
        f'<option timestep="{timestep_s:.9g}" gravity="0 0 {-GRAVITY:.9g}" density="0" viscosity="0">'
        '<flag contact="disable"/></option>'
        f"<worldbody>{''.join(bodies)}</worldbody></mujoco>"
    )


def scene_xml(
    obstacles: Sequence[Mapping[str, Any]],
    half_width: float,
    half_height: float,
    height_m: float,
    n_uavs: int,
    uav_radius: float,
) -> str:
    """MJCF of one obstacle layout extruded to ``height_m`` with the site walls and the ground, and ``n_uavs``
    mocap spheres of ``uav_radius`` (bodies ``uav0..``) for the UAVs of one episode."""
    hz = height_m / 2.0
    geoms = [f'<geom type="plane" size="{half_width + 50:.6g} {half_height + 50:.6g} 1"/>']
    for o in obstacles:
        if o["type"] == "circle":
            cx, cy = o["center"]
            geoms.append(
                f'<geom type="cylinder" pos="{cx:.17g} {cy:.17g} {hz:.9g}" size="{o["radius"]:.17g} {hz:.9g}"/>'
            )
        else:
            geoms.extend(_polygon_geoms([tuple(v) for v in o["vertices"]], hz))
    t, w, h = _WALL_HALF_THICKNESS, half_width, half_height
    for cx, cy, sx, sy in (
        (0.0, -h - t, w + 2 * t, t),
        (0.0, h + t, w + 2 * t, t),
        (-w - t, 0.0, t, h),
        (w + t, 0.0, t, h),
    ):
        geoms.append(
            f'<geom type="box" pos="{cx:.17g} {cy:.17g} {hz:.9g}" size="{sx:.17g} {sy:.17g} {hz:.9g}"/>'
        )
    uavs = "".join(
        f'<body name="uav{i}" mocap="true" pos="0 0 {PARKED_Z - 10 * i:.9g}">'
        f'<geom type="sphere" size="{uav_radius:.9g}" contype="0" conaffinity="0"/></body>'
        for i in range(n_uavs)
    )
    return (
        '<mujoco model="mmots-arena"><option><flag contact="disable"/></option>'
        f"<worldbody>{''.join(geoms)}{uavs}</worldbody></mujoco>"
    )


def _polygon_geoms(vertices: list[tuple[float, float]], hz: float) -> list[str]:
    """One box per edge of a (possibly non-convex) polygon, inside it, with its outer face on the edge, so a
    beam from outside hits the polygon where the 2-D segment lidar does."""
    area2 = sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(vertices, vertices[1:] + vertices[:1]))
    sign = 1.0 if area2 > 0 else -1.0  # counter-clockwise: the interior is left of each edge
    out = []
    for (x0, y0), (x1, y1) in zip(vertices, vertices[1:] + vertices[:1]):
        dx, dy = x1 - x0, y1 - y0
        length = math.hypot(dx, dy)
        if length == 0.0:
            continue
        nx, ny = sign * -dy / length, sign * dx / length  # unit normal into the polygon
        cx = (x0 + x1) / 2.0 + nx * EDGE_HALF_THICKNESS
        cy = (y0 + y1) / 2.0 + ny * EDGE_HALF_THICKNESS
        angle = math.atan2(dy, dx)
        out.append(
            f'<geom type="box" pos="{cx:.17g} {cy:.17g} {hz:.9g}" '
            f'size="{length / 2.0:.17g} {EDGE_HALF_THICKNESS:.9g} {hz:.9g}" '
            f'quat="{math.cos(angle / 2):.17g} 0 0 {math.sin(angle / 2):.17g}"/>'
        )
    return out
