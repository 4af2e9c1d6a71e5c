"""Small helpers shared by the stages: library versions for manifests and the one place torch threads are set."""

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


def set_torch_threads(n: int | None) -> int | None:
    """Set torch's intra-op threads to ``n`` (``None``: leave them); returns the number before (``None``: untouched).

    The one place mmots sets torch threads: stage 1, collection, stage 2, evaluation, the pipeline and the
    benchmarks all run one thread per process by default (small networks on 2 shared cores run fastest so,
    see the ``torch_threads`` field of each stage's config). ``ValueError`` unless ``n`` is ``None`` or an
    integer >= 1. torch is imported only when ``n`` is given.
    """
    if n is None:
        return None
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ValueError(f"torch_threads: expected an integer >= 1, got {n!r}")
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(n)
    return before


@contextlib.contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """:func:`set_torch_threads` inside the block, restored after it (``None``: leave them as they are)."""
    before = set_torch_threads(n)
    try:
        yield
    finally:
        if before is not None:
            set_torch_threads(before)


def one_thread_per_worker() -> None:
    """A process pool's ``initializer``: one OpenMP/MKL thread per worker (two workers with two threads each
    would thrash two cores). It takes effect because a worker imports torch only after it runs, if at all."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
