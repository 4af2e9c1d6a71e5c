"""SHA-256 of a table's canonical content (files on disk: :func:`mmots._fs.file_sha256`).

The content hash identifies *what is in the table*, independent of how ``datasets`` stored it: it is not
the ``datasets`` cache fingerprint (which depends on the history of transforms and may be random), nor a
hash of the Arrow files (which depend on shard sizes and the library version). Every row, in table order,
contributes each column of :data:`mmots.data.schema.FEATURES` (in declaration order) as its name, its
dtype, its shape and its little-endian C-order bytes; strings as UTF-8 with a length prefix.
"""

from __future__ import annotations

import hashlib
import struct
from collections.abc import Iterable, Mapping
from typing import Any

import datasets
import numpy as np

from mmots.data.schema import FEATURES, SCHEMA_VERSION, canonical_row

_HEADER = f"mmots-dataset-content/v{SCHEMA_VERSION}".encode()


def _update_array(h: Any, arr: np.ndarray) -> None:
    arr = np.ascontiguousarray(arr)
    if arr.dtype.byteorder == ">":
        arr = arr.astype(arr.dtype.newbyteorder("<"))
    h.update(arr.dtype.str.encode())
    h.update(struct.pack("<B", arr.ndim))
    h.update(struct.pack(f"<{arr.ndim}q", *arr.shape))
    h.update(arr.tobytes())


def rows_sha256(rows: Iterable[Mapping[str, Any]]) -> str:
    """Hex SHA-256 of the canonical content of ``rows`` (dicts with every column of the schema)."""
    h = hashlib.sha256(_HEADER)
    n = 0
    for row in rows:
        c = canonical_row(row)
        h.update(b"\x1erow")
        for name in FEATURES:
            h.update(name.encode() + b"\x1f")
            v = c[name]
            if isinstance(v, str):
                b = v.encode("utf-8")
                h.update(struct.pack("<q", len(b)) + b)
            else:
                _update_array(h, v)
        n += 1
    h.update(struct.pack("<q", n))
    return h.hexdigest()


def content_sha256(ds: datasets.Dataset) -> str:
    """Hex SHA-256 of the canonical content of a table with the mmots schema (see the module docstring)."""
    missing = set(FEATURES) - set(ds.column_names)
    if missing:
        raise ValueError(f"dataset: missing columns {sorted(missing)}")
    return rows_sha256(ds.with_format("numpy"))
