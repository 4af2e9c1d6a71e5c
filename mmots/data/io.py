"""Saving and loading dataset directories, atomically and with integrity checks.

A dataset directory holds what ``datasets.Dataset.save_to_disk`` writes (Arrow shards, ``state.json``,
``dataset_info.json``), a ``README.md`` dataset card and ``manifest.json``. ``save_to_disk`` is not atomic
(it writes in place), so :func:`save_dataset` builds the directory with :func:`mmots._fs.atomic_dir`: everything
goes into a temporary sibling ``.NAME.tmp-PID-XXXXXXXX``, ``manifest.json`` is written last (it lists every
other file with its size and SHA-256), and only then is the directory swapped into place, atomically on
Linux, elsewhere by two renames. A save interrupted at any moment leaves the previous dataset readable at
``NAME`` (in the two-rename fallback, for an instant at ``.NAME.old-*``).

:func:`load_dataset` refuses a directory that is incomplete (no manifest), whose files are missing or
changed, or whose table fails :func:`mmots.data.integrity.check_dataset` or its content hash.
"""

from __future__ import annotations

import json
import shlex
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import datasets
import numpy as np

from mmots._fs import MANIFEST, atomic_dir, claim_replaced_dir, file_sha256, releases_locks
from mmots._util import library_versions
from mmots.data.card import render_card
from mmots.data.hashing import content_sha256
from mmots.data.integrity import IntegrityError, check_dataset, check_statistics
from mmots.data.schema import ACT_DIM, OBS_DIM, SCHEMA_VERSION
from mmots.data.stats import dataset_statistics

CARD = "README.md"
FORMAT = "mmots-dataset"


def _finite_or_none(values: Any) -> list[float | None]:
    """JSON has no infinity: unbounded space limits are stored as ``null``."""
    return [float(v) if np.isfinite(v) else None for v in np.asarray(values, dtype=np.float64).reshape(-1)]


def space_bounds(low: Any, high: Any) -> dict[str, list[float | None]]:
    """``{"low": [...], "high": [...]}`` of a Box space for the manifest (``null`` = unbounded)."""
    return {"low": _finite_or_none(low), "high": _finite_or_none(high)}


def is_dataset_dir(path: str | Path) -> bool:
    """True when ``path`` is a directory with an mmots ``manifest.json``."""
    try:
        return read_manifest(path).get("format") == FORMAT
    except (OSError, ValueError):
        return False


#: the kind of a dataset directory's ownership record (``--overwrite`` replaces only a directory that has it)
OWNER_KIND = "mmots.dataset"


def check_out_path(path: str | Path, overwrite: bool) -> None:
    """Raise ``ValueError`` unless ``path`` is free, an empty directory, or a dataset mmots wrote holding
    nothing else and ``overwrite`` is set (:func:`mmots._fs.claim_replaced_dir`, which also locks it)."""
    claim_replaced_dir(path, (OWNER_KIND,), overwrite=overwrite, what="dataset")


