"""Cached, resumable pipeline stages: a stage runs once per configuration and is reused afterwards.

A stage is a function ``fn(config, work_dir) -> artefact_dir``. :func:`run_stage` gives it a directory
named after a hash of ``(stage name, config)`` and runs it at most once:

- ``ROOT/<name>-<hash>/`` with ``stage.json`` inside is a finished stage: it is reused, not recomputed.
- ``ROOT/<name>-<hash>.partial/`` is the working directory while it runs. It survives an interruption, so a
  stage that can resume (stage-1 checkpoints, for instance) continues from what it had saved there.
- When ``fn`` returns, ``stage.json`` (config, artefact path, wall-clock, and the SHA-256 of every file of
  the stage) is written into the working directory last and the directory is renamed into place, so a
  finished stage is never half-written; before it is reused every file is checked against those hashes
  (:func:`verify_stage`), so an edited number is refused, never published.

A downstream stage puts the hash of its inputs into its own ``config`` (see :meth:`StageRun.key`), so
changing stage 1 reruns everything after it and nothing before it.

Two processes may run the same stage at once (two runs into one output directory, two sweeps sharing
stages): a file lock per stage, ``ROOT/<name>-<hash>.lock`` (the ``filelock`` library), lets one of them
compute it while the other waits and then reuses it. It is an OS lock (``flock``) that dies with its process,
so a killed run (or a Ray worker killed mid-stage and retried) leaves nothing to clean up. On a cluster,
``ROOT`` must be on a file system whose locks every node sees (a local disk, or NFS with locking).
"""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from filelock import FileLock, Timeout

from mmots._fs import MANIFEST, atomic_write_json, config_hash, release_locks, replace_dir, tree_sha256

StageFn = Callable[[Mapping[str, Any], Path], "Path | str | None"]


def input_dir(config: Mapping[str, Any], name: str) -> Path:
    """The artefact directory of input stage ``name`` in a stage function's ``config`` (its ``inputs``)."""
    return Path(config["inputs"][name])


_MARKER = "stage.json"

#: the environment variable naming the machine a stage runs on (``stage.json``'s ``node``; the Ray backend
#: sets it in its workers to the Ray node id); unset, the host name
NODE_ENV = "MMOTS_STAGE_NODE"


def current_node() -> str:
    """Where a stage computed now runs: ``$MMOTS_STAGE_NODE`` or the host name."""
    return os.environ.get(NODE_ENV) or platform.node()


@dataclass(frozen=True)
class StageRun:
    """A finished stage: where its artefact is and whether this call computed it."""

    name: str
    key: str  #: the configuration hash (part of the directory name)
    root: Path  #: ``ROOT/<name>-<key>``
    artefact: Path  #: the directory the stage function returned (``root`` or inside it)
    cached: bool  #: True when it was reused from an earlier run
    seconds: float  #: wall-clock of the run that computed it (s)
    node: str = ""  #: where it was computed (:func:`current_node`; empty when its stage.json names none)


def stage_dir(root: str | Path, name: str, config: Mapping[str, Any]) -> tuple[str, Path]:
    """The hash of ``(name, config)`` and the directory where that stage's artefact lives."""
    key = config_hash({"stage": name, "config": config})
    return key, Path(root) / f"{name}-{key}"


def _stage_files(work: Path) -> dict[str, str]:
    """``{relative path: sha256}`` of every file of a stage directory but its ``stage.json``."""
    return {k: v for k, v in tree_sha256(work).items() if k != _MARKER}


def verify_stage(final: Path, meta: Mapping[str, Any]) -> None:
    """Check a finished stage directory against the SHA-256 of every file that its ``stage.json`` lists
    (``files``): a changed, missing or added file raises ``ValueError`` naming the file, before the stage's
    output is reused or published. Also checks the fields :func:`load_stage` reads."""
    where = str(final / _MARKER)
    files = meta.get("files")
    if not isinstance(files, dict) or not all(isinstance(v, str) for v in files.values()):
        raise ValueError(f"stage: {where!r} has no valid files (the SHA-256 of the stage's files)")
    for field, kind in (("artefact", str), ("seconds", (int, float))):
        if not isinstance(meta.get(field), kind) or isinstance(meta.get(field), bool):
            raise ValueError(f"stage: {where!r} has an invalid {field} ({meta.get(field)!r})")
    artefact = (final / str(meta["artefact"])).resolve()
    if not artefact.is_relative_to(final.resolve()):
        raise ValueError(f"stage: {where!r} has an artefact outside the stage ({meta['artefact']!r})")
    found = _stage_files(final)
    for rel in sorted(set(files) | set(found)):
        if rel not in found:
            problem = "is missing"
        elif rel not in files:
            problem = "was added after the stage finished"
        elif found[rel] != files[rel]:
            problem = "does not match the SHA-256 its stage.json records"
        else:
            continue
        raise ValueError(
            f"stage: {str(final / rel)!r} {problem}; remove {str(final)!r} to compute the stage again"
        )


