"""Minari-style integrity checks of an mmots dataset table, run before every save and on every load.

Checked, row by row and across rows:

- the columns and their types are exactly :data:`mmots.data.schema.FEATURES`;
- every per-step column has the row's ``length`` ``T`` (observations ``[T, 28]``, actions ``[T, 2]``, ...);
- everything is finite and inside the spaces (actions in ``[-1, 1]``, observations inside the observation
  space recorded in the manifest);
- ``timesteps == 0 .. T-1``, only the last step may be terminal, a row is not both terminal and truncated;
- ``returns_to_go`` equals the exact suffix sums of ``rewards`` and ``episode_return == returns_to_go[0]``;
- episode ids are ``0 .. E-1``, contiguous and in order, each agent once per episode, one seed per episode;
- against the manifest: the row, episode and step counts (the sum of the lengths) agree, and
  (:func:`check_statistics`) the numbers stage 2 reads from it, ``obs_mean``/``obs_std``/``max_return``/
  ``pursuer_steps`` and ``statistics``, equal those recomputed from the table: the manifest hashes every
  file but itself, so an edited number would otherwise be trained on.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import datasets
import numpy as np

from mmots._fs import dumps_json
from mmots.data.schema import ACT_DIM, FEATURES, OBS_DIM, ROLES, TIERS, returns_to_go
from mmots.data.stats import dataset_statistics

#: the manifest entries :func:`check_statistics` recomputes (``statistics`` holds them all and more)
STATISTICS_FIELDS = ("obs_mean", "obs_std", "max_return", "pursuer_steps", "statistics")


class IntegrityError(ValueError):
    """A dataset table or directory is corrupt, incomplete or inconsistent with its manifest."""


def _bounds(
    manifest: Mapping[str, Any] | None, key: str, dim: int, default: float
) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` float64 ``[dim]`` of a space stored in the manifest (JSON ``null`` = unbounded)."""
    space = ((manifest or {}).get("spaces") or {}).get(key)
    if not space:
        return np.full(dim, -default), np.full(dim, default)
    low = np.array([-np.inf if v is None else v for v in space["low"]], dtype=np.float64)
    high = np.array([np.inf if v is None else v for v in space["high"]], dtype=np.float64)
    if low.shape != (dim,) or high.shape != (dim,):
        raise IntegrityError(f"manifest: spaces.{key} must have {dim} bounds, got {low.shape} / {high.shape}")
    return low, high


def check_row(row: Mapping[str, Any], index: int, obs_bounds=None, act_bounds=None) -> None:
    """Check one row (numpy values); raise :class:`IntegrityError` naming the row, its agent and the problem."""
    where = f"row {index} (episode {row.get('episode_id')}, {row.get('agent_id')})"
    T = int(row["length"])
    if T <= 0:
        raise IntegrityError(f"{where}: length must be > 0, got {T}")
    obs = np.asarray(row["observations"])
    act = np.asarray(row["actions"])
    if obs.shape != (T, OBS_DIM):
        raise IntegrityError(f"{where}: observations shape {obs.shape} != ({T}, {OBS_DIM})")
    if act.shape != (T, ACT_DIM):
        raise IntegrityError(f"{where}: actions shape {act.shape} != ({T}, {ACT_DIM})")
    for name in ("rewards", "returns_to_go", "timesteps", "terminals"):
        n = len(row[name])
        if n != T:
            raise IntegrityError(f"{where}: {name} has {n} steps, length says {T}")
    for name in ("observations", "actions", "rewards", "returns_to_go"):
        if not np.all(np.isfinite(row[name])):
            raise IntegrityError(f"{where}: {name} contains NaN or inf")
    lo, hi = act_bounds if act_bounds is not None else (-1.0, 1.0)
    if np.any(act < lo) or np.any(act > hi):
        raise IntegrityError(
            f"{where}: actions outside the action space [-1, 1] (min {act.min()}, max {act.max()})"
        )
    if obs_bounds is not None:
        lo, hi = obs_bounds
        bad = np.flatnonzero(np.any((obs < lo) | (obs > hi), axis=0))
        if bad.size:
            k = int(bad[0])
            raise IntegrityError(
                f"{where}: observations[:, {k}] outside the observation space [{lo[k]}, {hi[k]}] "
                f"(min {obs[:, k].min()}, max {obs[:, k].max()})"
            )
    if not np.array_equal(np.asarray(row["timesteps"]), np.arange(T)):
        raise IntegrityError(f"{where}: timesteps are not 0 .. {T - 1}")
    term = np.asarray(row["terminals"], dtype=bool)
    if term[:-1].any():
        raise IntegrityError(
            f"{where}: terminal flag before the last step (at t={int(np.flatnonzero(term)[0])})"
        )
    if term[-1] and bool(row["truncated"]):
        raise IntegrityError(f"{where}: both terminal and truncated")
    rtg = np.asarray(row["returns_to_go"], dtype=np.float32)
    if not np.array_equal(rtg, returns_to_go(row["rewards"])):
        t = int(np.flatnonzero(rtg != returns_to_go(row["rewards"]))[0])
        raise IntegrityError(f"{where}: returns_to_go[{t}] is not the suffix sum of the rewards")
    if np.float32(row["episode_return"]) != rtg[0]:
        raise IntegrityError(f"{where}: episode_return {row['episode_return']} != returns_to_go[0] {rtg[0]}")
    if str(row["role"]) not in ROLES:
        raise IntegrityError(f"{where}: role {row['role']!r} not in {ROLES}")
    if str(row["tier"]) not in TIERS:
        raise IntegrityError(f"{where}: tier {row['tier']!r} not in {TIERS}")


