"""The helpers a script outside the package needs: torch threads, library versions, atomic text files and
SHA-256 of files and folders.

The benchmarks, the studies beside their results and the examples import these names from here, never from
the private modules that define them (``mmots._util``, ``mmots._fs``), so that those stay free to change.
Each is the same function the stages use:

- :func:`set_torch_threads` / :func:`torch_threads`: torch's intra-op threads for the whole process / for a
  block (the one place mmots sets them; one thread per process is what every stage runs by default);
- :func:`library_versions`: the versions of Python and of the libraries that shape an artefact, read from
  package metadata (what manifests and ``run.json`` record);
- :func:`atomic_write_text`: a text file written to a temporary sibling, fsync'd and renamed over the target,
  so that a reader never sees half of it;
- :func:`file_sha256` / :func:`tree_sha256`: the hex SHA-256 of one file / ``{relative path: SHA-256}`` of
  every file under a folder (what manifests hold).
"""

from __future__ import annotations

from mmots._fs import atomic_write_text, file_sha256, tree_sha256
from mmots._util import library_versions, set_torch_threads, torch_threads

__all__ = [
    "atomic_write_text",
    "file_sha256",
    "library_versions",
    "set_torch_threads",
    "torch_threads",
    "tree_sha256",
]