def load_stage(root: str | Path, name: str, config: Mapping[str, Any]) -> StageRun | None:
    """The finished stage for ``(name, config)`` under ``root``, or ``None`` if it has not finished.

    A finished stage is verified first (:func:`verify_stage`): a file changed since it finished raises
    ``ValueError`` naming the file. A stage finished by an older mmots, whose ``stage.json`` lists no hashes,
    is reused only when its artefact carries a manifest of its own (which the artefact's loader verifies);
    one without (an evaluation's ``cells.json``) counts as unfinished and is computed again.
    """
    key, final = stage_dir(root, name, config)
    marker = final / _MARKER
    if not marker.is_file():
        return None
    try:
        meta = json.loads(marker.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, ValueError) as e:
        raise ValueError(f"stage: {str(marker)!r} is not valid JSON ({e})") from None
    if not isinstance(meta, dict):
        raise ValueError(f"stage: {str(marker)!r} is not a JSON object")
    if "files" not in meta and isinstance(meta.get("artefact"), str):  # finished before the hashes
        if not (final / meta["artefact"] / MANIFEST).is_file():
            return None
        meta = {**meta, "files": _stage_files(final)}
    verify_stage(final, meta)
    return StageRun(
        name, key, final, final / meta["artefact"], True, float(meta["seconds"]), str(meta.get("node", ""))
    )


def run_stage(
    root: str | Path,
    name: str,
    config: Mapping[str, Any],
    fn: StageFn,
    *,
    log: Callable[[str], None] | None = None,
    label: str | None = None,
) -> StageRun:
    """Run stage ``name`` with ``config`` unless its finished artefact exists; return where it is.

    ``config`` must be JSON-serialisable: it is the cache key and is saved in ``stage.json``. ``label``
    names the stage in ``log`` lines (``eval dt vs avoid, seed 0``; default ``name``); it is not hashed.
    """
    label = label or name
    done = load_stage(root, name, config)
    if done is not None:
        if log:
            log(f"{label}: cached ({done.root.name})")
        return done
    key, final = stage_dir(root, name, config)
    final.parent.mkdir(parents=True, exist_ok=True)
    lock = FileLock(final.with_name(final.name + ".lock"))
    try:
        lock.acquire(timeout=0)
    except Timeout:
        if log:
            log(f"{label}: waiting for another process running it ({final.name})")
        lock.acquire()
    try:
        done = load_stage(root, name, config)  # the other process may have finished it meanwhile
        if done is not None:
            if log:
                log(f"{label}: cached ({done.root.name})")
            return done
        return _compute(name, key, final, config, fn, log, label)
    finally:
        lock.release()


def _compute(
    name: str,
    key: str,
    final: Path,
    config: Mapping[str, Any],
    fn: StageFn,
    log: Callable[[str], None] | None,
    label: str,
) -> StageRun:
    """Run ``fn`` in ``<final>.partial`` and commit it as ``final`` (the caller holds the stage's lock)."""
    work = final.with_name(final.name + ".partial")
    work.mkdir(parents=True, exist_ok=True)
    if log:
        log(f"{label}: running ({final.name})")
    t0 = time.perf_counter()
    out = fn(config, work)
    seconds = time.perf_counter() - t0
    artefact = Path(out) if out is not None else work
    try:
        rel = artefact.resolve().relative_to(work.resolve())
    except ValueError as e:
        raise ValueError(
            f"{name}: the stage returned {artefact}, which is not inside its directory {work}"
        ) from e
    node = current_node()
    release_locks(under=work)  # the outputs the stage claimed inside its directory are finished
    atomic_write_json(
        work / _MARKER,
        {
            "stage": name,
            "key": key,
            "config": config,
            "artefact": str(rel),
            "seconds": seconds,
            "node": node,
            "files": _stage_files(work),  # verified before the stage is reused (load_stage)
        },
    )
    replace_dir(work, final)  # replaces a directory a broken run left without its stage.json
    return StageRun(name, key, final, final / rel, False, seconds, node)
