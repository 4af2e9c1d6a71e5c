"""The evaluation grid: a policy flown over capture distance x team size in game mode.

:func:`evaluate_grid` runs every cell of a :class:`Grid` on the seeded episodes of its
:class:`~mmots.eval.protocol.Protocol` (the same for every policy) through the one batched episode loop,
:func:`mmots.rollout.run_episodes`, and returns a :class:`GridResult`: per-cell metrics as a tidy table
(:meth:`GridResult.rows`, one row per cell), the per-episode outcomes, and one recorded episode for the
trajectory figure. The episodes of a cell run batched in one call; cells run in worker processes when
``workers > 1`` and the policy is given as a ``KIND:PATH`` string (a worker builds its own copy).

Everything it writes is JSON and nothing it reads is unpickled: the recorded episodes go to
``sample_episodes.json`` and the per-cell checkpoints to ``cell_<cd>m_<n>p.json`` (arrays as
``{"__ndarray__": dtype, "shape", "data"}``, floats written with ``repr`` so they round-trip exactly). Any
other file beside them (a ``*.pkl`` among them) is never read.
"""

from __future__ import annotations

import ast
import csv
import dataclasses
import functools
import io
import json
import math
import time
import warnings
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO, cast

import numpy as np

from mmots._fs import atomic_write_json, atomic_write_text, bytes_sha256, canonical_json, tree_sha256
from mmots._util import one_thread_per_worker, progress_bar, sigint_held, terminate_pool
from mmots._util import torch_threads as limit_torch_threads
from mmots.eval.metrics import CRASH_CAUSES, CellMetrics, EpisodeOutcome, cell_metrics
from mmots.eval.protocol import Protocol, check_cell_memory
from mmots.policy import Policy
from mmots.registry import load_policy

if TYPE_CHECKING:  # pragma: no cover
    # imported where used: the arena (numba, pymunk) is not needed to read, key or validate a grid
    # (``mmots sweep`` checks its settings through the profiles without it)
    from mmots.rollout import EpisodeRecord

#: the cell whose episodes feed Figs. 6 and 7 (the paper's example: 8 m, four pursuers)
FIGURE_CELL = (8.0, 4)
#: the recorded episodes of a saved grid (JSON)
SAMPLES_FILE = "sample_episodes.json"


def _to_json(value: Any) -> Any:
    """JSON of episode data: arrays tagged with dtype and shape, tuples as lists, numpy scalars as Python."""
    if isinstance(value, np.ndarray):
        return {"__ndarray__": value.dtype.str, "shape": list(value.shape), "data": value.ravel().tolist()}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): _to_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_to_json(v) for v in value]
    return value


