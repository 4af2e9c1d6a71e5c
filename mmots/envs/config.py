"""The arena's configuration: one validated, frozen dataclass.

Every field has a default taken from the paper (Table 1) or from the design notes; units are in the field
names or the help text. Types and ranges are declared in the annotations and checked by pydantic at
construction (:mod:`mmots._config`); ``_check`` adds the physics that no library knows (a UAV may not
move more than its radius per substep, a paired target needs as many evaders as pursuers, ...). Bad values
raise ``ValueError`` naming the field and the value, so nothing fails later deep inside the physics.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import typing
from collections.abc import Callable, Mapping
from dataclasses import field
from types import MappingProxyType
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, Field, TypeAdapter, ValidationError

from mmots._config import (
    CONFIG,
    Lax,
    NonNegativeFloat,
    NonNegativeInt,
    PositiveFloat,
    PositiveInt,
    config,
    describe,
)
from mmots.registry import EVADER_BEHAVIOURS, OBSTACLE_LAYOUTS

MODES = ("train", "game")
#: the start-state schemes: the paper's Fig. 6 positions (with jitter) or random clear points
Start = Literal["fig6", "random"]
STARTS: tuple[str, ...] = typing.get_args(Start)
#: the evader behaviour of a game (and of the default protocol, Table 2's rows) when none is named
DEFAULT_EVADER = "avoid"
#: the evader behaviour of the training mode when none is named (stage 1's static targets)
TRAIN_EVADER = "static"
RENDER_MODES = (None, "rgb_array")

#: the paper's Fig. 6 start positions (m): pursuers 0..3 and the evader
FIG6_PURSUERS = ((280.0, 80.0), (250.0, 80.0), (190.0, 80.0), (220.0, 84.0))
FIG6_EVADER = (235.0, 160.0)

#: the paper's stage-1 arena (``ArenaConfig`` fields over the defaults): train mode, 2 pursuers each chasing
#: its own static evader. Stage 1 trains in it; collection falls back to it when no stage-1 run gives its own.
STAGE1_ARENA: Mapping[str, Any] = MappingProxyType(
    {"mode": "train", "n_pursuers": 2, "n_evaders": 2, "evader": "static"}
)


#: the most physics substeps per environment step (``substeps`` beyond it would only cost time)
MAX_SUBSTEPS = 1000


def max_random_obstacles(cfg: Any) -> int:
    """An upper bound on how many obstacles the ``"random"`` layout can place in ``cfg``'s site.

    mmots.envs.layouts.random_layout keeps ``gap = 2 * safe_distance + 10`` m between bounding circles
    of radius >= 6 m whose centres stay ``20 + radius`` m from the walls, so the discs of radius
    ``radius + gap / 2`` are disjoint and lie in the site shrunk by ``20 - gap / 2`` m per side: at most
    that area over the smallest disc's. More cannot be placed whatever the seed (fewer usually are).
    """
    half_gap = cfg.safe_distance + 5.0
    r = 6.0 + half_gap
    area = max(cfg.site_width - 40.0 + 2 * half_gap, 0.0) * max(cfg.site_height - 40.0 + 2 * half_gap, 0.0)
    return int(area / (math.pi * r * r))


@config
class ArenaConfig:
    """Everything that defines a pursuit-evasion arena and its game (lengths in m, times in s, angles in rad)."""

    n_pursuers: PositiveInt = 2
    """number of pursuing UAVs (``pursuer_0..``)"""
    n_evaders: PositiveInt = 1
    """number of evading UAVs (``evader_0..``); the paper uses 2 in training and 1 in the game"""
    mode: Literal["train", "game"] = "game"
    """``"train"`` (stage 1: respawn on capture, any collision resets) or ``"game"`` (first capture ends it)"""
    capture_distance: PositiveFloat = 8.0
    """l_max: a pursuer within this centroid distance of its target captures it (m)"""
    safe_distance: NonNegativeFloat = 6.0
    """l_min: clearance to an obstacle, wall or other UAV below this is a collision (m). Below
    ``uav_radius`` (``0``: no collision rule) bodies touch and pymunk resolves the contact: a centre never
    enters an obstacle or leaves the site and no step moves more than ``max_speed * dt``, but a body may
    overlap a wall, obstacle or UAV by up to ``max_speed * dt / substeps`` (0.5 m by default) at the
    substep of impact, as pymunk has no continuous collision detection; more ``substeps`` shrink it"""
    lidar_range: PositiveFloat = 50.0
    """maximum lidar distance (m); beams that hit nothing read this value"""
    max_steps: PositiveInt = 3000
    """episodes are truncated after this many environment steps"""
    dt: PositiveFloat = 0.5
    """environment step (s)"""
    substeps: PositiveInt = 6
    """physics substeps per environment step; limits are enforced on every substep"""
    site_width: PositiveFloat = 610.0
    """site extent along x (m); x in [-site_width/2, site_width/2]"""
    site_height: PositiveFloat = 430.0
    """site extent along y (m); y in [-site_height/2, site_height/2]"""
    obstacles: Any = "default"
    """a layout name (``"default"``, ``"random"``, ``"empty"``, ``"cluttered"``, ``"cluttered_random"``) or a
    list of obstacle dicts
    ``{"type": "circle", "center": [x, y], "radius": r}`` / ``{"type": "polygon", "vertices": [[x, y], ...]}``"""
    n_random_obstacles: NonNegativeInt = 14
    """number of obstacles in a ``"random"`` layout (drawn from the reset seed), and of the obstacles a
    ``"cluttered_random"`` layout adds to its corridor blockers"""
    evader: str | Callable[..., Any] | None = None
    """evader behaviour: ``"static"``, ``"avoid"``, ``"flee"``, a Policy or a callable; ``None`` means
    ``"static"`` in train mode and ``"avoid"`` in game mode"""
    evader_max_speed: PositiveFloat | None = None
    """speed limit of evaders (m/s); ``None`` means the same as pursuers"""
    start: Start = "random"
    """start states when ``reset`` gets none: ``"random"`` clear points or the paper's ``"fig6"`` positions"""
    start_jitter: NonNegativeFloat = 0.0
    """uniform jitter (m) added to each ``"fig6"`` start coordinate, drawn from the reset seed"""
    respawn_distance: Annotated[tuple[PositiveFloat, PositiveFloat], Lax] = (20.0, 60.0)
    """train mode: a captured evader respawns this far (m) from its pursuer, (min, max)"""
    hidden_target_fraction: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0
    """train mode, paired targets: the probability that an evader's random start or respawn point is drawn
    behind an obstacle as its pursuer sees it (the straight line between them crosses an obstacle; where
    no such point is found within ``respawn_distance``, any clear point); 0 draws nothing extra"""
    paired_targets: bool | None = None
    """pursuer i chases evader i (``None``: in train mode when there are as many evaders as pursuers)"""
    uav_radius: PositiveFloat = 0.5
    """collision radius of a UAV body (m)"""
    mass: PositiveFloat = 0.85
    """UAV mass (kg)"""
    inertia: PositiveFloat = 0.001
    """UAV yaw moment of inertia (kg m^2)"""
    max_speed: PositiveFloat = 6.0
    """v_max (m/s); speed is kept in [0, v_max]"""
    max_accel: PositiveFloat = 5.0
    """a_max (m/s^2): action[0] = 1 is full forward acceleration along the heading"""
    max_yaw_rate: PositiveFloat = 1.5
    """omega_max (rad/s)"""
    max_yaw_accel: PositiveFloat = 3.0
    """varsigma_max (rad/s^2): action[1] = 1 is full counter-clockwise angular acceleration"""
    drag_coefficient: NonNegativeFloat = 0.0139
    """quadratic air drag k (1/m): deceleration k v^2, 0.5 m/s^2 at 6 m/s"""
    render_mode: Literal["rgb_array"] | None = None
    """``None`` or ``"rgb_array"`` (uint8 H x W x 3)"""
    render_size: Annotated[tuple[Annotated[int, Field(ge=16)], Annotated[int, Field(ge=16)]], Lax] = (
        610,
        430,
    )
    """rgb_array frame size in pixels (width, height)"""
    extra: Mapping[str, Any] = field(default_factory=dict)
    """free-form metadata carried along (not used by the physics)"""

    def _check(self) -> None:
        fastest = max(self.max_speed, self.evader_max_speed or 0.0)
        if fastest * self.dt / self.substeps > self.uav_radius + 1e-9:
            # pymunk has no continuous collision detection: bound the distance moved per substep
            raise ValueError(
                f"substeps: {self.substeps} lets a UAV move {fastest * self.dt / self.substeps:.3g} m per substep, "
                f"more than its radius {self.uav_radius:.3g} m; use more substeps"
            )
        if self.substeps > MAX_SUBSTEPS:
            raise ValueError(
                f"substeps: at most {MAX_SUBSTEPS} physics substeps per step, got {self.substeps} "
                f"({self.substeps * self.max_steps:.3g} substeps per episode would not finish in reasonable time)"
            )
        if self.capture_distance <= 2 * self.uav_radius:
            raise ValueError(
                f"capture_distance: {self.capture_distance:g} m is not above 2 * uav_radius = "
                f"{2 * self.uav_radius:g} m, the closest two UAV bodies get; no capture could ever happen"
            )
        room = min(self.site_width, self.site_height) / 2.0
        if self.safe_distance >= room:
            raise ValueError(
                f"safe_distance: {self.safe_distance:g} m leaves no point of the {self.site_width:g} x "
                f"{self.site_height:g} m site clear of the walls (must be below {room:g} m)"
            )
        most = max_random_obstacles(self)
        if self.n_random_obstacles > most:
            raise ValueError(
                f"n_random_obstacles: {self.n_random_obstacles} cannot fit the site: with safe_distance "
                f"{self.safe_distance:g} m at most about {most} obstacles of the random layout do"
            )
        if self.respawn_distance[0] > self.respawn_distance[1]:
            raise ValueError(
                f"respawn_distance: expected (min, max) with min <= max, got {self.respawn_distance!r}"
            )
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
            return TRAIN_EVADER if self.mode == "train" else DEFAULT_EVADER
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
        return cls(**dict(d))


