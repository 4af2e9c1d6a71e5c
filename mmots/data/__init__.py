"""The offline dataset (stage 1 -> stage 2): collection, schema, save/load, integrity checks and hashing.

Quick start::

    from mmots.data import CollectConfig, collect_to_disk, load_dataset
    collect_to_disk(CollectConfig(policies="runs/sac", tiers=("expert", "random"), episodes=50), "data/ds")
    ds = load_dataset("data/ds")        # datasets.Dataset in numpy format, checked on load

One row per (episode, UAV) holding the trajectory tau_i of the paper's eq. (19); see
:mod:`mmots.data.schema` for the columns, :mod:`mmots.data.collect` for how rows are made and
:mod:`mmots.data.io` for the directory format (Arrow shards + ``README.md`` card + ``manifest.json``).
Names are imported lazily, so that reading a ``CollectConfig`` does not pay for ``datasets``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mmots._lazy import lazy_exports

if TYPE_CHECKING:  # the names as type checkers see them
    from mmots.data.collect import collect_to_disk
    from mmots.data.config import CollectConfig
    from mmots.data.hashing import content_sha256
    from mmots.data.integrity import IntegrityError, check_dataset
    from mmots.data.io import load_dataset, read_manifest, save_dataset, select_rows
    from mmots.data.schema import FEATURES, SCHEMA_VERSION, TIERS, make_row, returns_to_go, rows_to_dataset
    from mmots.data.stats import dataset_statistics

_EXPORTS = {
    "CollectConfig": "mmots.data.config",
    "collect_to_disk": "mmots.data.collect",
    "content_sha256": "mmots.data.hashing",
    "IntegrityError": "mmots.data.integrity",
    "check_dataset": "mmots.data.integrity",
    "load_dataset": "mmots.data.io",
    "read_manifest": "mmots.data.io",
    "save_dataset": "mmots.data.io",
    "select_rows": "mmots.data.io",
    "FEATURES": "mmots.data.schema",
    "SCHEMA_VERSION": "mmots.data.schema",
    "TIERS": "mmots.data.schema",
    "make_row": "mmots.data.schema",
    "returns_to_go": "mmots.data.schema",
    "rows_to_dataset": "mmots.data.schema",
    "dataset_statistics": "mmots.data.stats",
}
__getattr__ = lazy_exports(__name__, _EXPORTS)

__all__ = [
    "CollectConfig",
    "collect_to_disk",
    "FEATURES",
    "SCHEMA_VERSION",
    "TIERS",
    "IntegrityError",
    "check_dataset",
    "content_sha256",
    "dataset_statistics",
    "load_dataset",
    "make_row",
    "read_manifest",
    "returns_to_go",
    "rows_to_dataset",
    "save_dataset",
    "select_rows",
]
