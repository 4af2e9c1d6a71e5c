"""Summary statistics of a dataset table: observation normalisation for stage 2 and per-role / per-tier returns."""

from __future__ import annotations

from typing import Any

import datasets
import numpy as np

from mmots.data.schema import OBS_DIM


class _Moments:
    """Streaming float64 mean / variance over ``[n, d]`` blocks (Chan et al.'s pairwise update: no cancellation)."""

    def __init__(self, dim: int):
        self.n = 0
        self.mean = np.zeros(dim)
        self.m2 = np.zeros(dim)

    def add(self, x: np.ndarray) -> None:
        x = np.asarray(x, dtype=np.float64)
        nb = len(x)
        if nb == 0:
            return
        mb = x.mean(axis=0)
        m2b = ((x - mb) ** 2).sum(axis=0)
        n = self.n + nb
        delta = mb - self.mean
        self.mean = self.mean + delta * (nb / n)
        self.m2 = self.m2 + m2b + delta**2 * (self.n * nb / n)
        self.n = n

    def std(self) -> np.ndarray:
        return np.sqrt(self.m2 / max(self.n, 1))


def _summary(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"mean": None, "std": None, "min": None, "max": None}
    a = np.asarray(values, dtype=np.float64)
    return {"mean": float(a.mean()), "std": float(a.std()), "min": float(a.min()), "max": float(a.max())}


def dataset_statistics(ds: datasets.Dataset) -> dict[str, Any]:
    """Statistics stored in the manifest and shown on the dataset card.

    - ``obs_mean``/``obs_std`` ``[28]``: mean and population std of the observations over all *pursuer* steps
      (what stage 2 trains on), in the observations' physical units; std is not floored here.
    - ``max_return``: the highest pursuer ``episode_return`` (the return a Decision Transformer is prompted with).
    - ``by_role`` / ``by_tier`` (pursuers only): rows, steps, return mean/std/min/max, mean length, captures per
      row, the fraction of rows with a capture, and the collision rate.
    """
    moments = _Moments(OBS_DIM)
    groups: dict[str, dict[str, list]] = {}

    def group(key: str) -> dict[str, list]:
        return groups.setdefault(key, {"ret": [], "len": [], "cap": [], "col": []})

    for row in ds.with_format("numpy"):
        role = str(row["role"])
        keys = [f"role:{role}"]
        if role == "pursuer":
            moments.add(row["observations"])
            keys.append(f"tier:{row['tier']}")
        for key in keys:
            g = group(key)
            g["ret"].append(float(row["episode_return"]))
            g["len"].append(int(row["length"]))
            g["cap"].append(int(row["captures"]))
            g["col"].append(bool(row["collided"]))

    def describe(g: dict[str, list]) -> dict[str, Any]:
        return {
            "rows": len(g["ret"]),
            "steps": int(sum(g["len"])),
            "return": _summary(g["ret"]),
            "mean_length": float(np.mean(g["len"])),
            "captures_per_row": float(np.mean(g["cap"])),
            "capture_fraction": float(np.mean(np.asarray(g["cap"]) > 0)),
            "collision_rate": float(np.mean(g["col"])),
        }

    pursuer = groups.get("role:pursuer")
    return {
        "obs_mean": moments.mean.tolist() if moments.n else None,
        "obs_std": moments.std().tolist() if moments.n else None,
        "pursuer_steps": int(moments.n),
        "max_return": max(pursuer["ret"]) if pursuer else None,
        "by_role": {
            k.split(":", 1)[1]: describe(g) for k, g in sorted(groups.items()) if k.startswith("role:")
        },
        "by_tier": {
            k.split(":", 1)[1]: describe(g) for k, g in sorted(groups.items()) if k.startswith("tier:")
        },
    }