@releases_locks
def save_dataset(
    ds: datasets.Dataset,
    path: str | Path,
    *,
    config: Mapping[str, Any] | None = None,
    policies: Mapping[str, Any] | None = None,
    obs_space: tuple[Any, Any] | None = None,
    command: str | None = None,
    collection: Mapping[str, Any] | None = None,
    overwrite: bool = False,
) -> dict[str, Any]:
    """Save ``ds`` (mmots schema) as a dataset directory at ``path`` atomically; return the manifest written.

    ``config`` is the collection configuration (with the env configuration under ``"env"``), ``policies``
    maps a tier to ``{"spec": ..., "files": {relpath: sha256}}``, ``obs_space`` is the observation space's
    ``(low [28], high [28])`` checked on load, ``command`` the command line that made it and ``collection``
    timing facts (``wall_s``, ``joint_steps_per_s``). The table is checked before anything is written.
    An existing dataset at ``path`` is replaced only with ``overwrite=True``; a non-dataset is never replaced.
    """
    path = Path(path)
    check_out_path(path, overwrite)
    if obs_space is not None:
        low, high = (np.asarray(b, dtype=np.float64).reshape(-1) for b in obs_space)
        if low.shape != (OBS_DIM,) or high.shape != (OBS_DIM,):
            raise ValueError(
                f"obs_space: expected two bounds of shape [{OBS_DIM}], got {low.shape} and {high.shape}"
            )
    spaces = {"action": space_bounds(-np.ones(ACT_DIM), np.ones(ACT_DIM))}
    if obs_space is not None:
        spaces["observation"] = space_bounds(*obs_space)

    counts = check_dataset(ds, {"spaces": spaces})
    stats = dataset_statistics(ds)
    manifest: dict[str, Any] = {
        "format": FORMAT,
        "schema_version": SCHEMA_VERSION,
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "content_sha256": content_sha256(ds),
        **counts,
        "pursuer_steps": stats["pursuer_steps"],
        "obs_mean": stats["obs_mean"],
        "obs_std": stats["obs_std"],
        "max_return": stats["max_return"],
        "spaces": spaces,
        "statistics": stats,
        "config": dict(config or {}),
        "policies": dict(policies or {}),
        "command": command,
        "collection": dict(collection or {}),
        "versions": library_versions(),
    }

    with atomic_dir(path, allow_nan=False, owner=OWNER_KIND) as staged:
        tmp = staged.path
        bar_was_on = datasets.is_progress_bar_enabled()
        datasets.disable_progress_bars()  # "Saving the dataset" redraws into every log for a few MB
        try:
            ds.save_to_disk(str(tmp))
        finally:
            if bar_was_on:
                datasets.enable_progress_bars()
        files: dict[str, dict[str, Any]] = {}
        for p in sorted(tmp.rglob("*")):
            if p.is_file():
                files[p.relative_to(tmp).as_posix()] = {"bytes": p.stat().st_size, "sha256": file_sha256(p)}
        manifest["bytes"] = int(sum(f["bytes"] for f in files.values()))
        card = render_card(manifest)
        (tmp / CARD).write_text(card, encoding="utf-8")
        files[CARD] = {"bytes": (tmp / CARD).stat().st_size, "sha256": file_sha256(tmp / CARD)}
        manifest["files"] = files
        staged.manifest = manifest  # written last: its presence marks the directory complete
    return manifest


