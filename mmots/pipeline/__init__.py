"""The reproduce pipeline, above every stage: stage 1 -> dataset -> stage 2 (+BC) -> evaluation grid.

- :mod:`mmots.pipeline.run` — :class:`Profile` (``smoke``, ``quick``, ``full``) and :func:`reproduce`: the
  registered training stages (:data:`mmots.registry.PIPELINE_STAGES`) for every pipeline seed, then the
  grid for every pipeline policy (:data:`mmots.registry.PIPELINE_POLICIES`), then the tables, figures
  and ``run.json``
- :mod:`mmots.pipeline.stages` — cached, resumable stages: a stage runs once per configuration hash

Command line: ``mmots reproduce --profile quick --out DIR``.
"""

from mmots.pipeline.run import PROFILES, Profile, ReproduceResult, get_profile, reproduce
from mmots.pipeline.stages import StageRun, load_stage, run_stage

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
