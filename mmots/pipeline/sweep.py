"""Sweeps: the reproduce pipeline over the cross product of profile settings, one comparison table.

``sweep("quick", ["dt.hidden_size=64,128", "data.episodes=100,300"], "DIR", seeds=(0, 1, 2))`` runs the
four variants of the ``quick`` profile (each a :class:`~mmots.pipeline.Profile` with those fields replaced),
every one through :func:`~mmots.pipeline.reproduce` into ``DIR/variants/<label>/``, and writes
``DIR/sweep.md`` and ``DIR/sweep.csv`` (a row per variant: the swept values, then per policy and evader the
success rate over the grid, mean ± std over the pipeline seeds) and ``DIR/sweep.json``.

- **Settings** are ``FIELD=V1,V2,...``: ``FIELD`` a :class:`Profile` field (``episodes``) or a field of one of
  its stage configs (``dt.hidden_size``, ``data.episodes``, ``sac.timesteps``; a key inside a mapping field,
  ``sac.sac.batch_size`` or ``arena.max_steps``). The values are JSON (``64``, ``true``, ``[2, 3]``, ``"x"``)
  or bare words (``fig6,random``); a list value is written in brackets (``n_pursuers=[2],[2,4]``).
- **Validation before any stage runs**: every field name is checked against the dataclasses first (a typo
  fails at once, naming the field and the valid names), then every variant's profile is built (its values
  checked by the configs themselves); only then does the first stage start.
- **Shared stages**: every variant's ``stages`` folder is a link to the one cache ``DIR/stages``, which keys a
  stage by its content (:mod:`mmots.pipeline.cache`), so what variants have in common (stage 1 and the data
  when only ``dt.*`` changes) runs once; the stage lock makes the sharing safe.
- **Backends**: the variants run one after the other, each one's phases on ``backend`` (``local``, ``ray``).

Command line: ``mmots sweep --profile quick --set dt.hidden_size=64,128 --seeds 0,1,2 --out DIR
[--backend ray]``.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import itertools
import json
import os
import re
import statistics
import typing
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mmots._fs import atomic_write_json, atomic_write_text, claim_output_dir, releases_locks
from mmots.envs.config import DEFAULT_EVADER
from mmots.pipeline.backends import Backend, check_backend
from mmots.pipeline.cache import StageFn
from mmots.pipeline.profiles import Profile, get_profile
from mmots.pipeline.run import REPRODUCE_KIND, REPRODUCE_OWNED, reproduce
from mmots.registry import PIPELINE_POLICIES

#: the kind of a ``sweep`` output directory and the top-level names it writes
SWEEP_KIND = "mmots.sweep"
SWEEP_OWNED = ("stages", "variants", "sweep.md", "sweep.csv", "sweep.json")


@dataclass(frozen=True)
class Variant:
    """One point of the cross product."""

    label: str
    """its directory name under ``DIR/variants`` (``dt.hidden_size=64,data.episodes=100``)"""
    values: dict[str, Any]
    """the swept fields and their values"""
    profile: Profile


@dataclass
class SweepResult:
    """What :func:`sweep` produced: the variants, their table rows, and the files written."""

    out_dir: Path
    variants: list[Variant]
    rows: list[dict[str, Any]]
    files: dict[str, Path]


# --------------------------------------------------------------------------------------------- settings
def _values(text: str) -> list[Any]:
    """``64,128`` -> ``[64, 128]``; ``[2],[2,4]`` -> ``[[2], [2, 4]]``; ``fig6,random`` -> the two words."""
    try:
        parsed = json.loads(f"[{text}]")
    except ValueError:
        parsed = None
    if isinstance(parsed, list):
        return parsed
    out: list[Any] = []
    for word in text.split(","):
        try:
            out.append(json.loads(word))
        except ValueError:
            out.append(word.strip())
    return out


def parse_settings(items: Sequence[str]) -> dict[str, list[Any]]:
    """``["dt.hidden_size=64,128", ...]`` -> ``{"dt.hidden_size": [64, 128], ...}`` (field names unchecked)."""
    out: dict[str, list[Any]] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name or not text.strip():
            raise ValueError(f"set: expected FIELD=V1,V2,... (e.g. dt.hidden_size=64,128), got {item!r}")
        if name in out:
            raise ValueError(f"set: {name} is set twice; give all its values in one --set {name}=V1,V2")
        values = _values(text)
        if len(set(map(json.dumps, values))) != len(values):
            raise ValueError(f"set: {name} lists a value twice, got {text!r}")
        out[name] = values
    return out


def _fields(cls: type) -> dict[str, Any]:
    """A config dataclass's field names -> their types (``Annotated`` unwrapped)."""
    hints = typing.get_type_hints(cls, include_extras=True)
    out = {}
    for f in dataclasses.fields(cls):
        tp = hints.get(f.name, Any)
        while typing.get_origin(tp) is typing.Annotated:
            tp = typing.get_args(tp)[0]
        out[f.name] = tp
    return out


def _is_mapping(tp: Any) -> bool:
    import collections.abc

    return typing.get_origin(tp) in (dict, collections.abc.Mapping) or tp in (dict, collections.abc.Mapping)


