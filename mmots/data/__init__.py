"""The offline dataset (stage 1 -> stage 2): collection, schema, save/load, integrity checks and hashing.

Quick start::

    from mmots.data import CollectConfig, collect_to_disk, load_dataset
    collect_to_disk(CollectConfig(policies="runs/sac", tiers=("expert", "random"), episodes=50), "data/ds")
    ds = load_dataset("data/ds")        # datasets.Dataset in numpy format, checked on load

One row per (episode, UAV) holding the trajectory tau_i of the paper's eq. (19); see
:mod:`mmots.data.schema` for the columns, :mod:`mmots.data.collect` for how rows are made and
:mod:`mmots.data.io` for the directory format (Arrow shards + ``README.md`` card + ``manifest.json``).
"""

from mmots.data.collect import CollectConfig, collect_to_disk  # not `collect`: it would shadow the module
from mmots.data.hashing import content_sha256
from mmots.data.integrity import IntegrityError, check_dataset
from mmots.data.io import load_dataset, read_manifest, save_dataset, select_rows
from mmots.data.schema import FEATURES, SCHEMA_VERSION, TIERS, make_row, returns_to_go, rows_to_dataset
from mmots.data.stats import dataset_statistics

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
