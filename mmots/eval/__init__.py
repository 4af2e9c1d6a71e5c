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
