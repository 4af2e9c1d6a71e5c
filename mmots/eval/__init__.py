"""Evaluation: the Table 2 grid, metrics with confidence intervals, tables and figures.

- :mod:`mmots.eval.protocol` — :class:`Protocol`: the seeded episodes every policy is flown on
  (the paper's Fig. 6 starts with per-episode jitter, or random starts; ``avoid``/``flee``/``static`` evader)
- :mod:`mmots.eval.grid` — :func:`evaluate_grid`: a policy over capture distance x team size, batched
  through :func:`mmots.rollout.run_episodes`, as a tidy table
- :mod:`mmots.eval.metrics` — Wilson 95 % intervals, per-cell metrics, mean ± std over pipeline seeds
- :mod:`mmots.eval.tables` — Table 2 as Markdown and CSV with the paper's numbers beside ours
- :mod:`mmots.eval.figures` — Figs. 4-8 as PNG

The pipeline that trains the policies and evaluates them all is :mod:`mmots.pipeline`, a layer above.

Command line: ``mmots evaluate --policy KIND:PATH ...``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mmots._lazy import lazy_exports

if TYPE_CHECKING:  # pragma: no cover
    from mmots.eval.grid import Grid, GridResult, evaluate_grid
    from mmots.eval.metrics import (
        CellMetrics,
        EpisodeOutcome,
        SeedSummary,
        cell_metrics,
        summarize_seeds,
        wilson_interval,
    )
    from mmots.eval.protocol import EpisodeSpec, Protocol
    from mmots.eval.tables import PAPER_TABLE2, table2_csv, table2_markdown, write_table2

_EXPORTS = {
    "Grid": "mmots.eval.grid",
    "GridResult": "mmots.eval.grid",
    "evaluate_grid": "mmots.eval.grid",
    "CellMetrics": "mmots.eval.metrics",
    "EpisodeOutcome": "mmots.eval.metrics",
    "SeedSummary": "mmots.eval.metrics",
    "cell_metrics": "mmots.eval.metrics",
    "summarize_seeds": "mmots.eval.metrics",
    "wilson_interval": "mmots.eval.metrics",
    "EpisodeSpec": "mmots.eval.protocol",
    "Protocol": "mmots.eval.protocol",
    "PAPER_TABLE2": "mmots.eval.tables",
    "table2_csv": "mmots.eval.tables",
    "table2_markdown": "mmots.eval.tables",
    "write_table2": "mmots.eval.tables",
}
__getattr__ = lazy_exports(__name__, _EXPORTS)

__all__ = [
    "PAPER_TABLE2",
    "CellMetrics",
    "EpisodeOutcome",
    "EpisodeSpec",
    "Grid",
    "GridResult",
    "Protocol",
    "SeedSummary",
    "cell_metrics",
    "evaluate_grid",
    "summarize_seeds",
    "table2_csv",
    "table2_markdown",
    "wilson_interval",
    "write_table2",
]


def register_builtins() -> None:
    """Register this package's policy kind ``default`` (``default[:SEED]``, the shipped flight; a string,
    imported on first use; called by :func:`mmots.registry.load_plugins`)."""
    from mmots.registry import POLICY_KINDS

    POLICY_KINDS.register_default("default", "mmots.eval.default_flight:DefaultFlight")