def check_arena_overrides(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """``overrides`` as a dict, once every key is an :class:`ArenaConfig` field and every value passes that
    field's own check; else ``ValueError`` naming the field. The checks across fields (game mode has one
    evader, ...) wait for the whole arena, which the consumer builds on top of its own base."""
    out = dict(overrides)
    for key, value in out.items():
        if key not in _ARENA_FIELDS:
            raise ValueError(f"{key}: unknown ArenaConfig field (value {value!r})")
        try:
            _field_adapter(key).validate_python(value)
        except ValidationError as e:
            raise ValueError(describe(e, "ArenaConfig", prefix=key)) from None
    return out


_ARENA_FIELDS = {f.name for f in dataclasses.fields(ArenaConfig)}


@functools.cache
def _field_adapter(name: str) -> TypeAdapter[Any]:
    info = ArenaConfig.__pydantic_fields__[name]  # type: ignore[attr-defined]
    params = (info.annotation, *info.metadata)
    kind: Any = Annotated[params] if info.metadata else info.annotation  # type: ignore[valid-type]
    return TypeAdapter(kind, config=CONFIG)


#: a partial :class:`ArenaConfig` (``{"max_steps": 100}``), validated where it is given
ArenaOverrides = Annotated[Mapping[str, Any], AfterValidator(check_arena_overrides)]


def make_config(config: ArenaConfig | Mapping[str, Any] | None = None, **kwargs: Any) -> ArenaConfig:
    """An :class:`ArenaConfig` from a config, a dict, or keyword arguments (which override)."""
    if config is None:
        return ArenaConfig(**kwargs)
    if isinstance(config, ArenaConfig):
        return config.replace(**kwargs) if kwargs else config
    if isinstance(config, Mapping):
        return ArenaConfig.from_dict({**config, **kwargs})
    raise ValueError(f"config: expected an ArenaConfig or a dict, got {config!r}")
