"""Where the stage jobs of a pipeline run: the local process pool (the default) or a Ray cluster.

A backend is the small piece that maps the pending stage jobs of a run (the training stages of every seed,
the evaluation grids, ...) to their results; the stages, their cache (:mod:`mmots.pipeline.cache`) and the
order of the jobs stay the pipeline's. ``run(tasks, workers, more)`` starts ``tasks`` and, after each job it
yields, the jobs ``more()`` hands it: those whose inputs are now all done (the pipeline's stage graph), so a
worker never waits for the other seeds. Each job travels as a :class:`StageTask`: a call of a module-level
function on its stage's cache key configuration and its inputs' artefact *paths* (strings), never as loaded
models or tables, so a remote worker reads and writes the same ``OUT/stages`` directories as the local pool. Results are
content-addressed, so every backend writes the same bytes (the test: ``table2.csv`` of the smoke profile).

- ``local`` (:class:`LocalBackend`): the jobs run in this process, or in ``workers`` spawned processes with
  one torch thread each when more than one is due (today's ``ProcessPoolExecutor``). The workers ignore
  Ctrl-C; the parent, on Ctrl-C or a stage's error, terminates them at once (their stages resume from their
  ``.partial`` directories) instead of waiting for every running stage to finish.
- ``ray`` (:class:`RayBackend`, the ``ray`` extra: ``pip install -e '.[ray]'``): every job is a Ray task that
  declares its resources (:func:`stage_resources`: one CPU per stage process, one per evaluation worker of a
  grid, a GPU when the stage asks for one and the cluster has one) and is retried when its worker dies
  (:data:`RAY_MAX_RETRIES`, Ray's ``max_retries``: a ``kill -9`` of the worker, a lost node); the retry
  resumes from the stage's ``.partial`` directory. Every job is submitted as soon as it is ready: the
  cluster's free CPUs, not ``workers``, bound how many run together. With no address, a Ray instance is
  started on this machine; ``address="auto"`` joins the cluster this machine belongs to (``ray start``), and
  ``"ray://HOST:10001"`` a remote one through Ray Client. ``OUT`` must be on storage every node sees.
  A worker on another node does not inherit the driver's environment, so the choices a command makes
  through it (``--trust-pickle``: ``$MMOTS_TRUST_PICKLE``; ``--device``: ``$MMOTS_DEVICE``) travel with
  each task (:func:`worker_env`) and hold only while that task runs.

The Ray connection is made once per process and kept (Ray shuts it down when the process exits); a later
``reproduce`` in the same process reuses it, whatever its ``address``.
"""

from __future__ import annotations

import functools
import os
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from multiprocessing import get_context
from typing import Any, Literal, Protocol

from mmots._util import (
    DEVICE_ENV,
    TRUST_PICKLE_ENV,
    one_thread_per_worker,
    pickle_trusted,
    set_torch_threads,
    sigint_held,
    terminate_pool,
)
from mmots.pipeline.cache import NODE_ENV, StageRun

#: the backend names of ``reproduce(backend=...)`` and ``--backend``
BACKENDS = ("local", "ray")
BackendName = Literal["local", "ray"]

#: how often Ray reruns a stage task whose worker process died (``max_retries``); a stage that raises is not
#: retried: its error is the run's
RAY_MAX_RETRIES = 3

#: the message when ``--backend ray`` is asked for without the extra
RAY_MISSING = (
    "backend: 'ray' needs Ray, which is not installed; pip install -e '.[ray]' (ray[default]>=2.40,<=2.61.0)"
)


@dataclass(frozen=True)
class StageTask:
    """One pending job of a phase, ready to run anywhere: ``call()`` runs it through the stage cache."""

    index: int
    """its position in the phase (results are returned by it)"""
    label: str
    """what logs and Ray's task list call it (``sac seed 0``)"""
    call: Callable[[], StageRun]
    """a picklable call (a ``functools.partial`` of a module-level function on keys and paths)"""
    num_cpus: int = 1
    """CPUs the job keeps busy (its processes: 1, or the evaluation workers of a grid)"""
    num_gpus: int = 0
    """GPUs it asks for (1 when its stage's config sets a CUDA ``device``)"""


