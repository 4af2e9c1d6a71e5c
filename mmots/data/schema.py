"""The dataset schema: explicit ``datasets.Features``, one row per (episode, agent), and returns-to-go.

A row is one UAV's trajectory ``tau_i`` of the paper's eq. (19): for ``t = 0 .. T-1`` the observation
``s_t``, the action ``a_t`` that was applied (clipped to ``[-1, 1]``), the reward ``r_t`` that followed it and
the return-to-go ``R_t = sum_{t' >= t} r_t'`` (undiscounted, as in eq. 19), plus per-row metadata.

Every floating-point feature is declared ``float32`` here rather than inferred by ``datasets``, so that a
table built from float64 arrays (or from Python floats) has the same schema and the same content hash.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import datasets
import numpy as np
import pyarrow as pa

from mmots.data.config import TIERS as COLLECTION_TIERS

OBS_DIM = 28
ACT_DIM = 2
#: bump when a column is added, removed or changes meaning; stored in the manifest
SCHEMA_VERSION = 1
ROLES = ("pursuer", "evader")
TIERS = COLLECTION_TIERS  # the `tier` column takes the tiers a collection run knows

#: the table's features (``datasets.Features``), one row per (episode, agent)
FEATURES = datasets.Features(
    {
        "observations": datasets.Array2D(shape=(None, OBS_DIM), dtype="float32"),
        "actions": datasets.Array2D(shape=(None, ACT_DIM), dtype="float32"),
        "rewards": datasets.List(datasets.Value("float32")),
        "returns_to_go": datasets.List(datasets.Value("float32")),
        "timesteps": datasets.List(datasets.Value("int64")),
        "terminals": datasets.List(datasets.Value("bool")),
        "episode_id": datasets.Value("int64"),
        "agent_id": datasets.Value("string"),
        "role": datasets.Value("string"),
        "tier": datasets.Value("string"),
        "seed": datasets.Value("int64"),
        "captures": datasets.Value("int64"),
        "collided": datasets.Value("bool"),
        "truncated": datasets.Value("bool"),
        "length": datasets.Value("int64"),
        "episode_return": datasets.Value("float32"),
    }
)

#: column -> (shape, dtype, unit / meaning); the dataset card is generated from this table
COLUMNS: dict[str, tuple[str, str, str]] = {
    "observations": (
        "[T, 28]",
        "float32",
        "s_t in physical units: 24 lidar distances (m, beam k at heading + k*15 deg), distance to target (m), "
        "min lidar (m), heading (rad, [-pi, pi]), bearing to target relative to heading (rad, [-pi, pi])",
    ),
    "actions": (
        "[T, 2]",
        "float32",
        "a_t as applied (clipped to [-1, 1]): fractions of a_max = 5 m/s^2 and of the yaw-acceleration limit 3 rad/s^2",
    ),
    "rewards": ("[T]", "float32", "r_t received after a_t (eq. 22 for pursuers, eq. 23 for evaders)"),
    "returns_to_go": (
        "[T]",
        "float32",
        "R_t = sum of rewards from t to the end of the row (eq. 19, undiscounted)",
    ),
    "timesteps": ("[T]", "int64", "t = 0 .. T-1 (env steps of 0.5 s)"),
    "terminals": (
        "[T]",
        "bool",
        "True at a terminal step (collision, capture in game mode); False on truncation",
    ),
    "episode_id": ("[]", "int64", "0 .. n_episodes-1, contiguous; rows of one episode share it"),
    "agent_id": ("[]", "string", "pursuer_0.., evader_0.."),
    "role": ("[]", "string", "'pursuer' or 'evader'"),
    "tier": ("[]", "string", "'expert', 'medium' or 'random': which policy generated the pursuers' actions"),
    "seed": ("[]", "int64", "the env reset seed of the episode (replays it exactly)"),
    "captures": (
        "[]",
        "int64",
        "captures made by this UAV (pursuer) or suffered by it (evader) in the episode",
    ),
    "collided": ("[]", "bool", "this UAV collided (came within the 6 m safe distance)"),
    "truncated": ("[]", "bool", "the row ended by the time limit rather than by a terminal step"),
    "length": ("[]", "int64", "T, the number of steps of this row"),
    "episode_return": ("[]", "float32", "sum of rewards of this row (= returns_to_go[0])"),
}

_SEQ_DTYPES = {
    "observations": np.float32,
    "actions": np.float32,
    "rewards": np.float32,
    "returns_to_go": np.float32,
    "timesteps": np.int64,
    "terminals": np.bool_,
}
_SCALAR_DTYPES = {
    "episode_id": np.int64,
    "seed": np.int64,
    "captures": np.int64,
    "collided": np.bool_,
    "truncated": np.bool_,
    "length": np.int64,
    "episode_return": np.float32,
}
_STRING_COLUMNS = ("agent_id", "role", "tier")


def returns_to_go(rewards: np.ndarray | Sequence[float]) -> np.ndarray:
    """Exact undiscounted suffix sums ``R_t = sum_{t' >= t} r_t'`` of ``rewards [T]``, as ``float32 [T]``.

    Accumulated in float64 (exact for the integer-valued rewards of eq. 22/23 far beyond any episode
    length) and rounded once to float32, so ``R_t`` does not drift the way a float32 running sum would.
    """
    r = np.asarray(rewards, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(r)):
        raise ValueError("rewards: contains NaN or inf")
    return np.cumsum(r[::-1])[::-1].astype(np.float32)


def _as_seq(name: str, value: Any, shape_tail: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(value)
    if arr.ndim != 1 + len(shape_tail) or tuple(arr.shape[1:]) != shape_tail:
        want = "[T" + "".join(f", {d}" for d in shape_tail) + "]"
        raise ValueError(f"{name}: expected shape {want}, got {tuple(arr.shape)}")
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
    return np.ascontiguousarray(arr, dtype=_SEQ_DTYPES[name])


def make_row(
    *,
    observations: np.ndarray,
    actions: np.ndarray,
    rewards: np.ndarray,
    terminated: bool,
    truncated: bool,
    episode_id: int,
    agent_id: str,
    role: str,
    tier: str,
    seed: int,
    captures: int,
    collided: bool,
) -> dict[str, Any]:
    """One table row from one UAV's per-step arrays ``observations [T, 28]``, ``actions [T, 2]``, ``rewards [T]``.

    ``terminated`` marks the last step as terminal (collision, or the capture that ended a game episode);
    ``returns_to_go``, ``timesteps``, ``terminals``, ``length`` and ``episode_return`` are derived here.
    Raises ``ValueError`` naming the field on a wrong shape, a length mismatch, NaN/inf or a bad label.
    """
    obs = _as_seq("observations", observations, (OBS_DIM,))
    act = _as_seq("actions", actions, (ACT_DIM,))
    rew = _as_seq("rewards", rewards, ())
    T = len(obs)
    if T == 0:
        raise ValueError(f"observations: row {agent_id!r} of episode {episode_id} has no steps")
    for name, arr in (("actions", act), ("rewards", rew)):
        if len(arr) != T:
            raise ValueError(f"{name}: length {len(arr)} != observations length {T} (agent {agent_id!r})")
    if role not in ROLES:
        raise ValueError(f"role: expected one of {ROLES}, got {role!r}")
    if tier not in TIERS:
        raise ValueError(f"tier: expected one of {TIERS}, got {tier!r}")
    if int(episode_id) < 0:
        raise ValueError(f"episode_id: must be >= 0, got {episode_id}")
    if terminated and truncated:
        raise ValueError(
            f"truncated: row {agent_id!r} of episode {episode_id} is both terminated and truncated"
        )
    terminals = np.zeros(T, dtype=np.bool_)
    terminals[-1] = bool(terminated)
    rtg = returns_to_go(rew)
    return {
        "observations": obs,
        "actions": act,
        "rewards": rew,
        "returns_to_go": rtg,
        "timesteps": np.arange(T, dtype=np.int64),
        "terminals": terminals,
        "episode_id": int(episode_id),
        "agent_id": str(agent_id),
        "role": role,
        "tier": tier,
        "seed": int(seed),
        "captures": int(captures),
        "collided": bool(collided),
        "truncated": bool(truncated),
        "length": T,
        "episode_return": float(rtg[0]),
    }


def _arrow_chunk(rows: Sequence[Mapping[str, Any]]) -> pa.Table:
    """One Arrow table (the :data:`FEATURES` schema) from rows, built from flat numpy buffers."""
    schema = FEATURES.arrow_schema
    arrays = []
    for name in FEATURES:
        if name in _SEQ_DTYPES:
            dtype = _SEQ_DTYPES[name]
            parts: list[np.ndarray] = [np.asarray(r[name], dtype=dtype) for r in rows]
            lens = np.array([len(x) for x in parts], dtype=np.int64)
            offsets = pa.array(np.r_[0, np.cumsum(lens)].astype(np.int32))
            flat = pa.array(np.concatenate([x.reshape(-1) for x in parts]))
            if name in ("observations", "actions"):
                width = OBS_DIM if name == "observations" else ACT_DIM
                step_offsets = pa.array(np.arange(0, int(lens.sum()) * width + 1, width, dtype=np.int32))
                storage = pa.ListArray.from_arrays(offsets, pa.ListArray.from_arrays(step_offsets, flat))
                ext = schema.field(name).type
                arrays.append(pa.ExtensionArray.from_storage(ext, storage.cast(ext.storage_type)))
            else:
                arrays.append(pa.ListArray.from_arrays(offsets, flat).cast(schema.field(name).type))
        elif name in _SCALAR_DTYPES:
            values: np.ndarray = np.array([r[name] for r in rows], dtype=_SCALAR_DTYPES[name])
            arrays.append(pa.array(values, type=schema.field(name).type))
        else:
            arrays.append(pa.array([str(r[name]) for r in rows], type=pa.string()))
    return pa.Table.from_arrays(arrays, schema=schema)


def rows_to_dataset(rows: Iterable[Mapping[str, Any]], chunk_rows: int = 64) -> datasets.Dataset:
    """Build an in-memory ``datasets.Dataset`` with :data:`FEATURES` from rows made by :func:`make_row`.

    The Arrow columns are assembled directly from numpy buffers, ``chunk_rows`` rows per record batch
    (faster than ``Dataset.from_dict`` on long rows, and 32-bit offsets never overflow), in
    memory: never ``from_generator``, whose on-disk cache may hand back a stale table (a known trap of ``datasets``).
    """
    rows = list(rows)
    for i, row in enumerate(rows):
        missing = set(FEATURES) - set(row)
        if missing:
            raise ValueError(f"rows: row {i} is missing columns {sorted(missing)}")
    if not rows:
        return datasets.Dataset.from_dict({name: [] for name in FEATURES}, features=FEATURES)
    tables = [_arrow_chunk(rows[i : i + chunk_rows]) for i in range(0, len(rows), chunk_rows)]
    return datasets.Dataset(pa.concat_tables(tables))


def canonical_row(row: Mapping[str, Any]) -> dict[str, Any]:
    """``row`` with every value cast to its declared dtype (numpy arrays / numpy scalars / ``str``)."""
    out: dict[str, Any] = {}
    for name in FEATURES:
        v = row[name]
        if name in _SEQ_DTYPES:
            arr: np.ndarray = np.asarray(v, dtype=_SEQ_DTYPES[name])
            if name == "observations":
                arr = arr.reshape(-1, OBS_DIM)
            elif name == "actions":
                arr = arr.reshape(-1, ACT_DIM)
            out[name] = np.ascontiguousarray(arr)
        elif name in _SCALAR_DTYPES:
            out[name] = np.asarray(v, dtype=_SCALAR_DTYPES[name]).reshape(())
        else:
            out[name] = str(v)
    return out


def describe_features() -> str:
    """The schema as a Markdown table (column, shape, dtype, unit) for the dataset card."""
    lines = ["| column | shape | dtype | meaning (units) |", "| --- | --- | --- | --- |"]
    for name in FEATURES:
        shape, dtype, meaning = COLUMNS[name]
        lines.append(f"| `{name}` | `{shape}` | {dtype} | {meaning} |")
    return "\n".join(lines)
