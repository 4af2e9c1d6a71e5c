"""Measurements of stage-2 levers that are not pipeline stages: the target-return sweep.

A Decision Transformer is prompted with a target return (by default the highest episode return of the table
it was trained on, ``DTConfig.target_return``). :func:`target_return_sweep` flies one saved model (``dt:DIR``
or a per-team-size ``team:DIR``) with the target scaled by each factor of ``scales`` over the same grid, so
success and collisions can be read against the target (``results/stage2_levers/stage2_levers.py`` draws the figure).
Scaling, rather than absolute targets, lets one sweep cover models whose tables have different highest
returns (the team sizes of a ``team:DIR``). Run it on episodes the evaluation never uses (a selection seed).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from mmots.eval.grid import Grid, evaluate_grid


def target_return_sweep(
    spec: str,
    grid: Grid,
    scales: Sequence[float],
    *,
    name: str | None = None,
    pipeline_seed: int = 0,
    progress: bool = False,
) -> list[dict[str, Any]]:
    """The grid rows of ``spec`` flown with its target return times each of ``scales``.

    One row per (scale, cell): the cell's :class:`~mmots.eval.metrics.CellMetrics` fields plus
    ``target_scale`` and ``target_return`` (the absolute target of the model that flew the cell, reward
    units). Every scale flies the same seeded episodes (``grid.protocol``).
    """
    from mmots.registry import load_policy

    if not scales:
        raise ValueError("scales: expected at least one target-return factor")
    for s in scales:
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not s > 0:
            raise ValueError(f"scales: expected factors > 0, got {s!r}")
    rows: list[dict[str, Any]] = []
    for scale in scales:
        policy = load_policy(spec, target_scale=float(scale))
        result = evaluate_grid(
            policy, grid, name=name or spec.partition(":")[0], pipeline_seed=pipeline_seed, progress=progress
        )
        for row in result.rows():
            n = int(row["n_pursuers"])
            member = policy.member(n) if hasattr(policy, "member") else policy
            target = float(getattr(member, "target_return", float("nan")))
            rows.append({"target_scale": float(scale), "target_return": target, **row})
    return rows
