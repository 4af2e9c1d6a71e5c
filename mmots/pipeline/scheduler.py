"""The stage graph of the reproduce pipeline: which stages the chosen policies need, in which order, their
cache keys, and running them on a backend as soon as their inputs are done.

The training stages are :data:`mmots.registry.PIPELINE_STAGES` (each names the stages whose artefacts it
reads); the evaluation stage is :data:`EVAL_STAGE`. A job is one stage of one pipeline seed: its
configuration (the cache key of :mod:`mmots.pipeline.cache`) holds its inputs' keys, not their paths.
"""

from __future__ import annotations

import dataclasses
import io
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mmots.pipeline.backends import Backend, StageTask, get_backend, task_for
from mmots.pipeline.cache import StageFn, StageRun, load_stage, run_stage, stage_dir
from mmots.pipeline.profiles import Profile
from mmots.registry import PIPELINE_POLICIES, PIPELINE_STAGES

#: the evaluation stage (the training stages are in :data:`mmots.registry.PIPELINE_STAGES`)
EVAL_STAGE = "eval"


#: the version of the stage cache keys, recorded in ``run.json``. Bump it with any change that gives a stage
#: another artefact for the same configuration, or another key for an unchanged one: every key then moves,
#: so no cache resumes into the artefacts of the old code. Version 1's keys hold no version field (the
#: scheme of the committed runs); later versions hash ``key_version`` into every stage's key.
STAGE_KEY_VERSION = 1


def needed_stages(policies: Sequence[str]) -> list[str]:
    """The training stages that ``policies`` need, inputs first (in registration order within a level)."""
    need: set[str] = set()
    todo = [s for p in policies if (s := PIPELINE_POLICIES.get(p).stage)]
    while todo:
        stage = todo.pop()
        if stage not in need:
            need.add(stage)
            todo.extend(PIPELINE_STAGES.get(stage).inputs)
    return [s for s in PIPELINE_STAGES.names() if s in need]


def stage_levels(stages: Sequence[str]) -> list[list[str]]:
    """``stages`` grouped into levels: a stage's level is one more than the last of its inputs' (the order
    in which :func:`reproduce` lists the jobs; each starts as soon as its own inputs are done)."""
    level: dict[str, int] = {}

    def depth(stage: str, path: tuple[str, ...] = ()) -> int:
        if stage in path:
            raise ValueError(f"stages: the inputs of {stage!r} form a cycle: {' -> '.join((*path, stage))}")
        if stage not in level:
            inputs = PIPELINE_STAGES.get(stage).inputs
            level[stage] = 1 + max((depth(s, (*path, stage)) for s in inputs), default=-1)
        return level[stage]

    for s in stages:
        depth(s)
    phases: list[list[str]] = [[] for _ in range(1 + max((level[s] for s in stages), default=-1))]
    for s in stages:
        phases[level[s]].append(s)
    return phases


@dataclass(frozen=True)
class Job:
    """One stage to run: its cache key config (holding its inputs' keys) and its inputs' artefact paths."""

    name: str
    config: dict[str, Any]
    inputs: dict[str, str]
    label: str = ""
    """what log lines call it (``dt seed 0``, ``eval dt vs avoid, seed 0``); not part of the key"""


def stage_config(prof: Profile, stage: str, seed: int) -> dict[str, Any]:
    """The configuration of training stage ``stage`` for pipeline seed ``seed`` (its cache key, less inputs)."""
    entry = PIPELINE_STAGES.get(stage)
    config: dict[str, Any] = {"seed": seed}
    if entry.arena:
        config["arena"] = dict(prof.arena)
    config["options"] = dict(entry.options(prof)) if entry.options is not None else {}
    return config


class _LabelledLines(io.TextIOBase):
    """A stream that writes each complete line to ``stream`` as ``LABEL | line`` and is no terminal, so that
    :func:`mmots._util.progress_bar` writes a bounded number of plain lines: stages running side by side in
    worker processes show their progress without their bars overwriting each other."""

    def __init__(self, label: str, stream: Any) -> None:
        self.label, self.stream, self._part = label, stream, ""

    def write(self, text: str) -> int:
        lines = (self._part + text.replace("\r", "\n")).split("\n")
        self._part = lines.pop()
        for line in lines:
            if line.strip():
                self.stream.write(f"{self.label} | {line}\n")
        self.stream.flush()
        return len(text)

    def isatty(self) -> bool:
        return False


class _labelled_stderr:
    """``with _labelled_stderr(label):`` sends ``sys.stderr`` through :class:`_LabelledLines`."""

    def __init__(self, label: str) -> None:
        self.label = label

    def __enter__(self) -> None:
        import sys

        self.old = sys.stderr
        sys.stderr = _LabelledLines(self.label, self.old)

    def __exit__(self, *exc: object) -> None:
        import sys

        sys.stderr = self.old


def _keyed(config: Mapping[str, Any], input_keys: Mapping[str, str]) -> dict[str, Any]:
    """A stage's cache-key configuration: its own, plus its inputs' keys (not their paths, which move with OUT)
    and, from :data:`STAGE_KEY_VERSION` 2 on, that version."""
    keyed = {**config, "inputs": dict(input_keys)}
    if STAGE_KEY_VERSION > 1:
        keyed["key_version"] = STAGE_KEY_VERSION
    return keyed