def check_field(path: str) -> None:
    """``ValueError`` unless ``path`` (``dt.hidden_size``) names a field of :class:`Profile` or of one of its
    stage configs (any key inside a mapping field); the message lists the valid names. Imports nothing more."""
    cls: Any = Profile
    parts = path.split(".")
    for depth, part in enumerate(parts):
        fields = _fields(cls)
        where = ".".join(parts[:depth])
        if part not in fields:
            owner = f"{where} ({cls.__name__})" if where else cls.__name__
            raise ValueError(
                f"set: {path!r}: {owner} has no field {part!r}; valid: {', '.join(sorted(fields))}"
            )
        tp, last = fields[part], depth == len(parts) - 1
        if _is_mapping(tp):
            return  # a mapping's keys are checked when the variant's config is built
        if dataclasses.is_dataclass(tp):
            if last:
                names = ", ".join(sorted(_fields(tp)))  # type: ignore[arg-type]
                raise ValueError(f"set: {path!r} is a whole config; set one of its fields ({names})")
            cls = tp
        elif not last:
            raise ValueError(
                f"set: {path!r}: {'.'.join(parts[: depth + 1])} is a value, not a config with fields"
            )


def _replace(obj: Any, parts: Sequence[str], value: Any) -> Any:
    """``obj`` with the field (or mapping key) at ``parts`` set to ``value``; configs are validated anew."""
    head, rest = parts[0], parts[1:]
    if isinstance(obj, Mapping):
        return {**obj, head: _replace(obj.get(head, {}), rest, value) if rest else value}
    new = _replace(getattr(obj, head), rest, value) if rest else value
    return dataclasses.replace(obj, **{head: new})


def _label(values: Mapping[str, Any]) -> str:
    text = ",".join(f"{k}={json.dumps(v, separators=(',', ':'))}" for k, v in values.items())
    return re.sub(r"[^A-Za-z0-9_.=,+-]", "", text.replace(" ", "")) or "base"


def variants(
    profile: str | Profile, settings: Mapping[str, Sequence[Any]], seeds: Sequence[int] | None = None
) -> list[Variant]:
    """The cross product of ``settings`` applied to ``profile`` (and ``seeds``, when given), validated:
    field names first (fast), then each variant's profile. ``ValueError`` names the field and the value."""
    for path in settings:
        check_field(path)
    base = get_profile(profile) if isinstance(profile, str) else profile
    if seeds is not None:
        base = base.replace(seeds=tuple(seeds))
    out: list[Variant] = []
    names = list(settings)
    for combo in itertools.product(*(settings[n] for n in names)):
        values = dict(zip(names, combo))
        prof = base
        for path, value in values.items():
            try:
                prof = _replace(prof, path.split("."), value)
            except ValueError as exc:
                raise ValueError(f"set: {path}={json.dumps(value)}: {exc}") from None
        out.append(Variant(_label(values), values, prof))
    labels = [v.label for v in out]
    if len(set(labels)) != len(labels):
        raise ValueError(f"set: two variants have the same label ({labels}); give distinct values")
    return out


# --------------------------------------------------------------------------------------------- the run
@releases_locks
def sweep(
    profile: str | Profile,
    settings: Sequence[str] | Mapping[str, Sequence[Any]],
    out_dir: str | Path,
    *,
    seeds: Sequence[int] | None = None,
    backend: str | Backend = "local",
    address: str | None = None,
    stages: Mapping[str, StageFn] | None = None,
    progress: bool = True,
    log: Callable[[str], None] | None = print,
    cache_dir: str | Path | None = None,
    overwrite: bool = False,
) -> SweepResult:
    """Run every variant of ``profile`` × ``settings`` into ``out_dir`` and write the comparison table.

    ``settings`` are ``FIELD=V1,V2`` strings (or a parsed mapping); ``seeds`` replaces the profile's pipeline
    seeds in every variant. Everything is validated, and ``out_dir`` claimed, before the first stage runs;
    an earlier sweep in ``out_dir`` is resumed (its finished stages are reused; ``overwrite`` deletes what
    mmots wrote there instead). ``stages`` replaces stage
    functions, as in :func:`reproduce`. ``cache_dir`` (default ``OUT/stages``) is the stage cache every
    variant links to: give another run's ``stages/`` (a full run's, a lever run's) to reuse what it finished.
    """
    parsed = parse_settings(settings) if not isinstance(settings, Mapping) else dict(settings)
    if isinstance(backend, str):
        check_backend(backend, address)
    todo = variants(profile, parsed, seeds)
    out = Path(out_dir)
    claim_output_dir(out, SWEEP_KIND, SWEEP_OWNED, resume=not overwrite, overwrite=overwrite)
    if cache_dir is None:
        (out / "stages").mkdir(exist_ok=True)
        target = Path("..", "..", "stages")
    else:
        target = Path(cache_dir).resolve()
        if not target.is_dir():
            raise ValueError(f"cache: {str(cache_dir)!r} is not a directory (a run's stages/ folder)")
    rows: list[dict[str, Any]] = []
    for n, variant in enumerate(todo, 1):
        vdir = out / "variants" / variant.label
        claim_output_dir(vdir, REPRODUCE_KIND, REPRODUCE_OWNED, resume=True)
        link = vdir / "stages"
        if not link.is_symlink():  # the shared cache (a variant's own stages/ would share nothing)
            if link.exists():
                raise ValueError(
                    f"out: {str(link)!r} is not the sweep's shared stage cache; refusing to use it"
                )
            link.symlink_to(target, target_is_directory=True)
        elif Path(os.readlink(link)) != target:
            raise ValueError(
                f"cache: {str(link)!r} links to {os.readlink(link)!r}, not {str(target)!r}: this sweep was "
                "started with another stage cache; resume it with that one"
            )
        if log:
            log(f"sweep: variant {n}/{len(todo)}: {variant.label}")
        result = reproduce(
            variant.profile, vdir, stages=stages, progress=progress, log=log, backend=backend, address=address
        )
        rows.append(comparison_row(variant, result.rows))
    files = write_sweep(out, todo, rows, parsed)
    if log:
        log(f"sweep: wrote {', '.join(sorted(p.name for p in files.values()))} to {out}")
    return SweepResult(out, todo, rows, files)


