"""The reproduce pipeline, above every stage: stage 1 -> dataset -> stage 2 (+BC) -> evaluation grid.

- :mod:`mmots.pipeline.run` — :class:`Profile` (``smoke``, ``quick``, ``full``) and :func:`reproduce`: the
  registered training stages (:data:`mmots.registry.PIPELINE_STAGES`) for every pipeline seed, then the
  grid for every pipeline policy (:data:`mmots.registry.PIPELINE_POLICIES`), then the tables, figures
  and ``run.json``
- :mod:`mmots.pipeline.stages` — cached, resumable stages: a stage runs once per configuration hash

Command line: ``mmots reproduce --profile quick --out DIR``. Names are imported on first use, so that
registering the pipeline's stages (:func:`register_builtins`) does not import the stages' libraries.
"""

from __future__ import annotations

from operator import methodcaller
from typing import TYPE_CHECKING

from mmots._lazy import lazy_exports

if TYPE_CHECKING:  # pragma: no cover
    from mmots.pipeline.run import PROFILES, Profile, ReproduceResult, get_profile, reproduce
    from mmots.pipeline.stages import StageRun, load_stage, run_stage

_EXPORTS = {
    "PROFILES": "mmots.pipeline.run",
    "Profile": "mmots.pipeline.run",
    "ReproduceResult": "mmots.pipeline.run",
    "get_profile": "mmots.pipeline.run",
    "reproduce": "mmots.pipeline.run",
    "StageRun": "mmots.pipeline.stages",
    "load_stage": "mmots.pipeline.stages",
    "run_stage": "mmots.pipeline.stages",
}
__getattr__ = lazy_exports(__name__, _EXPORTS)

__all__ = [
    "PROFILES",
    "Profile",
    "ReproduceResult",
    "StageRun",
    "get_profile",
    "load_stage",
    "register_builtins",
    "reproduce",
    "run_stage",
]


def register_builtins() -> None:
    """Register the pipeline's training stages and the policies it evaluates (strings, imported when a stage
    runs; called by :func:`mmots.registry.load_plugins`)."""
    from mmots.registry import PIPELINE_POLICIES, PIPELINE_STAGES, PipelinePolicy, PipelineStage

    def stage(
        name: str, fn: str, inputs: tuple[str, ...], options: methodcaller, arena: bool = False
    ) -> None:
        PIPELINE_STAGES.register_default(name, PipelineStage(fn, inputs, options, arena))

    # registration order is the order of the stages within a level of the stage graph
    stage("sac", "mmots.pipeline.run:stage_sac", (), methodcaller("options", "sac"), arena=True)
    stage("data", "mmots.pipeline.run:stage_data", ("sac",), methodcaller("options", "data"), arena=True)
    stage("dt", "mmots.pipeline.run:stage_dt", ("data",), methodcaller("options", "dt"))
    stage("bc", "mmots.pipeline.run:stage_bc", ("data",), methodcaller("options", "bc"))
    stage(
        "team_data", "mmots.pipeline.run:stage_team_data", ("sac",), methodcaller("team_options"), arena=True
    )
    stage("team_dt", "mmots.pipeline.run:stage_team_dt", ("team_data",), methodcaller("options", "dt"))
    stage("team_bc", "mmots.pipeline.run:stage_team_bc", ("team_data",), methodcaller("options", "bc"))
    stage("team_bc10", "mmots.pipeline.run:stage_team_bc", ("team_data",), methodcaller("options", "bc10"))

    def policy(name: str, label: str, spec: str, stage: str | None = None) -> None:
        PIPELINE_POLICIES.register_default(name, PipelinePolicy(label, spec, stage))

    # registration order is the column order of the tables
    policy("default", "default", "radar:team:{artefact}", "team_dt")
    policy("dt-team", "MAIDT", "team:{artefact}", "team_dt")
    policy("bc-team", "BC", "team:{artefact}", "team_bc")
    policy("bc10-team", "10 % BC", "team:{artefact}", "team_bc10")
    policy("dt", "MAIDT, paper-literal", "dt:{artefact}", "dt")
    policy("bc", "BC, paper-literal", "bc:{artefact}", "bc")
    policy("sac", "SAC experts", "sac:{artefact}", "sac")
    policy("scripted", "scripted", "scripted")
    policy("scripted-detour", "scripted, detours", "scripted-detour")
    # the default MAIDT and the experts behind the collision shield (mmots.safety; the cluttered rows)
    policy("dt-team-shielded", "MAIDT + shield", "shielded:team:{artefact}", "team_dt")
    policy("sac-shielded", "SAC experts + shield", "shielded:sac:{artefact}", "sac")
