"""The reproduce run: stage 1 -> dataset -> stage 2 (+ BC) -> evaluation grid, for every pipeline seed.

``reproduce(profile, out_dir)`` runs, for each pipeline seed ``s`` of the
:class:`~mmots.pipeline.profiles.Profile`:

1. ``sac``   stage 1, the MAISAC experts (``mmots.marl``), seed ``s``;
2. ``data``  the offline dataset collected with the best experts (``mmots.data``);
3. ``dt``    stage 2, the Decision Transformer (``mmots.dt``); ``bc``: behaviour cloning on the same table;
4. ``eval``  the Table 2 grid for every policy of the profile (``dt``, ``bc``, ``sac``, ``scripted``) on the
   protocol seeded with ``s``, plus the extra evader rows (``flee``, ``static``).

Every stage is a function ``(config, work_dir) -> artefact_dir`` (one module each in
:mod:`mmots.pipeline.stages`) run through :func:`mmots.pipeline.cache.run_stage`: cached by a hash of its
configuration (which includes the hashes of its inputs) under ``OUT/stages/`` and resumed from its saved
artefacts, so an interrupted run continues where it stopped and a finished stage is never recomputed. Only
the stages the chosen policies need are run (``scripted`` alone needs no training); the order and the
keys are :mod:`mmots.pipeline.scheduler`'s.

The training stages and the policies are the registered ones: :data:`mmots.registry.PIPELINE_STAGES`
(``sac``, ``data``, ``dt``, ``bc``, ...) and :data:`mmots.registry.PIPELINE_POLICIES` (``dt``, ``bc``,
``sac``, ``scripted``, ...). An offline algorithm is one module with its stage function plus two
registrations: a :class:`~mmots.registry.PipelineStage` reading ``data`` and a
:class:`~mmots.registry.PipelinePolicy` flying its artefact; a profile then lists it among its ``policies``.

The run then writes the tables, the figures and ``run.json`` (:mod:`mmots.pipeline.report`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mmots._fs import claim_output_dir, releases_locks
from mmots._util import set_torch_threads
from mmots.envs.config import DEFAULT_EVADER
from mmots.eval.grid import GridResult, grid_label
from mmots.pipeline.backends import Backend
from mmots.pipeline.cache import StageFn, StageRun
from mmots.pipeline.profiles import Profile, get_profile
from mmots.pipeline.report import write_report, write_rows
from mmots.pipeline.scheduler import (
    EVAL_STAGE,
    Job,
    job_for,
    needed_stages,
    run_phase,
    stage_levels,
    training_jobs,
)
from mmots.pipeline.stages.eval import stage_eval
from mmots.registry import PIPELINE_POLICIES, PIPELINE_STAGES

#: the kind of a ``reproduce`` output directory and the top-level names it writes
REPRODUCE_KIND = "mmots.reproduce"
REPRODUCE_OWNED = (
    "stages",
    "table2.md",
    "table2.csv",
    "cells.csv",
    "layouts.csv",
    "run.json",
    "fig4_sac_returns.png",
    "fig5_dt_loss.png",
    "fig6_trajectory.png",
    "fig7_per_uav_returns.png",
    "fig8_success_rate.png",
    "fig6_trajectory.gif",
    "report.html",
)


@dataclass
class ReproduceResult:
    """What :func:`reproduce` produced."""

    out_dir: Path
    rows: list[dict[str, Any]]
    stages: list[StageRun]
    files: dict[str, Path]


@releases_locks
def reproduce(
    profile: str | Profile,
    out_dir: str | Path,
    *,
    stages: Mapping[str, StageFn] | None = None,
    progress: bool = True,
    log: Callable[[str], None] | None = print,
    cache_dir: str | Path | None = None,
    backend: str | Backend = "local",
    address: str | None = None,
    overwrite: bool = False,
) -> ReproduceResult:
    """Run the whole pipeline of ``profile`` into ``out_dir`` (resuming what an earlier run finished).

    The training stages of every seed (stage 1, collection, stage 2 + BC) run in ``profile.workers``
    processes, each as soon as its own inputs are done (a worker does not wait for the other seeds' stage 1);
    then the evaluation runs grid by grid with its cells in ``profile.workers`` processes. ``stages``
    replaces stage functions by name (``sac``, ``data``, ``dt``, ``bc``, ``eval``, or any registered stage),
    e.g. in tests (with ``workers=1``: a replacement need not be picklable). ``out_dir`` is checked first
    (:func:`mmots._fs.claim_output_dir`): it must be missing, empty, or an earlier ``reproduce`` output
    (which is resumed; ``overwrite`` deletes what mmots wrote there instead, and starts over). ``cache_dir`` (default ``OUT/stages``) holds the stage cache: runs of several
    profiles that share a ``cache_dir`` compute each common stage once (``results/stage2_levers/stage2_levers.py``; a
    file lock per stage keeps two runs from computing one stage twice). ``backend`` runs the jobs
    (:mod:`mmots.pipeline.backends`: ``local`` processes, or ``ray`` tasks on the cluster at ``address``,
    a local one when ``None``); every backend writes the same bytes.
    """
    prof = get_profile(profile) if isinstance(profile, str) else profile
    on_layouts = prof.extra_policies if prof.layout_policies is None else prof.layout_policies
    evaluated = list(
        dict.fromkeys(
            (
                *prof.policies,
                *(prof.extra_policies if prof.extra_evaders else ()),
                *(on_layouts if prof.extra_layouts else ()),
            )
        )
    )
    needed = needed_stages(evaluated)
    fns: dict[str, StageFn] = {s: PIPELINE_STAGES.get(s).function() for s in needed}
    fns = {**fns, EVAL_STAGE: stage_eval, **(stages or {})}
    out = Path(out_dir)
    # before any work: a file, or a non-empty directory that is not a reproduce run, is refused; an earlier
    # run of this command is resumed (its stage cache), never deleted
    claim_output_dir(
        out,
        REPRODUCE_KIND,
        REPRODUCE_OWNED,
        resume=not overwrite,
        overwrite=overwrite,
        flags=("--overwrite",),
    )
    set_torch_threads(prof.torch_threads)
    root = Path(cache_dir) if cache_dir is not None else out / "stages"
    t_start = time.perf_counter()
    runs: list[StageRun] = []
    extras = {"progress": progress, "progress_lines": progress}  # lines when stages run side by side
    levels = stage_levels(needed)
    evals = [
        (s, evader, policy, None)
        for s in prof.seeds
        for evader in (DEFAULT_EVADER, *prof.extra_evaders)
        for policy in (prof.policies if evader == DEFAULT_EVADER else prof.extra_policies)
    ] + [(s, DEFAULT_EVADER, p, lay) for s in prof.seeds for lay in prof.extra_layouts for p in on_layouts]
    total = len(prof.seeds) * sum(len(level) for level in levels) + len(evals)
    finished = 0

    def count(job: Job, run: StageRun) -> None:  # the pipeline's own progress: stages done/total
        nonlocal finished
        finished += 1
        if log:
            how = "cached" if run.cached else f"{run.seconds:.0f} s"
            log(f"reproduce: {finished}/{total} stages done ({job.label}: {how})")

    def phase(
        jobs: Sequence[Job],
        workers: int = prof.workers,
        needs: Sequence[Mapping[str, int]] | None = None,
        **more: Any,
    ) -> list[StageRun]:
        done = run_phase(
            root,
            jobs,
            fns,
            {**extras, **more},
            workers,
            log,
            on_done=count,
            needs=needs,
            backend=backend,
            address=address,
        )
        runs.extend(done)
        return done

    trained: dict[int, dict[str, StageRun]] = {seed: {} for seed in prof.seeds}
    # The training stages of every seed as one graph (sac; data; dt and bc): a stage starts as soon as its
    # own inputs are done, so a worker free while another seed's stage 1 runs goes on to the next stage.
    pairs, jobs, needs = training_jobs(prof, levels, root)
    for (s, k), r in zip(pairs, phase(jobs, needs=needs)):
        trained[s][k] = r

    jobs = [
        job_for(
            EVAL_STAGE,
            {"seed": s, "policy": policy, "grid": prof.grid(s, evader, layout).to_dict()},
            {stage: trained[s][stage]} if (stage := PIPELINE_POLICIES.get(policy).stage) else {},
            label=grid_label(policy, prof.grid(s, evader), s) + (f" on {layout}" if layout else ""),
        )
        for s, evader, policy, layout in evals
    ]
    # One grid at a time, its cells in parallel (grid workers are not hashed: they do not change results).
    eval_runs = phase(jobs, workers=1, workers_per_grid=prof.workers)

    loaded = [(GridResult.load(run.artefact), e[3]) for run, e in zip(eval_runs, evals)]
    results = [g for g, layout in loaded if layout is None]
    rows = [r for g in results for r in g.rows()]
    layout_rows = [{"layout": lay, **r} for g, lay in loaded if lay for r in g.rows()]
    if layout_rows:  # the cluttered rows: Table 2's extra rows, and their own per-seed cells beside cells.csv
        write_rows(out / "layouts.csv", layout_rows)
    files = write_report(out, prof, rows, results, runs, time.perf_counter() - t_start, layout_rows)
    if log:
        log(f"reproduce: wrote {', '.join(sorted(p.name for p in files.values()))} to {out}")
    return ReproduceResult(out, rows, runs, files)
