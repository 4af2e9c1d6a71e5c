"""The one check of a saved directory against its ``manifest.json``, for every loader that reads one.

A stage-2 model (:func:`mmots.dt.model.verify_model_dir`), a team of them
(:func:`mmots.dt.team.verify_team_dir`) and a stage-1 policy set (:class:`mmots.marl.policy.SACExpertPolicy`)
each keep a ``manifest.json`` that lists SHA-256 hashes of their files, ``{name: sha256}``. Each loader
decides what a missing manifest means (a warning that the files are read unverified, or an error) and which
files the manifest must cover; :func:`load_manifest` and :func:`check_listed_files` do the rest, with one
wording of every error: a one-line ``ValueError`` that starts with the loader's ``what`` and names the file.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from mmots._fs import MANIFEST, bad_listed_file


def load_manifest(root: str | Path, what: str) -> dict[str, Any] | None:
    """The ``manifest.json`` of ``root`` as a dict, ``None`` when there is none; a ``ValueError`` naming the
    file when it is unreadable or not a JSON object."""
    mpath = Path(root) / MANIFEST
    if not mpath.is_file():
        return None
    try:
        manifest = json.loads(mpath.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise ValueError(f"{what}: {str(mpath)!r} is unreadable ({type(e).__name__}: {e})") from e
    if not isinstance(manifest, dict):
        raise ValueError(f"{what}: {str(mpath)!r} is not a JSON object")
    return manifest


def check_listed_files(
    root: str | Path, what: str, hashes: Any, required: Iterable[str] = (), *, key: str = "files"
) -> None:
    """Check ``hashes`` (the manifest's ``key`` entry) against the files under ``root``.

    ``ValueError`` naming the file when ``hashes`` is not an object of SHA-256 strings, leaves out a name of
    ``required``, or lists a file that is missing or whose SHA-256 differs.
    """
    root = Path(root)
    mpath = root / MANIFEST
    if not isinstance(hashes, dict) or not all(isinstance(v, str) for v in hashes.values()):
        raise ValueError(f"{what}: {str(mpath)!r}: {key} is not an object of SHA-256 strings")
    unlisted = [name for name in required if name not in hashes]
    if unlisted:
        raise ValueError(f"{what}: {str(mpath)!r} does not cover {unlisted[0]} (no SHA-256 under {key})")
    bad = bad_listed_file(root, hashes)
    if bad is not None:
        fp = root / bad[0]
        if bad[1] == "missing":
            raise ValueError(f"{what}: {str(fp)!r} is missing (listed in {MANIFEST})")
        raise ValueError(
            f"{what}: {str(fp)!r} is corrupt or was edited (its SHA-256 differs from {MANIFEST})"
        )
