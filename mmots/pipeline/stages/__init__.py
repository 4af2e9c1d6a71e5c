"""The stages of the reproduce pipeline, one module each, registered here (as Gymnasium's ``envs/__init__.py``
registers its environments): ``sac`` (:mod:`.sac`), ``data`` (:mod:`.data`), ``dt``/``bc`` (:mod:`.dt`),
``team_data``/``team_dt``/``team_bc``/``team_bc10`` (:mod:`.team`) and the evaluation stage (:mod:`.eval`),
with the pipeline policies that fly their artefacts (the columns of Table 2).

Each entry is a ``"pkg.module:function"`` string, imported only when the stage runs, so registering them
(:func:`register_builtins`, called by :func:`mmots.registry.load_plugins`) imports nothing of theirs.
"""

from __future__ import annotations

from operator import methodcaller


def register_builtins() -> None:
    """Register the pipeline's training stages and the policies it evaluates."""
    from mmots.registry import PIPELINE_POLICIES, PIPELINE_STAGES, PipelinePolicy, PipelineStage

    def stage(
        name: str, fn: str, inputs: tuple[str, ...], options: methodcaller, arena: bool = False
    ) -> None:
        PIPELINE_STAGES.register_default(name, PipelineStage(fn, inputs, options, arena))

    # registration order is the order of the stages within a level of the stage graph
    stage("sac", "mmots.pipeline.stages.sac:stage_sac", (), methodcaller("options", "sac"), arena=True)
    stage(
        "data", "mmots.pipeline.stages.data:stage_data", ("sac",), methodcaller("options", "data"), arena=True
    )
    stage("dt", "mmots.pipeline.stages.dt:stage_dt", ("data",), methodcaller("options", "dt"))
    stage("bc", "mmots.pipeline.stages.dt:stage_bc", ("data",), methodcaller("options", "bc"))
    stage(
        "team_data",
        "mmots.pipeline.stages.team:stage_team_data",
        ("sac",),
        methodcaller("team_options"),
        arena=True,
    )
    stage(
        "team_dt", "mmots.pipeline.stages.team:stage_team_dt", ("team_data",), methodcaller("options", "dt")
    )
    stage(
        "team_bc", "mmots.pipeline.stages.team:stage_team_bc", ("team_data",), methodcaller("options", "bc")
    )
    stage(
        "team_bc10",
        "mmots.pipeline.stages.team:stage_team_bc",
        ("team_data",),
        methodcaller("options", "bc10"),
    )

    def policy(
        name: str, label: str, spec: str, stage: str | None = None, versus_paper: bool = False
    ) -> None:
        PIPELINE_POLICIES.register_default(name, PipelinePolicy(label, spec, stage, versus_paper))

    # registration order is the column order of the tables
    policy("default", "default", "radar-corners:team:{artefact}", "team_dt")
    policy("dt-team", "MAIDT", "team:{artefact}", "team_dt", versus_paper=True)
    policy("bc-team", "BC", "team:{artefact}", "team_bc")
    policy("bc10-team", "10 % BC", "team:{artefact}", "team_bc10")
    policy("dt", "MAIDT, paper-literal", "dt:{artefact}", "dt", versus_paper=True)
    policy("bc", "BC, paper-literal", "bc:{artefact}", "bc")
    policy("sac", "SAC experts", "sac:{artefact}", "sac")
    policy("scripted", "scripted", "scripted")
    policy("scripted-detour", "scripted, detours", "scripted-detour")
    # the default MAIDT and the experts behind the collision shield (mmots.safety; the cluttered rows)
    policy("dt-team-shielded", "MAIDT + shield", "shielded:team:{artefact}", "team_dt")
    policy("sac-shielded", "SAC experts + shield", "shielded:sac:{artefact}", "sac")