def check_dataset(ds: datasets.Dataset, manifest: Mapping[str, Any] | None = None) -> dict[str, int]:
    """Run every check of the module docstring; return ``{"rows", "episodes", "steps", "joint_steps"}``.

    ``manifest`` (the parsed ``manifest.json``) adds the space bounds and the expected counts.
    Raises :class:`IntegrityError` (a ``ValueError``) on the first problem found.
    """
    if dict(ds.features) != dict(FEATURES):
        got = {k: str(v) for k, v in ds.features.items()}
        raise IntegrityError(f"features: the table's schema does not match mmots.data.schema.FEATURES: {got}")
    obs_bounds = _bounds(manifest, "observation", OBS_DIM, np.inf)
    act_bounds = _bounds(manifest, "action", ACT_DIM, 1.0)
    steps = 0
    joint_steps = 0
    episodes = 0
    current = -1
    agents: set[str] = set()
    seed = None
    ep_len = 0
    for i, row in enumerate(ds.with_format("numpy")):
        check_row(row, i, obs_bounds, act_bounds)
        eid = int(row["episode_id"])
        if eid != current:
            if eid != current + 1:
                raise IntegrityError(
                    f"row {i}: episode_id {eid} follows {current}; ids must be 0 .. E-1, contiguous and in order"
                )
            joint_steps += ep_len
            current, agents, seed, ep_len = eid, set(), int(row["seed"]), 0
            episodes += 1
        agent = str(row["agent_id"])
        if agent in agents:
            raise IntegrityError(f"row {i}: agent {agent!r} appears twice in episode {eid}")
        agents.add(agent)
        if int(row["seed"]) != seed:
            raise IntegrityError(f"row {i}: episode {eid} has two seeds ({seed} and {int(row['seed'])})")
        steps += int(row["length"])
        ep_len = max(ep_len, int(row["length"]))
    joint_steps += ep_len
    counts = {"rows": len(ds), "episodes": episodes, "steps": steps, "joint_steps": joint_steps}
    if manifest is not None:
        for key, value in counts.items():
            if key in manifest and int(manifest[key]) != value:
                raise IntegrityError(f"{key}: the table has {value}, the manifest says {manifest[key]}")
    return counts


def _canonical(value: Any) -> str:
    return json.dumps(json.loads(dumps_json(value)), sort_keys=True)  # NaN reads back as NaN, equal as text


def check_statistics(ds: datasets.Dataset, manifest: Mapping[str, Any], where: str = "manifest.json") -> None:
    """:class:`IntegrityError` unless the manifest's :data:`STATISTICS_FIELDS` equal the table's own.

    The statistics are recomputed with :func:`mmots.data.stats.dataset_statistics` (what the writer stored)
    and compared as JSON text, so the stored floats must match to the last digit; ``where`` names the file.
    """
    stats = dataset_statistics(ds)
    for key in STATISTICS_FIELDS:
        got = stats if key == "statistics" else stats[key]
        if key not in manifest:
            raise IntegrityError(f"{where}: {key} is missing")
        if _canonical(manifest[key]) != _canonical(got):
            raise IntegrityError(
                f"{where}: {key} differs from the statistics of the table (recomputed); "
                "the manifest was edited or belongs to another table"
            )
