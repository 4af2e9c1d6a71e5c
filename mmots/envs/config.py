"""The arena's configuration: one validated, frozen dataclass.

Every field has a default taken from the paper (Table 1) or from ``DESIGN.md``; units are in the field
names or the help text. Bad values raise ``ValueError`` naming the field and the value, at construction,
so nothing fails later deep inside the physics.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from mmots.registry import EVADER_BEHAVIOURS, OBSTACLE_LAYOUTS

MODES = ("train", "game")
STARTS = ("random", "fig6")
RENDER_MODES = (None, "rgb_array")

#: the paper's Fig. 6 start positions (m): pursuers 0..3 and the evader
FIG6_PURSUERS = ((280.0, 80.0), (250.0, 80.0), (190.0, 80.0), (220.0, 84.0))
FIG6_EVADER = (235.0, 160.0)


@dataclass(frozen=True)
class ArenaConfig:
    """Everything that defines a pursuit-evasion arena and its game (lengths in m, times in s, angles in rad)."""

    n_pursuers: int = 2
    """number of pursuing UAVs (``pursuer_0..``)"""
    n_evaders: int = 1
    """number of evading UAVs (``evader_0..``); the paper uses 2 in training and 1 in the game"""
    mode: str = "game"
    """``"train"`` (stage 1: respawn on capture, any collision resets) or ``"game"`` (first capture ends it)"""
    capture_distance: float = 8.0
    """l_max: a pursuer within this centroid distance of its target captures it (m)"""
    safe_distance: float = 6.0
    """l_min: clearance to an obstacle, wall or other UAV below this is a collision (m)"""
    lidar_range: float = 50.0
    """maximum lidar distance (m); beams that hit nothing read this value"""
    max_steps: int = 3000
    """episodes are truncated after this many environment steps"""
    dt: float = 0.5
    """environment step (s)"""
    substeps: int = 6
    """physics substeps per environment step; limits are enforced on every substep"""
    site_width: float = 610.0
    """site extent along x (m); x in [-site_width/2, site_width/2]"""
    site_height: float = 430.0
    """site extent along y (m); y in [-site_height/2, site_height/2]"""
    obstacles: Any = "default"
    """a layout name (``"default"``, ``"random"``, ``"empty"``) or a list of obstacle dicts
    ``{"type": "circle", "center": [x, y], "radius": r}`` / ``{"type": "polygon", "vertices": [[x, y], ...]}``"""
    n_random_obstacles: int = 14
    """number of obstacles in a ``"random"`` layout (drawn from the reset seed)"""
    evader: Any = None
    """evader behaviour: ``"static"``, ``"avoid"``, ``"flee"``, a Policy or a callable; ``None`` means
    ``"static"`` in train mode and ``"avoid"`` in game mode"""
    evader_max_speed: float | None = None
    """speed limit of evaders (m/s); ``None`` means the same as pursuers"""
    start: str = "random"
    """start states when ``reset`` gets none: ``"random"`` clear points or the paper's ``"fig6"`` positions"""
    start_jitter: float = 0.0
    """uniform jitter (m) added to each ``"fig6"`` start coordinate, drawn from the reset seed"""
    respawn_distance: tuple[float, float] = (20.0, 60.0)
    """train mode: a captured evader respawns this far (m) from its pursuer"""
    paired_targets: bool | None = None
    """pursuer i chases evader i (``None``: in train mode when there are as many evaders as pursuers)"""
    uav_radius: float = 0.5
    """collision radius of a UAV body (m)"""
    mass: float = 0.85
    """UAV mass (kg)"""
    inertia: float = 0.001
    """UAV yaw moment of inertia (kg m^2)"""
    max_speed: float = 6.0
    """v_max (m/s); speed is kept in [0, v_max]"""
    max_accel: float = 5.0
    """a_max (m/s^2): action[0] = 1 is full forward acceleration along the heading"""
    max_yaw_rate: float = 1.5
    """omega_max (rad/s)"""
    max_yaw_accel: float = 3.0
    """varsigma_max (rad/s^2): action[1] = 1 is full counter-clockwise angular acceleration"""
    drag_coefficient: float = 0.0139
    """quadratic air drag k (1/m): deceleration k v^2, 0.5 m/s^2 at 6 m/s"""
    render_mode: str | None = None
    """``None`` or ``"rgb_array"`` (uint8 H x W x 3)"""
    render_size: tuple[int, int] = (610, 430)
    """rgb_array frame size in pixels (width, height)"""
    extra: Mapping[str, Any] = field(default_factory=dict)
    """free-form metadata carried along (not used by the physics)"""

    def __post_init__(self) -> None:
        _check_int(self, "n_pursuers", 1)
        _check_int(self, "n_evaders", 1)
        _check_int(self, "max_steps", 1)
        _check_int(self, "substeps", 1)
        _check_int(self, "n_random_obstacles", 0)
        if self.mode not in MODES:
            raise ValueError(f"mode: expected one of {MODES}, got {self.mode!r}")
        if self.start not in STARTS:
            raise ValueError(f"start: expected one of {STARTS}, got {self.start!r}")
        if self.render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode: expected one of {RENDER_MODES}, got {self.render_mode!r}")
        for name in (
            "capture_distance",
            "lidar_range",
            "dt",
            "site_width",
            "site_height",
            "uav_radius",
            "mass",
            "inertia",
            "max_speed",
            "max_accel",
            "max_yaw_rate",
            "max_yaw_accel",
        ):
            _check_float(self, name, positive=True)
        for name in ("safe_distance", "start_jitter", "drag_coefficient"):
            _check_float(self, name, positive=False)
        if self.evader_max_speed is not None:
            _check_float(self, "evader_max_speed", positive=True)
        fastest = max(self.max_speed, self.evader_max_speed or 0.0)
        if fastest * self.dt / self.substeps > self.uav_radius + 1e-9:
            # pymunk has no continuous collision detection: bound the distance moved per substep
            raise ValueError(
                f"substeps: {self.substeps} lets a UAV move {fastest * self.dt / self.substeps:.3g} m per substep, "
                f"more than its radius {self.uav_radius:.3g} m; use more substeps"
            )
        lo_hi = self.respawn_distance
        if (
            not isinstance(lo_hi, Sequence)
            or len(lo_hi) != 2
            or not all(_finite(v) for v in lo_hi)
            or not 0 < lo_hi[0] <= lo_hi[1]
        ):
            raise ValueError(f"respawn_distance: expected (min, max) with 0 < min <= max, got {lo_hi!r}")
        object.__setattr__(self, "respawn_distance", (float(lo_hi[0]), float(lo_hi[1])))
        size = self.render_size
        if (
            not isinstance(size, Sequence)
            or len(size) != 2
            or not all(isinstance(v, int) and v >= 16 for v in size)
        ):
            raise ValueError(f"render_size: expected (width, height) ints >= 16, got {size!r}")
        object.__setattr__(self, "render_size", (int(size[0]), int(size[1])))
        if self.n_pursuers + self.n_evaders > 64:
            raise ValueError(f"n_pursuers: at most 64 UAVs in all, got {self.n_pursuers + self.n_evaders}")
        if self.mode == "game" and self.n_evaders != 1:
            raise ValueError(f"n_evaders: game mode has exactly one evader, got {self.n_evaders}")
        if self.paired_targets and self.n_evaders < self.n_pursuers:
            raise ValueError(
                f"paired_targets: needs n_evaders >= n_pursuers, got {self.n_evaders} < {self.n_pursuers}"
            )
        if self.start == "fig6" and self.n_pursuers > len(FIG6_PURSUERS):
            raise ValueError(
                f"n_pursuers: the fig6 start has {len(FIG6_PURSUERS)} pursuers, got {self.n_pursuers}"
            )
        ev = self.evader
        if ev is not None and not isinstance(ev, str) and not callable(ev):
            raise ValueError(f"evader: expected a behaviour name, a Policy or a callable, got {ev!r}")
        if isinstance(ev, str) and ev not in EVADER_BEHAVIOURS:
            raise ValueError(
                f"evader: unknown behaviour {ev!r}; known: {', '.join(EVADER_BEHAVIOURS.names())}"
            )
        # obstacles are checked (and normalised to a tuple of dicts) by the layouts module
        from mmots.envs.layouts import validate_obstacles

        if not isinstance(self.obstacles, str):
            object.__setattr__(self, "obstacles", validate_obstacles(self.obstacles, self))
        elif self.obstacles not in OBSTACLE_LAYOUTS:
            raise ValueError(
                f"obstacles: unknown layout {self.obstacles!r}; known: "
                f"{', '.join(OBSTACLE_LAYOUTS.names())} (or a list of obstacle dicts)"
            )
        if not isinstance(self.extra, Mapping):
            raise ValueError(f"extra: expected a mapping, got {self.extra!r}")

    # -- derived values -------------------------------------------------------------------------------
    @property
    def half_width(self) -> float:
        return self.site_width / 2.0

    @property
    def half_height(self) -> float:
        return self.site_height / 2.0

    @property
    def paired(self) -> bool:
        """Whether pursuer i chases evader i (else each pursuer chases its nearest evader)."""
        if self.paired_targets is None:
            return self.mode == "train" and self.n_evaders >= self.n_pursuers
        return bool(self.paired_targets)

    @property
    def evader_behaviour(self) -> Any:
        if self.evader is None:
            return "static" if self.mode == "train" else "avoid"
        return self.evader

    @property
    def agents(self) -> list[str]:
        return [f"pursuer_{i}" for i in range(self.n_pursuers)] + [
            f"evader_{i}" for i in range(self.n_evaders)
        ]

    def replace(self, **changes: Any) -> ArenaConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable dict (a callable evader is written as its name)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "evader" and v is not None and not isinstance(v, str):
                v = getattr(v, "name", type(v).__name__)
            elif f.name == "obstacles" and not isinstance(v, str):
                v = [dict(o) for o in v]
            elif isinstance(v, tuple):
                v = list(v)
            elif isinstance(v, Mapping):
                v = dict(v)
            out[f.name] = v
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ArenaConfig:
        """Build from a dict such as :meth:`to_dict` gives; unknown keys raise ``ValueError``."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"{unknown[0]}: unknown ArenaConfig field (value {d[unknown[0]]!r})")
        return cls(**dict(d))


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _check_int(cfg: ArenaConfig, name: str, minimum: int) -> None:
    v = getattr(cfg, name)
    if not isinstance(v, int) or isinstance(v, bool) or v < minimum:
        raise ValueError(f"{name}: expected an integer >= {minimum}, got {v!r}")


def _check_float(cfg: ArenaConfig, name: str, positive: bool) -> None:
    v = getattr(cfg, name)
    if not _finite(v) or (v <= 0 if positive else v < 0):
        raise ValueError(f"{name}: expected a finite number {'> 0' if positive else '>= 0'}, got {v!r}")
    object.__setattr__(cfg, name, float(v))


def make_config(config: ArenaConfig | Mapping[str, Any] | None = None, **kwargs: Any) -> ArenaConfig:
    """An :class:`ArenaConfig` from a config, a dict, or keyword arguments (which override)."""
    if config is None:
        return ArenaConfig(**kwargs)
    if isinstance(config, ArenaConfig):
        return config.replace(**kwargs) if kwargs else config
    if isinstance(config, Mapping):
        return ArenaConfig.from_dict({**config, **kwargs})
    raise ValueError(f"config: expected an ArenaConfig or a dict, got {config!r}")