def _from_json(value: Any) -> Any:
    if isinstance(value, dict):
        if "__ndarray__" in value:
            dtype = np.dtype(value["__ndarray__"])
            if dtype.kind not in "biuf":
                raise ValueError(f"array: dtype {dtype} is not numeric")
            return np.asarray(value["data"], dtype=dtype).reshape(value["shape"])
        return {k: _from_json(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_from_json(v) for v in value]
    return value


def record_to_json(record: EpisodeRecord) -> dict[str, Any]:
    """An :class:`~mmots.rollout.EpisodeRecord` as JSON (see the module docstring)."""
    return {f.name: _to_json(getattr(record, f.name)) for f in dataclasses.fields(record)}


def record_from_json(data: dict[str, Any]) -> EpisodeRecord:
    """The :class:`~mmots.rollout.EpisodeRecord` that :func:`record_to_json` wrote."""
    from mmots.rollout import EpisodeRecord

    kw = {f.name: _from_json(data[f.name]) for f in dataclasses.fields(EpisodeRecord) if f.name in data}
    kw["obstacles"] = tuple(kw.get("obstacles", ()))
    return EpisodeRecord(**kw)


def cell_to_json(cell: CellResult) -> dict[str, Any]:
    """A :class:`CellResult` as JSON: metrics, outcomes, the recorded episode (or ``None``), seconds."""
    return {
        "capture_distance_m": cell.capture_distance_m,
        "n_pursuers": cell.n_pursuers,
        "metrics": dataclasses.asdict(cell.metrics),
        "outcomes": [dataclasses.asdict(o) for o in cell.outcomes],
        "sample": None if cell.sample is None else record_to_json(cell.sample),
        "seconds": cell.seconds,
    }


def cell_from_json(data: dict[str, Any]) -> CellResult:
    """The :class:`CellResult` that :func:`cell_to_json` wrote."""
    return CellResult(
        float(data["capture_distance_m"]),
        int(data["n_pursuers"]),
        CellMetrics(**data["metrics"]),
        [EpisodeOutcome(**o) for o in data["outcomes"]],
        None if data.get("sample") is None else record_from_json(data["sample"]),
        float(data["seconds"]),
    )


@dataclass(frozen=True)
class Grid:
    """The cells of an evaluation and the protocol that fixes their episodes."""

    capture_distances_m: tuple[float, ...] = (6.0, 7.0, 8.0)
    """capture distances l_max (m)"""
    n_pursuers: tuple[int, ...] = (2, 3, 4)
    """team sizes (at most 4 with the Fig. 6 starts, which have four pursuers; any with random starts)"""
    protocol: Protocol = field(default_factory=Protocol)

    def __post_init__(self) -> None:
        cds = tuple(float(c) for c in self.capture_distances_m)
        if not cds or not all(math.isfinite(c) and c > 0 for c in cds):
            raise ValueError(
                f"capture_distances_m: expected positive numbers, got {self.capture_distances_m!r}"
            )
        ns = tuple(self.n_pursuers)
        if not ns:
            raise ValueError(f"n_pursuers: expected at least one team size, got {self.n_pursuers!r}")
        for n in ns:
            self.protocol.check_team_size(n)  # the start layout limits the team (Fig. 6: four pursuers)
        check_cell_memory(self.protocol, max(ns))  # before any episode runs
        object.__setattr__(self, "capture_distances_m", cds)
        object.__setattr__(self, "n_pursuers", ns)

    @property
    def cells(self) -> list[tuple[float, int]]:
        return [(cd, n) for cd in self.capture_distances_m for n in self.n_pursuers]

    def to_dict(self) -> dict[str, Any]:
        return {
            "capture_distances_m": list(self.capture_distances_m),
            "n_pursuers": list(self.n_pursuers),
            "protocol": self.protocol.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Grid:
        return cls(tuple(d["capture_distances_m"]), tuple(d["n_pursuers"]), Protocol(**d["protocol"]))


@dataclass
class CellResult:
    """One cell: its metrics, every episode's outcome, and optionally one recorded episode."""

    capture_distance_m: float
    n_pursuers: int
    metrics: CellMetrics
    outcomes: list[EpisodeOutcome]
    sample: Any = None  #: a ``mmots.rollout.EpisodeRecord`` (the first successful episode, else the first)
    seconds: float = math.nan  #: wall-clock of the cell (s)


@dataclass
class GridResult:
    """Every cell of one policy on one protocol (see :meth:`rows` for the tidy table)."""

    policy: str  #: the key used in tables ("dt", "bc", "sac", "scripted", ...)
    grid: Grid
    pipeline_seed: int = 0
    cells: list[CellResult] = field(default_factory=list)

    def cell(self, capture_distance_m: float, n_pursuers: int) -> CellResult:
        for c in self.cells:
            if c.capture_distance_m == capture_distance_m and c.n_pursuers == n_pursuers:
                return c
        raise KeyError((capture_distance_m, n_pursuers))

    def rows(self) -> list[dict[str, Any]]:
        """The tidy table: one dict per cell with the policy, evader, start, seed, cell and its metrics."""
        p = self.grid.protocol
        return [
            {
                "policy": self.policy,
                "evader": p.evader,
                "start": p.start,
                "pipeline_seed": self.pipeline_seed,
                "capture_distance_m": c.capture_distance_m,
                "n_pursuers": c.n_pursuers,
                **c.metrics.as_dict(),
                "seconds": c.seconds,
            }
            for c in self.cells
        ]

    def save(self, out_dir: str | Path) -> Path:
        """Write ``cells.csv``, ``outcomes.jsonl``, ``sample_episodes.json`` and, last (so that its presence says
        the others are complete), ``cells.json`` into ``out_dir``."""
        out = Path(out_dir)
        rows = self.rows()
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
        atomic_write_text(out / "cells.csv", buf.getvalue())
        lines = [
            json.dumps({"cell": [c.capture_distance_m, c.n_pursuers], "outcome": dataclasses.asdict(o)})
            for c in self.cells
            for o in c.outcomes
        ]
        atomic_write_text(out / "outcomes.jsonl", "\n".join(lines) + "\n")
        samples = [
            {"cell": [c.capture_distance_m, c.n_pursuers], "episode": record_to_json(c.sample)}
            for c in self.cells
            if c.sample is not None
        ]
        atomic_write_json(out / SAMPLES_FILE, {"samples": samples})
        atomic_write_json(
            out / "cells.json",
            {
                "policy": self.policy,
                "pipeline_seed": self.pipeline_seed,
                "grid": self.grid.to_dict(),
                "rows": rows,
            },
        )
        return out

    @classmethod
    def load(cls, out_dir: str | Path) -> GridResult:
        """Read what :meth:`save` wrote."""
        out = Path(out_dir)
        meta = json.loads((out / "cells.json").read_text())
        grid = Grid.from_dict(meta["grid"])
        outcomes: dict[tuple[float, int], list[EpisodeOutcome]] = {}
        for line in (out / "outcomes.jsonl").read_text().splitlines():
            if line:
                d = json.loads(line)
                key = (float(d["cell"][0]), int(d["cell"][1]))
                outcomes.setdefault(key, []).append(EpisodeOutcome(**d["outcome"]))
        samples: dict[tuple[float, int], EpisodeRecord] = {}
        samples_path = out / SAMPLES_FILE
        if samples_path.is_file():
            try:
                for s in json.loads(samples_path.read_text())["samples"]:
                    samples[(float(s["cell"][0]), int(s["cell"][1]))] = record_from_json(s["episode"])
            except (ValueError, KeyError, TypeError) as e:
                raise ValueError(f"{samples_path}: not a valid samples file ({type(e).__name__}: {e})") from e
        names = {f.name for f in dataclasses.fields(CellMetrics)}
        cells = []
        for r in meta["rows"]:
            key = (float(r["capture_distance_m"]), int(r["n_pursuers"]))
            cells.append(
                CellResult(
                    key[0],
                    key[1],
                    CellMetrics(**{k: r[k] for k in names if k in r}),
                    outcomes.get(key, []),
                    samples.get(key),
                    float(r.get("seconds", math.nan)),
                )
            )
        return cls(meta["policy"], grid, int(meta["pipeline_seed"]), cells)


def outcome_from_record(record: EpisodeRecord, dt_s: float) -> EpisodeOutcome:
    """Summarise one game-mode :class:`mmots.rollout.EpisodeRecord` (``dt_s``: seconds per env step)."""
    if record.outcome not in ("captured", "timeout", "pursuers_crashed", "evader_crashed"):
        raise ValueError(
            f"record: outcome {record.outcome!r} is not a game-mode outcome (evaluate in game mode)"
        )
    pursuers = record.pursuers
    return EpisodeOutcome(
        seed=int(record.seed),
        n_pursuers=len(pursuers),
        success=bool(record.success),
        steps=int(record.length),
        dt_s=float(dt_s),
        pursuers_crashed=int(sum(bool(record.collided[a]) for a in pursuers)),
        timeout=record.outcome == "timeout",
        min_separation_m=float(record.min_separation),
        evader_crashed=record.outcome == "evader_crashed",
        returns={a: float(v) for a, v in record.returns.items()},
        crash_causes={
            kind: sum(record.collided_with.get(a) == kind for a in pursuers if record.collided[a])
            for kind in CRASH_CAUSES
        },
    )


def evaluate_cell(
    policy: str | Policy,
    protocol: Protocol,
    capture_distance_m: float,
    n_pursuers: int,
    *,
    keep_sample: bool = False,
    progress: bool = False,
    backend: str | None = None,
) -> CellResult:
    """Fly ``policy`` on the protocol's episodes of one cell (all episodes batched in one call; ``backend``:
    the arena's physics, :mod:`mmots.envs.backends`)."""
    from mmots.rollout import run_episodes

    t0 = time.perf_counter()
    pol = _load_policy(policy) if isinstance(policy, str) else policy
    config = protocol.arena_config(capture_distance_m, n_pursuers)
    specs = protocol.episode_specs(n_pursuers)
    # record=False: outcomes, returns and positions only (observations of 100 x 3000 steps would not fit).
    records = run_episodes(
        config,
        pol,
        [s.seed for s in specs],
        options=[s.options for s in specs],
        record=False,
        progress=progress,
        backend=backend,
    )
    outcomes = [outcome_from_record(r, config.dt) for r in records]
    sample = None
    if keep_sample:
        sample = next((r for r, o in zip(records, outcomes) if o.success), records[0])
    return CellResult(
        capture_distance_m, n_pursuers, cell_metrics(outcomes), outcomes, sample, time.perf_counter() - t0
    )


@functools.lru_cache(maxsize=1)
def _load_policy(spec: str) -> Policy:
    # A worker process flies several cells of the same policy: load its weights once, not once per cell
    # (every run_episodes call resets the policy, so reuse is safe).
    return load_policy(spec)


def check_main_guard() -> None:
    """Raise at once (one line) when worker processes would re-run the calling script's top level.

    Worker processes are spawned: each one imports the ``__main__`` script again, so a script that calls
    :func:`evaluate_grid` with ``workers > 1`` outside an ``if __name__ == "__main__":`` block would start
    workers from every worker. A session with no script file (the REPL, a notebook) and a package's
    ``__main__`` module (which spawned processes do not re-run) need no guard.
    """
    import multiprocessing.process
    import sys

    inheriting = getattr(multiprocessing.process.current_process(), "_inheriting", False)
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if getattr(getattr(main, "__spec__", None), "name", "").endswith("__main__"):
        path = None
    guarded = True
    if not inheriting and path and str(path).endswith(".py") and Path(path).is_file():
        try:
            tree = ast.parse(Path(path).read_text(encoding="utf-8"))
        except (SyntaxError, UnicodeDecodeError, OSError):
            tree = None
        if tree is not None:
            guarded = any(
                isinstance(node, ast.If) and "__name__" in ast.unparse(node.test) for node in tree.body
            )
    if inheriting or not guarded:
        raise RuntimeError(
            f"workers > 1 spawns processes that re-import {Path(path or '__main__').name}: put the call under "
            '`if __name__ == "__main__":` (or pass workers=1)'
        )


def evaluate_grid(
    policy: str | Policy,
    grid: Grid,
    *,
    name: str | None = None,
    pipeline_seed: int = 0,
    workers: int = 1,
    progress: bool = True,
    progress_file: TextIO | None = None,
    sample_cells: Sequence[tuple[float, int]] = (FIGURE_CELL,),
    torch_threads: int | None = 1,
    checkpoint_dir: str | Path | None = None,
    checkpoint_key: Mapping[str, Any] | None = None,
    backend: str | None = None,
) -> GridResult:
    """Run ``policy`` over every cell of ``grid``.

    ``policy`` is a ``KIND:PATH`` string (see :func:`mmots.registry.load_policy`) or a :class:`Policy`.
    ``workers > 1`` runs cells in that many processes; it needs a string (a policy object runs in this
    process), and a script that calls it so needs an ``if __name__ == "__main__":`` guard
    (:func:`check_main_guard` says so at once). ``sample_cells`` are the cells whose first successful
    episode is kept for Fig. 6.
    ``torch_threads`` limits torch's intra-op threads while the grid runs (``None``: leave as it is): a
    small model's per-step forward pass is fastest with 1 thread on a few cores (``results/sizing.md``). With ``checkpoint_dir`` every finished cell is saved there (atomically, as it
    finishes) and an interrupted grid run again with the same arguments only runs the cells it had not
    finished: a saved cell is reused only when the policy spec, the grid, ``sample_cells`` and
    ``checkpoint_key`` (JSON, e.g. :func:`policy_files_key`: what the spec's files hold) are the same.
    ``backend`` is the arena's physics (:mod:`mmots.envs.backends`; ``None``: the 2-D arena); a saved cell
    of another backend is never reused. ``progress`` shows cells done/total under :func:`grid_label` on ``progress_file`` (default stderr): a
    bar on a terminal, one line per cell elsewhere (:func:`mmots._util.progress_bar`).
    """
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers: expected an integer >= 1, got {workers!r}")
    key = name or (
        policy.split(":", 1)[0] if isinstance(policy, str) else cast(str, getattr(policy, "name", "policy"))
    )
    keep = {(float(cd), int(n)) for cd, n in sample_cells}
    ident = {
        "policy": policy if isinstance(policy, str) else key,
        "grid": grid.to_dict(),
        "keep": sorted(keep),
    }
    if checkpoint_key is not None:
        ident["key"] = dict(checkpoint_key)
    if backend not in (None, "", "pymunk"):  # the 2-D arena's cells keep the keys they were saved with
        ident["backend"] = backend
    ckpt = Path(checkpoint_dir) if checkpoint_dir is not None else None
    done = _load_cells(ckpt, ident) if ckpt is not None else {}
    todo = [c for c in grid.cells if c not in done]
    label = grid_label(key, grid, pipeline_seed)
    bar = progress_bar(len(grid.cells), label, unit="cell", enabled=progress, file=progress_file)
    if done:
        bar.set_postfix_str(f"{len(done)} resumed")
        bar.update(len(done))

    def finish(res: CellResult) -> None:
        done[(res.capture_distance_m, res.n_pursuers)] = res
        if ckpt is not None:
            name = f"cell_{res.capture_distance_m:g}m_{res.n_pursuers}p.json"
            atomic_write_json(ckpt / name, {"ident": ident, "cell": cell_to_json(res)})
        m = res.metrics
        bar.set_postfix_str(
            f"last {res.capture_distance_m:g} m x {res.n_pursuers} pursuers: {m.success_rate:.0%} success"
        )
        bar.update(1)

    if workers > 1 and isinstance(policy, str) and len(todo) > 1:
        check_main_guard()
        ctx = get_context("spawn")  # fork after torch/pymunk are loaded is not safe
        with ProcessPoolExecutor(
            min(workers, len(todo)), mp_context=ctx, initializer=one_thread_per_worker
        ) as ex:
            try:
                with sigint_held():  # submit starts the workers; a Ctrl-C held meanwhile is raised here
                    futures = [
                        ex.submit(
                            evaluate_cell,
                            policy,
                            grid.protocol,
                            cd,
                            n,
                            keep_sample=(cd, n) in keep,
                            backend=backend,
                        )
                        for cd, n in todo
                    ]
                for fut in as_completed(futures):  # saved as each finishes: a kill loses only running cells
                    finish(fut.result())
            except BaseException:  # Ctrl-C (the workers ignore it) or a cell's error: no waiting for the rest
                terminate_pool(ex)
                raise
    elif todo:
        pol = load_policy(policy) if isinstance(policy, str) else policy
        with limit_torch_threads(torch_threads):
            for cd, n in todo:
                finish(evaluate_cell(pol, grid.protocol, cd, n, keep_sample=(cd, n) in keep, backend=backend))
    bar.close()
    return GridResult(key, grid, pipeline_seed, [done[c] for c in grid.cells])


#: folders and files of a policy directory that no policy kind flies (stage-1 checkpoints, logs, the model
#: card): not in its key
NOT_FLOWN = ("checkpoints", "tensorboard", "README.md")


def policy_files_key(spec: str) -> dict[str, str]:
    """``{path: sha256}`` for the first path named in ``spec`` (``sac:DIR``, ``dt:DIR``, ``shielded:sac:DIR``,
    ...) that exists: the SHA-256 of its files' SHA-256 listing (:func:`mmots._fs.tree_sha256`, without
    :data:`NOT_FLOWN` folders). ``{}`` for a kind without files (``scripted``). Used as the
    ``checkpoint_key`` of ``evaluate --out``, so that a cell saved before the model was replaced is not reused.
    """
    kind, _, seed = spec.partition(":")
    if kind.strip().lower() == "default":  # the shipped flight: the files of the spec it stands for
        from mmots.eval.default_flight import default_spec

        spec = default_spec(int(seed.strip() or 0)) if (seed.strip() or "0").isdigit() else spec
    rest = spec
    while ":" in rest:
        rest = rest.split(":", 1)[1]
        path = Path(rest)
        if rest and path.exists():
            return {rest: bytes_sha256(canonical_json(tree_sha256(path, exclude=NOT_FLOWN)).encode())}
    return {}


def _load_cells(ckpt: Path, ident: dict[str, Any]) -> dict[tuple[float, int], CellResult]:
    """The finished cells saved in ``ckpt`` by a run with the same policy and grid (others are ignored)."""
    out: dict[tuple[float, int], CellResult] = {}
    ident = json.loads(json.dumps(ident))  # as it reads back (tuples become lists)
    for path in sorted(ckpt.glob("cell_*.json")):
        try:
            saved = json.loads(path.read_text())
            if saved["ident"] != ident:
                continue
            res = cell_from_json(saved["cell"])
        except (ValueError, KeyError, TypeError) as e:
            warnings.warn(f"{path}: unreadable cell checkpoint, the cell runs again ({e})", stacklevel=3)
            continue
        out[(res.capture_distance_m, res.n_pursuers)] = res
    return out


def grid_label(policy: str, grid: Grid, pipeline_seed: int) -> str:
    """What a grid's progress is called: ``eval dt vs avoid, seed 0`` (policy, evader, pipeline seed)."""
    return f"eval {policy} vs {grid.protocol.evader}, seed {pipeline_seed}"


__all__ = [
    "FIGURE_CELL",
    "CellResult",
    "Grid",
    "GridResult",
    "evaluate_cell",
    "evaluate_grid",
    "outcome_from_record",
    "policy_files_key",
]
