"""The machinery shared by every configuration dataclass of mmots (base module: imports nothing of the project).

Every config (``ArenaConfig``, ``TrainSACConfig``, ``CollectConfig``, ``DTConfig``, ``Protocol``, ``Profile``)
is a frozen :func:`config` dataclass: a standard-library dataclass (``dataclasses.fields``, ``replace`` and
``asdict`` work on it) whose ``__init__`` is validated by **pydantic** against the field annotations. Types,
ranges (``Annotated[int, Field(ge=1)]``), ``Literal`` choices and unknown keys are declared once, in the
annotation, and checked at construction. A config's ``_check`` method keeps only the cross-field checks that
no library knows (the physics of the arena, a budget given twice, ...); it runs after the field checks.
Either way a bad value raises a ``ValueError`` with one line per problem, ``field: why, got value``
(pydantic's ``ValidationError`` reworded: nested fields as ``dt.hidden_size``, an unknown key as
``field: unknown DTConfig field``).

Why pydantic dataclasses (tried on these configs: types, ``Literal``, ``X | None``, ranges, unknown keys, the
messages, ``replace``/``asdict``/pickle, tyro): the alternative, a small generic ``isinstance`` checker over
standard dataclasses, would need its own code for each of those, once per config; pydantic (v2, already installed with the Hugging Face stack) does
all of it from the annotations, its ``ValidationError`` is a ``ValueError``
whose message names the field, the offending value and the rule, and the classes stay plain dataclasses, so
the CLI (tyro, :mod:`mmots.cli`) reads them as dataclasses with their attribute docstrings. ``strict=True``
keeps the checks strict: ``True`` is not an integer, ``2.5`` or ``"3"`` not a step count (an ``int`` is
accepted for a ``float`` field and stored as a ``float``); tuples also accept lists (JSON has no tuples).

:func:`overrides` is the cache-key form of a config: only what differs from the defaults (see its doc).
:func:`read_config_file` is the one reader of ``--config FILE`` (JSON, TOML, YAML).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import re
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Annotated, Any, TypeVar

from pydantic import BeforeValidator, ConfigDict, Field, ValidationError
from pydantic.dataclasses import dataclass as _pydantic_dataclass
from typing_extensions import dataclass_transform

T = TypeVar("T")

#: the pydantic settings of every config: unknown keys refused, no lossy coercion, checks at construction
CONFIG = ConfigDict(extra="forbid", strict=True, arbitrary_types_allowed=True)

PositiveInt = Annotated[int, Field(ge=1)]
NonNegativeInt = Annotated[int, Field(ge=0)]
Finite = Annotated[float, Field(allow_inf_nan=False)]
PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegativeFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]
#: ``Annotated[tuple[...], Lax]``: a tuple field that also accepts a list (JSON has no tuples)
Lax = Field(strict=False)

#: the most memory (bytes) a configuration may plan to hold at once: a larger plan (``--episodes 1e12``) is
#: refused at construction, with its estimate, instead of running for days or dying in a MemoryError
MAX_PLANNED_BYTES = 32 * 2**30


def check_planned_bytes(field: str, value: Any, n_bytes: float, what: str) -> None:
    """``ValueError`` naming ``field`` and ``value`` when ``n_bytes`` (the estimate of ``what`` a run holds in
    memory at once) exceeds :data:`MAX_PLANNED_BYTES`."""
    if n_bytes > MAX_PLANNED_BYTES:
        raise ValueError(
            f"{field}: {value!r} would hold about {n_bytes / 2**30:.3g} GiB in memory at once ({what}), more than "
            f"the {MAX_PLANNED_BYTES / 2**30:g} GiB a run may plan for; use fewer episodes or a shorter max_steps"
        )


@dataclass_transform(frozen_default=True, field_specifiers=(dataclasses.field, Field))
def config(cls: type[T]) -> type[T]:
    """Make ``cls`` a frozen, pydantic-validated configuration dataclass (see the module docstring).

    After pydantic has checked every field, ``cls._check(self)`` (if defined) runs the cross-field checks.
    """
    dc: Any = _pydantic_dataclass(frozen=True, config=CONFIG)(cls)
    validated_init = dc.__init__
    check = getattr(dc, "_check", None)

    @functools.wraps(validated_init)
    def __init__(self: Any, *args: Any, **kwargs: Any) -> None:
        try:
            validated_init(self, *args, **kwargs)
        except ValidationError as e:
            raise ValueError(describe(e, dc.__name__)) from None
        if check is not None:
            check(self)

    dc.__init__ = __init__
    return dc  # type: ignore[no-any-return]


_FIELD_FIRST = re.compile(r"^[A-Za-z_][\w.\[\]]*: ")


def describe(error: ValidationError, owner: str, prefix: str = "") -> str:
    """One ``field: why, got value`` line per problem of a pydantic ``ValidationError`` of config ``owner``
    (``prefix`` is put before every field name: the name of a value checked alone)."""
    lines = []
    for e in error.errors(include_url=False):
        loc = ".".join(str(x) for x in (prefix, *e["loc"]) if x != "")
        value = e.get("input")
        if e["type"] == "unexpected_keyword_argument":
            lines.append(f"{loc}: unknown {owner} field (value {value!r})")
        elif e["type"] in ("missing", "missing_argument"):
            lines.append(f"{loc}: required by {owner}, not given")
        elif e["type"] == "value_error":  # raised by a nested config or a validator: already worded
            msg = str(e["ctx"]["error"]) if "ctx" in e else e["msg"]
            lines.append(
                f"{loc}.{msg}" if loc and _FIELD_FIRST.match(msg) else f"{loc}: {msg}" if loc else msg
            )
        else:
            lines.append(f"{loc}: {e['msg'][0].lower()}{e['msg'][1:]}, got {value!r}")
    return "\n".join(lines)


def from_mapping(cls: Callable[..., T], convert: Callable[[Mapping[str, Any]], T] | None = None) -> Any:
    """A pydantic ``BeforeValidator`` that turns a mapping into ``cls`` (``convert``, default ``cls(**m)``).

    Lets a field typed as a config accept a plain dict too (``Profile(dt={"max_steps": 500})``); the dict is
    validated by that config at once, so a misspelled key fails when the outer config is built.
    """

    def before(value: Any) -> Any:
        if isinstance(value, Mapping):
            return convert(value) if convert is not None else cls(**value)
        return value

    return BeforeValidator(before)


def overrides(cfg: Any) -> dict[str, Any]:
    """The fields of the config ``cfg`` that differ from its class's defaults, as a JSON-ready dict.

    This is what a pipeline stage puts into its cache key (``{"max_steps": 500}``, not all 21 DTConfig
    fields), so a preset that changes nothing keys its stage by ``{}`` and adding a field with a default
    changes no key. A mapping field keeps only its keys that differ from the default mapping; a field
    that ``__post_init__`` derives from the others (``TrainSACConfig.episodes`` when ``timesteps`` is set)
    is left out, because the config rebuilds the same without it: ``type(cfg)(**overrides(cfg)) == cfg``.
    """
    cls = type(cfg)
    base = cls()
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        value, default = getattr(cfg, f.name), getattr(base, f.name)
        if value == default:
            continue
        if isinstance(value, Mapping) and isinstance(default, Mapping) and set(default) <= set(value):
            value = {k: v for k, v in value.items() if k not in default or default[k] != v}
        out[f.name] = value
    if cls(**out) != cfg:  # a mapping that dropped a default key: keep it whole
        out = {f: getattr(cfg, f) for f in out}
    for name in list(out):
        rest = {k: v for k, v in out.items() if k != name}
        if cls(**rest) == cfg:
            out = rest
    return json.loads(json.dumps(out, default=_jsonable))


def _jsonable(o: Any) -> Any:
    if isinstance(o, tuple):
        return list(o)
    if isinstance(o, Mapping):
        return dict(o)
    if dataclasses.is_dataclass(o) and not isinstance(o, type):
        return dataclasses.asdict(o)
    raise TypeError(f"not JSON serialisable: {o!r}")


def read_config_file(path: str | Path, table: str | None = None) -> dict[str, Any]:
    """The mapping in a ``.json``, ``.toml`` or ``.yaml``/``.yml`` file (a TOML/YAML file may nest it under
    ``[table]``); a missing file or another suffix raises ``ValueError`` naming it."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"config: no such file {str(path)!r}")
    suffix = path.suffix.lower()
    if suffix not in (".json", ".toml", ".yaml", ".yml"):
        raise ValueError(f"config: expected a .json, .toml, .yaml or .yml file, got {str(path)!r}")
    kind = {".json": "JSON", ".toml": "TOML"}.get(suffix, "YAML")
    try:
        text = path.read_text(encoding="utf-8")
        if suffix == ".json":
            data = json.loads(text)
        elif suffix == ".toml":
            import tomllib

            data = tomllib.loads(text)
        else:
            import yaml

            try:
                data = yaml.safe_load(text) or {}
            except yaml.YAMLError as exc:  # not a ValueError
                raise ValueError(" ".join(str(exc).split())) from exc
    except ValueError as exc:  # the parsers' errors, and UnicodeDecodeError: one line naming the file
        raise ValueError(f"config: {str(path)!r} is not valid {kind} ({exc})") from None
    except OSError as exc:  # unreadable (permissions, a device)
        raise ValueError(f"config: cannot read {str(path)!r} ({exc.strerror or exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"config: {str(path)!r} holds a {type(data).__name__}, expected a mapping of fields")
    if table is not None and isinstance(data.get(table), dict):
        data = data[table]
    return data
