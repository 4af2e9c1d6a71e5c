"""The reproduce pipeline, above every stage: stage 1 -> dataset -> stage 2 (+BC) -> evaluation grid.

- :mod:`mmots.pipeline.profiles` — :class:`Profile` and the presets (``smoke``, ``quick``, ``full``, ...)
- :mod:`mmots.pipeline.stages` — one module per stage (``sac``, ``data``, ``dt``/``bc``, the team stages,
  ``eval``), registered in :data:`mmots.registry.PIPELINE_STAGES` by that package
- :mod:`mmots.pipeline.cache` — cached, resumable stages: a stage runs once per configuration hash
- :mod:`mmots.pipeline.scheduler` — the stage graph, the cache keys, the jobs run as their inputs finish
- :mod:`mmots.pipeline.backends` — where the jobs run (local processes, Ray)
- :mod:`mmots.pipeline.run` — :func:`reproduce`: the stages of every seed, then the grid of every policy
- :mod:`mmots.pipeline.report` — the tables, figures, ``report.html`` and ``run.json`` of a run
- :mod:`mmots.pipeline.sweep` — the pipeline over a cross product of profile settings

Command line: ``mmots reproduce --profile quick --out DIR``. Names are imported on first use.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mmots._lazy import lazy_exports

if TYPE_CHECKING:  # pragma: no cover
    from mmots.pipeline.cache import StageRun, load_stage, run_stage
    from mmots.pipeline.profiles import PROFILES, Profile, get_profile
    from mmots.pipeline.run import ReproduceResult, reproduce

_EXPORTS = {
    "PROFILES": "mmots.pipeline.profiles",
    "Profile": "mmots.pipeline.profiles",
    "get_profile": "mmots.pipeline.profiles",
    "ReproduceResult": "mmots.pipeline.run",
    "reproduce": "mmots.pipeline.run",
    "StageRun": "mmots.pipeline.cache",
    "load_stage": "mmots.pipeline.cache",
    "run_stage": "mmots.pipeline.cache",
}
__getattr__ = lazy_exports(__name__, _EXPORTS)

__all__ = [
    "PROFILES",
    "Profile",
    "ReproduceResult",
    "StageRun",
    "get_profile",
    "load_stage",
    "reproduce",
    "run_stage",
]