# --------------------------------------------------------------------------------------------- the table
def comparison_row(variant: Variant, cells: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """One row of the sweep table: the swept values, then per (policy, evader) the grid's success rate (%),
    averaged over its cells, as mean and std over the pipeline seeds, and the episodes it pooled."""
    row: dict[str, Any] = {"variant": variant.label}
    row.update(
        {k: json.dumps(v) if isinstance(v, (list, tuple, dict)) else v for k, v in variant.values.items()}
    )
    groups: dict[tuple[str, str], dict[int, list[float]]] = {}
    episodes: dict[tuple[str, str], int] = {}
    for c in cells:
        key = (str(c["policy"]), str(c["evader"]))
        groups.setdefault(key, {}).setdefault(int(c["pipeline_seed"]), []).append(float(c["success_rate"]))
        episodes[key] = episodes.get(key, 0) + int(c["episodes"])
    for (policy, evader), by_seed in groups.items():
        per_seed = [100.0 * statistics.fmean(v) for v in by_seed.values()]
        row[f"{policy}_{evader}_mean_pct"] = round(statistics.fmean(per_seed), 2)
        row[f"{policy}_{evader}_std_pct"] = (
            round(statistics.pstdev(per_seed), 2) if len(per_seed) > 1 else 0.0
        )
        row[f"{policy}_{evader}_episodes"] = episodes[(policy, evader)]
    return row


def _pairs(todo: Sequence[Variant]) -> list[tuple[str, str]]:
    """The ``(policy, evader)`` columns of the variants, in Table 2's order."""
    out: list[tuple[str, str]] = []
    for v in todo:
        p = v.profile
        for evader in (DEFAULT_EVADER, *p.extra_evaders):
            for policy in p.policies if evader == DEFAULT_EVADER else p.extra_policies:
                if (policy, evader) not in out:
                    out.append((policy, evader))
    return out


def write_sweep(
    out: Path, todo: Sequence[Variant], rows: Sequence[Mapping[str, Any]], settings: Mapping[str, Any]
) -> dict[str, Path]:
    """Write ``sweep.csv`` (every column), ``sweep.md`` (mean ± std per policy and evader) and ``sweep.json``."""
    columns: list[str] = []
    for r in rows:
        columns.extend(k for k in r if k not in columns)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    files = {"sweep_csv": atomic_write_text(out / "sweep.csv", buf.getvalue())}
    pairs = _pairs(todo)
    swept = list(settings)
    head = ["variant", *swept, *(f"{PIPELINE_POLICIES.get(p).label} vs {e}" for p, e in pairs)]
    lines = [
        "### Sweep — pursuit success rate (%) over the grid's cells",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for r in rows:
        cells = [str(r["variant"]), *(str(r.get(k, "")) for k in swept)]
        for p, e in pairs:
            mean, std = r.get(f"{p}_{e}_mean_pct"), r.get(f"{p}_{e}_std_pct")
            cells.append("—" if mean is None else f"{mean:.1f} ± {std:.1f}")
        lines.append("| " + " | ".join(cells) + " |")
    seeds = sorted({s for v in todo for s in v.profile.seeds})
    lines += [
        "",
        f"Mean ± std over the pipeline seeds {', '.join(map(str, seeds))} of the success rate averaged over each "
        "grid's cells; every variant is flown on the same seeded episodes. Each variant's Table 2 is in "
        "variants/<variant>/table2.md.",
        "",
    ]
    files["sweep_md"] = atomic_write_text(out / "sweep.md", "\n".join(lines))
    files["sweep_json"] = atomic_write_json(
        out / "sweep.json",
        {
            "settings": {k: list(v) for k, v in settings.items()},
            "variants": [
                {"label": v.label, "values": v.values, "profile": v.profile.to_dict()} for v in todo
            ],
        },
    )
    return files