def stage_resources(config: Mapping[str, Any], extras: Mapping[str, Any]) -> tuple[int, int]:
    """``(num_cpus, num_gpus)`` of a job: one CPU per process it runs (a grid's ``workers_per_grid``), and a
    GPU when its stage options (or the run's extras) set ``device`` to ``cuda...``."""
    cpus = max(1, int(extras.get("workers_per_grid", 1)))
    device = str(dict(config.get("options", {})).get("device", extras.get("device", "")) or "")
    return cpus, int(device.startswith("cuda"))


#: ``more()`` of :meth:`Backend.run`: the jobs that became ready since it was last called
MoreTasks = Callable[[], Sequence[StageTask]]


def _no_more() -> Sequence[StageTask]:
    return ()


class Backend(Protocol):
    """Runs pending jobs; yields ``(index, run)`` as each finishes, then starts the jobs ``more()`` returns."""

    name: str

    def prepare(self, extras: Mapping[str, Any], workers: int, pending: int) -> dict[str, Any]:
        """The extras the jobs get (no progress bars when they run side by side)."""
        ...

    def run(
        self, tasks: Sequence[StageTask], workers: int, more: MoreTasks = _no_more
    ) -> Iterator[tuple[int, StageRun]]: ...


class LocalBackend:
    """This process, or a pool of ``workers`` spawned processes (one torch thread each) when more than one
    job is due: independent seeds train side by side, and one torch thread each beats two threads in one."""

    name = "local"

    def prepare(self, extras: Mapping[str, Any], workers: int, pending: int) -> dict[str, Any]:
        parallel = workers > 1 and pending > 1
        return {**extras, "progress": False} if parallel else dict(extras)  # parallel bars would interleave

    def run(
        self, tasks: Sequence[StageTask], workers: int, more: MoreTasks = _no_more
    ) -> Iterator[tuple[int, StageRun]]:
        """A pool of ``workers`` processes when ``workers > 1``, else one job after another in this process
        (the caller passes ``workers = 1`` when at most one job is due: no pool to start)."""
        if workers > 1:
            ctx = get_context("spawn")
            with ProcessPoolExecutor(workers, mp_context=ctx, initializer=one_thread_per_worker) as ex:
                try:
                    with sigint_held():  # submit starts the workers
                        futures = {ex.submit(t.call): t.index for t in tasks}
                    while futures:
                        finished, _ = wait(futures, return_when=FIRST_COMPLETED)
                        for fut in sorted(finished, key=futures.__getitem__):
                            yield futures.pop(fut), fut.result()
                        later = list(more())
                        with sigint_held():
                            futures.update({ex.submit(t.call): t.index for t in later})
                except BaseException:  # Ctrl-C (the workers ignore it), a stage's error, a closed generator
                    terminate_pool(ex)  # each stopped stage resumes from its .partial directory
                    raise
        else:
            queue = deque(tasks)
            while queue:
                t = queue.popleft()
                yield t.index, t.call()
                queue.extend(more())


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise ValueError(RAY_MISSING) from exc
    return ray


def worker_env() -> dict[str, str]:
    """The environment variables a remote task gets from the driver: ``$MMOTS_TRUST_PICKLE`` when the
    command trusts pickles (``--trust-pickle``), and ``$MMOTS_DEVICE`` when it is set (the device ``--device``
    resolved: a node with a GPU would otherwise resolve ``auto`` on its own); else nothing."""
    env = {TRUST_PICKLE_ENV: "1"} if pickle_trusted() else {}
    if os.environ.get(DEVICE_ENV):
        env[DEVICE_ENV] = os.environ[DEVICE_ENV]
    return env