def read_manifest(path: str | Path) -> dict[str, Any]:
    """The parsed ``manifest.json`` of a dataset directory; :class:`IntegrityError` (a ``ValueError``, so the CLI
    prints one line) if the directory is missing, is not a dataset, or its manifest is unreadable."""
    path = Path(path)
    if not path.exists():
        leftovers = (
            sorted(p.name for p in path.parent.glob(f".{path.name}.old-*")) if path.parent.exists() else []
        )
        hint = f"; an interrupted save left the previous dataset at {leftovers[0]!r}" if leftovers else ""
        raise IntegrityError(f"dataset: {str(path)!r} does not exist{hint}")
    if not path.is_dir():
        raise IntegrityError(f"dataset: {str(path)!r} is not a directory")
    mpath = path / MANIFEST
    if not mpath.is_file():
        raise IntegrityError(
            f"dataset: {str(path)!r} is incomplete: no {MANIFEST} (the save did not finish, or this is not an "
            "mmots dataset); collect it again"
        )
    try:
        manifest = json.loads(mpath.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise IntegrityError(f"dataset: {str(mpath)!r} is unreadable: {e}") from e
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise IntegrityError(f"dataset: {str(mpath)!r} is not an mmots dataset manifest")
    return manifest


def load_dataset(path: str | Path, *, verify: bool = True) -> datasets.Dataset:
    """Load a dataset directory as a ``datasets.Dataset`` in numpy format, after checking it.

    With ``verify`` (the default) every file listed in the manifest must exist with its size and SHA-256,
    the table must pass :func:`mmots.data.integrity.check_dataset` against the manifest, and its canonical
    content hash must equal ``manifest["content_sha256"]``. Without it only the manifest, the file list and
    the sizes are checked. Raises :class:`IntegrityError` (a ``ValueError``) with the reason otherwise.
    """
    path = Path(path)
    manifest = read_manifest(path)
    if manifest.get("schema_version") != SCHEMA_VERSION:
        raise IntegrityError(
            f"dataset: schema_version {manifest.get('schema_version')!r} of {str(path)!r} is not the supported "
            f"{SCHEMA_VERSION}; collect it again with this version of mmots"
        )
    files = manifest.get("files")
    if not isinstance(files, dict) or not files:
        raise IntegrityError(f"dataset: the manifest of {str(path)!r} lists no files")
    for rel, info in files.items():
        p = path / rel
        if not p.is_file():
            hint = rebuild_hint(path, manifest) if not table_files_present(path, manifest) else ""
            raise IntegrityError(f"dataset: {str(path)!r} is incomplete: {rel} is missing{hint}")
        size = p.stat().st_size
        if size != info["bytes"]:
            raise IntegrityError(
                f"dataset: {rel} in {str(path)!r} is corrupt: {size} bytes, manifest says {info['bytes']}"
            )
        if verify and file_sha256(p) != info["sha256"]:
            raise IntegrityError(
                f"dataset: {rel} in {str(path)!r} is corrupt: its SHA-256 differs from the manifest"
            )
    try:
        ds = datasets.load_from_disk(str(path))
    except Exception as e:  # datasets raises many types for a broken directory; all mean "unreadable"
        raise IntegrityError(
            f"dataset: {str(path)!r} cannot be read by datasets: {type(e).__name__}: {e}"
        ) from e
    if not isinstance(ds, datasets.Dataset):
        raise IntegrityError(f"dataset: {str(path)!r} holds a {type(ds).__name__}, expected a single Dataset")
    if verify:
        check_dataset(ds, manifest)
        check_statistics(ds, manifest, str(path / "manifest.json"))
        digest = content_sha256(ds)
        if digest != manifest.get("content_sha256"):
            raise IntegrityError(
                f"dataset: the content SHA-256 of {str(path)!r} is {digest}, the manifest says "
                f"{manifest.get('content_sha256')}"
            )
    elif len(ds) != manifest.get("rows"):
        raise IntegrityError(f"rows: the table has {len(ds)}, the manifest says {manifest.get('rows')}")
    return ds.with_format("numpy")


def table_files_present(path: str | Path, manifest: Mapping[str, Any]) -> bool:
    """Whether the Arrow shards the manifest lists are all in ``path`` (a committed dataset may hold only its
    manifest and card: its table is then rebuilt by :func:`rebuild_command`)."""
    return all((Path(path) / rel).is_file() for rel in manifest.get("files", {}) if rel.endswith(".arrow"))


def collect_command(config: Mapping[str, Any], out: str | Path, *, policies: str | None = None) -> str:
    """The canonical ``mmots collect ...`` command line of a collection config (a
    :meth:`~mmots.data.config.CollectConfig.to_dict` or a manifest's ``config``), writing to ``out``;
    ``policies`` replaces the config's stage-1 run directory (the same policy files elsewhere)."""
    parts = ["mmots", "collect"]
    run = policies if policies is not None else config.get("policies")
    if run is not None:
        parts += ["--policies", str(run)]
    parts += ["--out", str(out), "--episodes", str(config["episodes"]), "--mode", str(config["mode"])]
    parts += ["--seed", str(config["seed"]), "--tiers", *config["tiers"]]
    if config.get("arena"):
        parts += ["--arena", *(f"{k}={json.dumps(v)}" for k, v in config["arena"].items())]
    if config.get("evader"):
        parts += ["--evader", str(config["evader"])]
    if config.get("evaders"):
        parts += ["--evaders", *config["evaders"]]
    parts += ["--batch-episodes", str(config.get("batch_episodes", 8))]
    if config.get("stochastic"):
        parts.append("--stochastic")
    return shlex.join(parts)


def _same_files(folder: Path, files: Mapping[str, str]) -> bool:
    return bool(files) and all(
        (folder / rel).is_file() and file_sha256(folder / rel) == digest for rel, digest in files.items()
    )


def find_policies(path: str | Path, manifest: Mapping[str, Any]) -> str | None:
    """The stage-1 run directory whose ``best/`` holds the policy files a dataset was collected with: the
    recorded ``config.policies`` when it still holds them, else a ``models/*`` folder beside one of the
    dataset's parent folders (``results/models/`` for ``results/datasets/*``) with the same SHA-256s;
    ``None`` when none does (or the dataset used no stage-1 run)."""
    recorded = manifest.get("config", {}).get("policies")
    if recorded is None:
        return None
    wanted = [
        p["files"]
        for p in manifest.get("policies", {}).values()
        if isinstance(p, dict) and p.get("name") == "sac" and p.get("files")
    ]
    if not wanted:
        return str(recorded)
    candidates = [Path(recorded)]
    for parent in Path(path).resolve().parents[:4]:
        if (parent / "models").is_dir():
            candidates += sorted(p for p in (parent / "models").iterdir() if (p / "best").is_dir())
    for run in candidates:
        if _same_files(run / "best", wanted[0]):
            try:
                return str(run.resolve().relative_to(Path.cwd().resolve()))
            except ValueError:
                return str(run)
    return None


def rebuild_out(path: str | Path) -> str:
    """Where :func:`rebuild_command` writes by default: ``runs/datasets/<the path after 'datasets/'>``
    (a fresh folder: the committed one is left as it is), else ``<path>-rebuilt``."""
    parts = Path(path).parts
    if "datasets" in parts[:-1]:
        i = len(parts) - 1 - parts[::-1].index("datasets")
        return str(Path("runs", "datasets", *parts[i + 1 :]))
    return f"{str(path).rstrip('/')}-rebuilt"


def rebuild_command(
    path: str | Path, manifest: Mapping[str, Any] | None = None, out: str | None = None
) -> str:
    """The one ``mmots collect`` command that rebuilds the table of the dataset at ``path`` to the same
    content SHA-256 (the manifest holds the collection config and the SHA-256 of the policy files flown),
    writing to ``out`` (default :func:`rebuild_out`). Seeded collection is bit-identical where numpy and torch
    run the same floating-point kernels; on a CPU whose float64 ``arctan2``/``cos``/``sin`` or matmul
    kernels round otherwise, long episodes drift apart and the hash differs. ``ValueError`` when the stage-1 policy files it was
    collected with are nowhere to be found."""
    manifest = read_manifest(path) if manifest is None else manifest
    config = manifest.get("config")
    if not isinstance(config, dict):
        raise IntegrityError(f"dataset: the manifest of {str(path)!r} holds no collection config")
    policies = find_policies(path, manifest)
    if config.get("policies") is not None and policies is None:
        raise IntegrityError(
            f"dataset: the stage-1 policies of {str(path)!r} ({config['policies']}) are not there and no "
            "models/*/best folder beside it holds the same files; rebuild the stage-1 run first"
        )
    return collect_command(config, out or rebuild_out(path), policies=policies)


def rebuild_hint(path: str | Path, manifest: Mapping[str, Any]) -> str:
    """``"; rebuild it ... with: CMD"`` for an error message, or ``""`` when no command can rebuild it."""
    try:
        cmd = rebuild_command(path, manifest)
    except (ValueError, KeyError, TypeError):
        return ""
    return (
        f"; its table is not committed: rebuild it with `{cmd}` and use that --out folder (its manifest's "
        f"recipe: content SHA-256 {manifest.get('content_sha256')} where numpy and torch run the same "
        "floating-point kernels as the machine that made it)"
    )


def select_rows(
    ds: datasets.Dataset, *, role: str | None = None, tier: str | None = None
) -> datasets.Dataset:
    """Rows with the given ``role`` / ``tier``, selected in memory (no cache file inside the dataset directory)."""
    keep = np.ones(len(ds), dtype=bool)
    if role is not None:
        keep &= np.asarray(ds.with_format("numpy")["role"]) == role
    if tier is not None:
        keep &= np.asarray(ds.with_format("numpy")["tier"]) == tier
    return ds.select(np.flatnonzero(keep), keep_in_memory=True)