def job_for(name: str, config: dict[str, Any], inputs: Mapping[str, StageRun], label: str = "") -> Job:
    """The job of stage ``name`` with ``config``, keyed on its finished ``inputs`` (their keys, their paths)."""
    keyed = _keyed(config, {k: r.key for k, r in inputs.items()})
    return Job(name, keyed, {k: str(r.artefact) for k, r in inputs.items()}, label or name)


def finished_stage(root: str | Path, prof: Profile, stage: str, seed: int) -> StageRun | None:
    """The finished ``stage`` of pipeline seed ``seed`` of ``prof`` in the stage cache ``root`` (a run's
    ``stages/`` folder), its inputs looked up the same way; ``None`` when it or one of its inputs has not
    finished there. Nothing is computed."""
    inputs: dict[str, StageRun] = {}
    for name in PIPELINE_STAGES.get(stage).inputs:
        found = finished_stage(root, prof, name, seed)
        if found is None:
            return None
        inputs[name] = found
    return load_stage(root, stage, job_for(stage, stage_config(prof, stage, seed), inputs).config)


def run_job(root: Path, job: Job, fn: StageFn, extras: Mapping[str, Any], log: Any) -> StageRun:
    """Run one job through the cache; ``extras`` (progress, workers) reach the function but not the key."""

    def call(cfg: Mapping[str, Any], work: Path) -> Any:
        if extras.get("progress_lines") and not extras.get("progress"):  # side by side: labelled lines
            with _labelled_stderr(job.label or job.name):
                return fn({**cfg, "inputs": job.inputs, **extras, "progress": True}, work)
        return fn({**cfg, "inputs": job.inputs, **extras}, work)

    return run_stage(root, job.name, job.config, call, log=log, label=job.label or None)


def _say(line: str) -> None:
    """Print one log line of a stage (a module-level function: a worker process or Ray task receives it)."""
    print(line, flush=True)


def run_phase(
    root: Path,
    jobs: Sequence[Job],
    fns: Mapping[str, StageFn],
    extras: Mapping[str, Any],
    workers: int,
    log: Any,
    on_done: Callable[[Job, StageRun], None] | None = None,
    *,
    needs: Sequence[Mapping[str, int]] | None = None,
    backend: str | Backend = "local",
    address: str | None = None,
) -> list[StageRun]:
    """Run ``jobs`` on ``backend`` (:mod:`mmots.pipeline.backends`): ``local`` runs them in ``workers``
    processes when more than one is due, ``ray`` as Ray tasks.

    ``needs[i]`` maps each input of job ``i`` to the index of the job that makes it (none: every job is
    independent, e.g. stage 1 of every seed); ``jobs[i].config`` already holds those inputs' keys, and the
    job starts as soon as they are finished, with their artefact paths, so no worker waits for a whole
    level of the stage graph. ``on_done(job, run)`` is called in this process as each job finishes (cached
    ones first).
    """
    needs = needs if needs is not None else [{} for _ in jobs]
    done = {i: r for i, j in enumerate(jobs) if (r := load_stage(root, j.name, j.config)) is not None}
    pending = [i for i in range(len(jobs)) if i not in done]
    for i, r in done.items():
        if log:
            log(f"{jobs[i].label or r.name}: cached ({r.root.name})")
        if on_done:
            on_done(jobs[i], r)
    if not pending:
        return [done[i] for i in range(len(jobs))]
    runner = get_backend(backend, address)
    if runner.name != "local":
        root = Path(root).resolve()  # a remote worker does not share this process's working directory
    more = runner.prepare(extras, workers, len(pending))
    started: set[int] = set()
    # what a worker logs with: the built-in print travels as this module's _say (Ray's workers replace
    # builtins.print, so pickling the driver's print by reference fails: "not the same object as builtins.print")
    task_log = _say if getattr(log, "__module__", None) == "builtins" else log

    def ready() -> list[StageTask]:  # the pending jobs whose inputs are all done, in job order
        tasks = []
        for i in pending:
            if i not in started and all(d in done for d in needs[i].values()):
                started.add(i)
                job = jobs[i]
                if needs[i]:
                    job = dataclasses.replace(
                        job, inputs={k: str(done[d].artefact) for k, d in needs[i].items()}
                    )
                tasks.append(
                    task_for(
                        i, job.label, run_job, (root, job, fns[job.name], more, task_log), job.config, more
                    )
                )
        return tasks

    for i, run in runner.run(ready(), min(workers, len(pending)), ready):
        done[i] = run
        if on_done:
            on_done(jobs[i], run)
    return [done[i] for i in range(len(jobs))]


def training_jobs(
    prof: Profile, levels: Sequence[Sequence[str]], root: Path
) -> tuple[list[tuple[int, str]], list[Job], list[dict[str, int]]]:
    """The training stages of every seed as one graph: ``(seed, stage)`` pairs level by level (stage 1 of
    every seed first), each pair's job keyed on its inputs' keys (computed from their configurations, so
    before they run), and ``needs``: each input's index in that list."""
    pairs = [(s, k) for level in levels for s in prof.seeds for k in level]
    index = {pair: n for n, pair in enumerate(pairs)}
    keys: dict[tuple[int, str], str] = {}
    jobs: list[Job] = []
    needs: list[dict[str, int]] = []
    for s, k in pairs:
        inputs = PIPELINE_STAGES.get(k).inputs
        config = _keyed(stage_config(prof, k, s), {i: keys[(s, i)] for i in inputs})
        keys[(s, k)] = stage_dir(root, k, config)[0]
        jobs.append(Job(k, config, {}, f"{k} seed {s}"))
        needs.append({i: index[(s, i)] for i in inputs})
    return pairs, jobs, needs