def _ray_task(call: Callable[[], StageRun], env: Mapping[str, str] | None = None) -> StageRun:
    """The body of every Ray task: one torch thread (as in the local pool's workers; a grid's own cell workers
    are processes), its node recorded, the driver's :func:`worker_env` set for the job and restored after
    (a Ray worker process runs the tasks of later runs too), then the job."""
    import ray

    one_thread_per_worker()
    set_torch_threads(1)
    os.environ[NODE_ENV] = f"ray:{ray.get_runtime_context().get_node_id()}"
    before = {k: os.environ.get(k) for k in (env or {})}
    os.environ.update(env or {})
    try:
        return call()
    finally:
        for k, v in before.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class RayBackend:
    """Every job a Ray task with declared resources, retried when its worker dies (see the module docstring)."""

    name = "ray"

    def __init__(self, address: str | None = None) -> None:
        ray = _import_ray()
        if not ray.is_initialized():
            # no address: a new local instance ("local": not the cluster a `ray start` left on this machine,
            # which Ray would otherwise join), as many CPUs as the machine has, no dashboard (few processes)
            kwargs: dict[str, Any] = (
                {"address": address} if address else {"address": "local", "include_dashboard": False}
            )
            ray.init(**kwargs, log_to_driver=True)
        self._ray = ray
        self._remote = ray.remote(max_retries=RAY_MAX_RETRIES)(_ray_task)

    def _largest(self, resource: str) -> int:
        """The most of ``resource`` (``CPU``, ``GPU``) that one alive node of the cluster has."""
        nodes = [n for n in self._ray.nodes() if n.get("Alive")]
        return int(max((n.get("Resources", {}).get(resource, 0) for n in nodes), default=0))

    def prepare(self, extras: Mapping[str, Any], workers: int, pending: int) -> dict[str, Any]:
        out = {**extras, "progress": False}  # tasks run side by side; their bars would interleave
        if "workers_per_grid" in out:
            # a grid's cell workers are not hashed (they do not change results): no more than a node holds,
            # so that its task can be scheduled at all
            out["workers_per_grid"] = max(1, min(int(out["workers_per_grid"]), self._largest("CPU")))
        return out

    def run(
        self, tasks: Sequence[StageTask], workers: int, more: MoreTasks = _no_more
    ) -> Iterator[tuple[int, StageRun]]:
        ray = self._ray
        has_gpu = self._largest("GPU") > 0
        env = worker_env()

        def submit(ts: Sequence[StageTask]) -> dict[Any, int]:
            return {
                self._remote.options(
                    num_cpus=t.num_cpus, num_gpus=t.num_gpus if has_gpu else 0, name=f"mmots {t.label}"
                ).remote(t.call, env): t.index
                for t in ts
            }

        refs = submit(tasks)
        try:
            while refs:
                ready, _ = ray.wait(list(refs), num_returns=1)
                for ref in ready:
                    index = refs.pop(ref)
                    try:
                        run = ray.get(ref)
                    except ray.exceptions.RayTaskError as exc:  # the stage's own error, as itself
                        raise exc.as_instanceof_cause() from None
                    yield index, run
                refs.update(submit(more()))
        finally:
            for ref in refs:  # interrupted or failed: stop the others (each resumes from its .partial)
                ray.cancel(ref, force=True)


def get_backend(name: str | Backend, address: str | None = None) -> Backend:
    """The backend called ``name`` (``local`` or ``ray``; a :class:`Backend` is returned as it is).

    ``address`` is Ray's (``None``: start one here; ``auto``; ``ray://HOST:PORT``); the local backend takes none.
    Raises ``ValueError`` for an unknown name, an address without Ray, or Ray not installed.
    """
    if not isinstance(name, str):
        return name
    if name == "local":
        if address:
            raise ValueError(
                f"address: only the ray backend joins a cluster, got {address!r} with backend 'local'"
            )
        return LocalBackend()
    if name == "ray":
        return RayBackend(address or None)
    raise ValueError(f"backend: expected one of {', '.join(BACKENDS)}, got {name!r}")


def check_backend(name: str, address: str | None = None) -> None:
    """Fail before any work when ``name``/``address`` cannot run (an unknown name, Ray missing)."""
    if name not in BACKENDS:
        raise ValueError(f"backend: expected one of {', '.join(BACKENDS)}, got {name!r}")
    if name == "local" and address:
        raise ValueError(
            f"address: only the ray backend joins a cluster, got {address!r} with backend 'local'"
        )
    if name == "ray":
        _import_ray()


def task_for(
    index: int,
    label: str,
    fn: Callable[..., StageRun],
    args: Sequence[Any],
    config: Mapping[str, Any],
    extras: Mapping[str, Any],
) -> StageTask:
    """The :class:`StageTask` of ``fn(*args)`` with the resources of its stage ``config`` (see
    :func:`stage_resources`)."""
    cpus, gpus = stage_resources(config, extras)
    return StageTask(index, label, functools.partial(fn, *args), cpus, gpus)
