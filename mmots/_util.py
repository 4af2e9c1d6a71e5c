"""Small helpers shared by the stages: library versions for manifests, thread limits, stale-run detection."""

from __future__ import annotations

import contextlib
import os
import platform
from collections.abc import Iterator
from importlib import metadata

#: the libraries whose versions shape every artefact (written into manifests and run.json)
LIBRARIES = (
    "mmots",
    "numpy",
    "numba",
    "pymunk",
    "gymnasium",
    "pettingzoo",
    "stable-baselines3",
    "torch",
    "transformers",
    "datasets",
    "pyarrow",
    "matplotlib",
)


def library_versions() -> dict[str, str]:
    """Versions of Python and of :data:`LIBRARIES` (read from package metadata, nothing is imported)."""
    out = {"python": platform.python_version()}
    for name in LIBRARIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


@contextlib.contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """Set torch's intra-op threads to ``n`` inside the block and restore them after (``None``: leave them)."""
    if n is None:
        yield
        return
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def pid_alive(pid: int) -> bool:
    """Whether a process with this id exists (used to tell a killed run's leftovers from a live one's)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
