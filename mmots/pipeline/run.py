"""The reproduce pipeline: stage 1 -> dataset -> stage 2 (+ BC) -> evaluation grid, for every pipeline seed.

``reproduce(profile, out_dir)`` runs, for each pipeline seed ``s`` of the :class:`Profile`:

1. ``sac``   stage 1, the MAISAC experts (``mmots.marl``), seed ``s``;
2. ``data``  the offline dataset collected with the best experts (``mmots.data``);
3. ``dt``    stage 2, the Decision Transformer (``mmots.dt``); ``bc``: behaviour cloning on the same table;
4. ``eval``  the Table 2 grid for every policy of the profile (``dt``, ``bc``, ``sac``, ``scripted``) on the
   protocol seeded with ``s``, plus the extra evader rows (``flee``, ``static``).

Every stage is a function ``(config, work_dir) -> artefact_dir`` run through :func:`mmots.pipeline.stages.run_stage`:
cached by a hash of its configuration (which includes the hashes of its inputs) under ``OUT/stages/`` and
resumed from its saved artefacts, so an interrupted run continues where it stopped and a finished stage is
never recomputed. Only the stages the chosen policies need are run (``scripted`` alone needs no training).

The training stages and the policies are the registered ones: :data:`mmots.registry.PIPELINE_STAGES`
(``sac``, ``data``, ``dt``, ``bc``) and :data:`mmots.registry.PIPELINE_POLICIES` (``dt``, ``bc``, ``sac``,
``scripted``). An offline algorithm is one module with its stage function plus two registrations: a
:class:`~mmots.registry.PipelineStage` reading ``data`` and a :class:`~mmots.registry.PipelinePolicy` flying
its artefact; a profile then lists it among its ``policies``.

The run then writes ``OUT/table2.md``, ``OUT/table2.csv``, ``OUT/cells.csv`` (the tidy per-seed table),
the figures ``OUT/fig4_sac_returns.png`` .. ``OUT/fig8_success_rate.png`` and ``OUT/run.json``
(configuration, git commit, library versions, machine, wall-clock per stage).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import os
import platform
import re
import subprocess
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

from mmots._config import Lax, NonNegativeInt, PositiveFloat, PositiveInt, config, from_mapping, overrides
from mmots._fs import atomic_write_json, atomic_write_text, claim_output_dir, releases_locks
from mmots._util import library_versions, set_torch_threads
from mmots.data.config import CollectConfig
from mmots.dt.config import DTConfig
from mmots.envs.config import ArenaOverrides
from mmots.eval.grid import FIGURE_CELL, Grid, GridResult, evaluate_grid, grid_label
from mmots.eval.protocol import Protocol
from mmots.eval.tables import policy_label, write_table2
from mmots.marl.config import TrainSACConfig
from mmots.pipeline.backends import Backend, StageTask, get_backend, task_for
from mmots.pipeline.stages import StageFn, StageRun, load_stage, run_stage, stage_dir
from mmots.registry import EVADER_BEHAVIOURS, OBSTACLE_LAYOUTS, PIPELINE_POLICIES, PIPELINE_STAGES

#: the policies of Table 2 in the paper-literal reading (MAIDT and BC on stage 1's 2-vs-2 training data)
PAPER_LITERAL_POLICIES = ("dt", "bc", "sac", "scripted")
#: the policies of Table 2 by default: the shipped flight (``default``: the team MAIDT behind the radar safety
#: filter, :mod:`mmots.eval.default_flight`), MAIDT, BC and 10 % BC (CORL's filtered BC: MAIDT must beat it to
#: claim that return conditioning helps) with one model per team size (:class:`TeamData`) beside the
#: paper-literal MAIDT (its own column), the experts and the scripted baseline
POLICIES = ("default", "dt-team", "bc-team", "bc10-team", "dt", "sac", "scripted")
#: the policies of the ``clutter`` profile: MAIDT and the experts trained on random clutter, each
#: bare and behind the collision shield, and the scripted pursuer with detours
CLUTTER_POLICIES = ("dt-team", "dt-team-shielded", "sac", "sac-shielded", "scripted-detour")
#: the cluttered evaluation rows: ``Profile.extra_layouts`` flown against ``avoid`` on protocol seed
#: ``CLUTTER_PROTOCOL_SEED + s``, 50 episodes per cell and seed (the CPU budget; Table 2's cells keep 100)
CLUTTER_LAYOUTS = ("cluttered", "cluttered_random")
CLUTTER_EPISODES = 50


@config
class TeamData:
    """The stage-2 data of each team size (the ``team_data`` stage).

    The paper's Fig. 5 caption ("the MAIDT model when the target distance is 8 m and the number of PUAVs is
    4") reads as a model per team size. For every team size ``n`` of the grid, π* (stage 1's best policies)
    flies ``episodes`` games of ``n`` pursuers against one evader of each behaviour in ``evaders``, at
    ``capture_distance_m``, from the profile's start states (Fig. 6 with its jitter), with collection seeds
    (``mmots.data.collect.collection_seed``: a stream disjoint from the protocol's, asserted in
    ``tests/test_team_data.py``). ``team_dt`` / ``team_bc`` train one model per table and ``team:DIR`` flies
    each cell with the model of its team size. Chosen from ``results/stage2_levers/levers.md``, row
    ``team-data`` against row ``paper-literal``.
    """

    episodes: PositiveInt = 100
    """games per team size and evader behaviour: 100, chosen from ``results/stage2_levers/levers.md``, rows
    ``team-data`` and ``episodes-300`` (300 games, same training steps)"""
    capture_distance_m: PositiveFloat = 8.0
    """capture distance of the collected games (m; the Fig. 5 caption's 8 m)"""
    evaders: Annotated[tuple[str, ...], Lax] = ("avoid",)
    """evader behaviours of the games, one block of ``episodes`` each. ``("avoid",)`` was chosen over
    ``("avoid", "flee")`` from ``results/stage2_levers/levers.md``, rows ``team-data`` and ``flee-data``"""

    expert: Literal["best", "evaluated"] = "best"
    """the π* that flies the games: ``best`` (stage 1's best training episode, the paper's) or
    ``evaluated`` (the candidate policy set with the highest success in ``expert_episodes`` selection games
    per team size, :func:`mmots.eval.expert.select_expert`). ``best`` stays the default, chosen from
    ``results/stage2_levers/`` (``README.md``, rows ``expert-eval`` and ``expert-top5``; the selections are in
    ``expert_selection.csv``)"""
    expert_episodes: PositiveInt = 20
    """selection games per team size and candidate when ``expert="evaluated"``"""
    arena: ArenaOverrides = field(default_factory=dict)
    """``ArenaConfig`` fields of the collected games over the profile's (e.g. ``{"obstacles":
    "cluttered_random", "n_random_obstacles": 30}``: a new cluttered layout every game, the ``clutter-data``
    lever); the grid's team size, capture distance, evader, starts and step limit stay the stage's own. Empty
    (the default) stays out of the stage's cache key. Empty stays the default, chosen from
    ``results/stage2_levers/levers.md``, row ``clutter-data`` (fewer obstacle crashes on the cluttered rows,
    lower success on Table 2's cells; ``results/clutter/README.md``)"""

    def _check(self) -> None:
        if self.arena:
            from mmots.envs.config import ArenaConfig

            try:
                ArenaConfig.from_dict(dict(self.arena))
            except ValueError as e:
                raise ValueError(f"arena.{e}") from e
        if not self.evaders or len(set(self.evaders)) != len(self.evaders):
            raise ValueError(f"evaders: expected distinct evader behaviours, got {self.evaders!r}")
        for evader in self.evaders:
            if evader not in EVADER_BEHAVIOURS:
                raise ValueError(
                    f"evaders: unknown behaviour {evader!r}; known: {', '.join(EVADER_BEHAVIOURS.names())}"
                )


@config
class Profile:
    """Everything a reproduce run does; the presets are in :data:`PROFILES`.

    ``sac``, ``data``, ``dt`` and ``bc`` are the stages' own typed configs (a dict is accepted and converted,
    so a misspelled key fails here, not when its stage starts); the pipeline sets their seed, arena and
    inputs per run. A stage's cache key holds only what its config changes from the defaults
    (:func:`mmots._config.overrides`, :meth:`options`).
    """

    name: str
    """profile name (``smoke``, ``quick``, ``full``, or your own)"""
    seeds: Annotated[tuple[NonNegativeInt, ...], Lax] = (0, 1, 2)
    """pipeline seeds (each one trains, collects, trains stage 2 and evaluates anew)"""
    policies: Annotated[tuple[str, ...], Lax] = POLICIES
    """policies evaluated side by side (:data:`mmots.registry.PIPELINE_POLICIES` names: ``dt`` MAIDT, ``bc``,
    ``sac`` experts, ``scripted``, ...)"""
    arena: ArenaOverrides = field(default_factory=dict)
    """``ArenaConfig`` fields shared by every stage (e.g. a shorter ``max_steps`` in the smoke profile)"""
    sac: Annotated[TrainSACConfig, from_mapping(TrainSACConfig, TrainSACConfig.from_dict)] = field(
        default_factory=TrainSACConfig
    )
    """stage 1 (``mmots.marl``); its seed and arena are the pipeline's"""
    data: Annotated[CollectConfig, from_mapping(CollectConfig)] = field(default_factory=CollectConfig)
    """the collection (``mmots.data``); its policies, seed and arena are the pipeline's"""
    dt: Annotated[DTConfig, from_mapping(DTConfig)] = field(default_factory=DTConfig)
    """stage 2, MAIDT; its seed is the pipeline's"""
    bc: Annotated[DTConfig, from_mapping(DTConfig)] = field(default_factory=DTConfig)
    """the behaviour-cloning baseline (a ``DTConfig``; ``return_conditioned`` is forced off)"""
    team_data: Annotated[TeamData, from_mapping(TeamData)] = field(default_factory=TeamData)
    """the per-team-size tables of the ``dt-team``/``bc-team``/``bc10-team`` policies (``team_data`` stage)"""
    bc10: Annotated[DTConfig, from_mapping(DTConfig)] = field(
        default_factory=lambda: DTConfig(top_fraction=0.1)
    )
    """filtered behaviour cloning (CORL's "10 % BC", the ``bc10-team`` policy): BC on the best
    ``top_fraction`` of each team table's training episodes"""
    capture_distances_m: Annotated[tuple[PositiveFloat, ...], Lax] = (6.0, 7.0, 8.0)
    """capture distances of the grid (m)"""
    n_pursuers: Annotated[tuple[PositiveInt, ...], Lax] = (2, 3, 4)
    """team sizes of the grid"""
    episodes: PositiveInt = 100
    """evaluation episodes per cell and seed"""
    start: Literal["fig6", "random"] = "fig6"
    """evaluation start states (``Protocol.start``)"""
    start_jitter_m: float = 5.0
    """fig6 start jitter per coordinate (m, ``Protocol.start_jitter_m``)"""
    eval_max_steps: PositiveInt = 3000
    """step limit of an evaluation episode"""
    extra_evaders: Annotated[tuple[str, ...], Lax] = ("flee", "static")
    """evader behaviours evaluated as extra rows, besides the default ``avoid``"""
    extra_policies: Annotated[tuple[str, ...], Lax] = (
        "default",
        "dt-team",
        "bc-team",
        "dt",
        "sac",
        "scripted",
    )
    """the policies evaluated against the extra evaders"""
    extra_episodes: PositiveInt = 100
    """evaluation episodes per cell and seed of the extra rows"""
    extra_layouts: Annotated[tuple[str, ...], Lax] = ()
    """obstacle layouts (e.g. ``cluttered``, ``cluttered_random``) flown by ``layout_policies`` against the
    ``avoid`` evader on protocol seed ``CLUTTER_PROTOCOL_SEED + seed``: Table 2's extra rows (its ``layout`` column), their
    per-seed cells in ``layouts.csv`` beside ``cells.csv``"""
    layout_episodes: PositiveInt | None = None
    """evaluation episodes per cell and seed of the ``extra_layouts`` rows (``None``: ``extra_episodes``)"""
    layout_policies: Annotated[tuple[str, ...], Lax] | None = None
    """the policies flown on the ``extra_layouts`` rows (``None``: ``extra_policies``)"""
    workers: PositiveInt = 2
    """worker processes: the training stages of the seeds side by side, the cells of an evaluation grid"""
    torch_threads: PositiveInt = 1
    """torch intra-op threads for the whole run (1: the fastest for these small models, ``results/sizing.md``)"""

    def _check(self) -> None:
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds: expected distinct pipeline seeds, got {self.seeds!r}")
        for name in ("policies", "extra_policies", "layout_policies"):
            for p in getattr(self, name) or ():
                if p not in PIPELINE_POLICIES:
                    known = ", ".join(PIPELINE_POLICIES.names())
                    raise ValueError(f"{name}: unknown pipeline policy {p!r}; known: {known}")
        if not self.policies:
            raise ValueError("policies: at least one policy is needed")
        for evader in self.extra_evaders:
            if evader not in EVADER_BEHAVIOURS or evader == "avoid":
                others = [e for e in EVADER_BEHAVIOURS.names() if e != "avoid"]
                raise ValueError(f"extra_evaders: expected some of {', '.join(others)}, got {evader!r}")
        for layout in self.extra_layouts:
            if layout not in OBSTACLE_LAYOUTS:
                raise ValueError(
                    f"extra_layouts: unknown layout {layout!r}; known: {OBSTACLE_LAYOUTS.names()}"
                )
        self.protocol(0)  # validates the evaluation fields

    def options(self, stage: str) -> dict[str, Any]:
        """The part of stage ``stage``'s cache key that this profile sets: its config's changes from the
        defaults (``{"max_steps": 500}``; ``{}`` for a preset that changes nothing)."""
        return overrides(getattr(self, stage))

    def team_options(self) -> dict[str, Any]:
        """The ``team_data`` stage's options: what it collects for every team size of the grid."""
        chosen = dataclasses.asdict(self.team_data)
        # the default expert and arena stay out of the key (``expert_episodes`` counts only for ``evaluated``)
        if self.team_data.expert == "best":
            del chosen["expert"], chosen["expert_episodes"]
        if not self.team_data.arena:
            del chosen["arena"]
        return {
            **chosen,
            "evaders": list(self.team_data.evaders),
            "n_pursuers": list(self.n_pursuers),
            "start": self.start,
            "start_jitter_m": self.start_jitter_m,
            "max_steps": self.eval_max_steps,
        }

    def protocol(self, seed: int, evader: str = "avoid", layout: str | None = None) -> Protocol:
        """The evaluation protocol of pipeline seed ``seed`` (on an extra ``layout``: its own seeds)."""
        arena = {k: v for k, v in self.arena.items() if k not in ("max_steps",)}
        if layout is not None:
            from mmots.envs.layouts_clutter import CLUTTER_PROTOCOL_SEED  # numba (lidar): only when used

            arena, seed = {**arena, "obstacles": layout}, CLUTTER_PROTOCOL_SEED + seed
        if layout is not None:
            episodes = self.layout_episodes or self.extra_episodes
        else:
            episodes = self.episodes if evader == "avoid" else self.extra_episodes
        return Protocol(
            episodes=episodes,
            seed=seed,
            start=self.start,
            start_jitter_m=self.start_jitter_m,
            evader=evader,
            max_steps=self.eval_max_steps,
            arena=arena,
        )

    def grid(self, seed: int, evader: str = "avoid", layout: str | None = None) -> Grid:
        return Grid(self.capture_distances_m, self.n_pursuers, self.protocol(seed, evader, layout))

    def replace(self, **changes: Any) -> Profile:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The profile as ``run.json`` records it: every stage config as its :meth:`options`."""
        d = dataclasses.asdict(self)
        d.update({stage: self.options(stage) for stage in ("sac", "data", "dt", "bc", "bc10")})
        d["team_data"] = self.team_options()
        return d


#: the smoke profile's stage-2 models (MAIDT and BC alike): a few seconds of training
#: the quick profile's DT/BC: the default model, 200 steps, held-out loss every 50
_QUICK_DT = DTConfig(max_steps=200, eval_steps=50, warmup_steps=50)
_TINY_DT = DTConfig(
    max_steps=20,
    batch_size=8,
    hidden_size=32,
    n_layer=1,
    context_length=5,
    eval_steps=10,
    logging_steps=5,
    warmup_steps=5,
)


class _Presets(Mapping[str, Profile]):
    """The preset profiles, each built (and validated) when first asked for: the smoke preset's SAC
    arguments are checked against stable-baselines3, which importing this module should not pay for."""

    def __init__(self, factories: Mapping[str, Callable[[], Profile]]) -> None:
        self._factories = dict(factories)
        self._built: dict[str, Profile] = {}

    def __getitem__(self, name: str) -> Profile:
        if name not in self._built:
            self._built[name] = self._factories[name]()
        return self._built[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._factories)

    def __len__(self) -> int:
        return len(self._factories)


PROFILES: Mapping[str, Profile] = _Presets(
    {
        # CI: every stage runs, tiny; checks plumbing, not results.
        "smoke": lambda: Profile(
            name="smoke",
            seeds=(0,),
            arena={"max_steps": 100},
            sac=TrainSACConfig(
                timesteps=300,
                checkpoint_every=1000,
                sac={
                    "learning_starts": 100,
                    "batch_size": 32,
                    "buffer_size": 5000,
                    "policy_kwargs": {"net_arch": [32, 32]},
                },
            ),
            data=CollectConfig(episodes=2),
            dt=_TINY_DT,
            bc=_TINY_DT,
            episodes=2,
            eval_max_steps=100,
            team_data=TeamData(episodes=2),
            bc10=_TINY_DT.replace(top_fraction=0.5),
            extra_evaders=("flee",),
            extra_policies=("scripted",),
            extra_episodes=2,
            workers=1,
        ),
        # Every stage of the full run, small: a plumbing check (its wall-clock is in the README). One seed,
        # 3k joint steps of stage 1, 200 DT/BC steps per model (the team stages train one model per team
        # size: most of the run), 10 episodes per cell of at most 600 steps (300 s), 5 per flee cell.
        "quick": lambda: Profile(
            name="quick",
            seeds=(0,),
            arena={"max_steps": 1000},
            sac=TrainSACConfig(timesteps=3000, checkpoint_every=10),
            data=CollectConfig(episodes=20),
            dt=_QUICK_DT,
            bc=_QUICK_DT,
            bc10=_QUICK_DT.replace(top_fraction=0.1),
            team_data=TeamData(episodes=20),
            episodes=10,
            eval_max_steps=600,
            extra_evaders=("flee",),
            extra_episodes=5,
        ),
        # The paper's protocol: 3 pipeline seeds x 9 cells x 100 episodes (the committed run is
        # results/run.json). Stage 1 gets the 100k joint steps of results/models/sac-experts-seed0/config.json,
        # stage 2 the paper's 5000 iterations; collection and the SAC hyper-parameters are those packages'
        # defaults. 100k joint steps, not the paper's 150 episodes: chosen from
        # results/stage2_levers/levers.md, rows "sac-150-episodes" and "sac-150-experts".
        "full": lambda: Profile(name="full", sac=TrainSACConfig(timesteps=100_000)),
        # The paper-literal reading, kept runnable: MAIDT and BC trained on stage 1's 2-vs-2 training-mode
        # data, one model for every team size.
        "paper-literal": lambda: Profile(
            name="paper-literal",
            sac=TrainSACConfig(timesteps=100_000),
            policies=PAPER_LITERAL_POLICIES,
            extra_policies=("dt", "scripted"),
        ),
        # The full profile with stage 1 and the team games on random clutter (train_on_clutter),
        # flown bare and behind the shield on Table 2's cells and on its cluttered rows (no flee/static rows).
        # Not the default: results/clutter/README.md has what it gains in clutter and costs on Table 2.
        "clutter": lambda: train_on_clutter(
            Profile(
                name="clutter",
                sac=TrainSACConfig(timesteps=100_000),
                policies=CLUTTER_POLICIES,
                extra_evaders=(),
                extra_policies=CLUTTER_POLICIES,
                extra_layouts=CLUTTER_LAYOUTS,
                layout_episodes=CLUTTER_EPISODES,
            )
        ),
    }
)


def train_on_clutter(p: Profile, stage1: bool = True, games: bool = True) -> Profile:
    """``p`` with stage 1 and/or the team games on random cluttered layouts (the ``clutter`` levers' switch).

    Stage 1 gets :data:`~mmots.envs.layouts_clutter.CLUTTER_STAGE1_ARENA` over its arena: a new seeded
    ``cluttered_random`` layout of 2 corridor blockers + 30 obstacles every episode, half of the targets'
    starts and respawns behind an obstacle. The team games (``TeamData.arena``) fly the same layouts without
    the hidden targets (their Fig. 6 starts have nothing to hide). Levers ``clutter-experts``/``clutter-data``
    of ``results/stage2_levers/`` and the ``clutter`` profile are this function.
    """
    from mmots.envs.layouts_clutter import CLUTTER_STAGE1_ARENA  # numba (lidar): only when used

    if stage1:
        p = p.replace(sac=p.sac.replace(arena={**p.sac.arena, **CLUTTER_STAGE1_ARENA}))
    if games:
        games_arena = {k: v for k, v in CLUTTER_STAGE1_ARENA.items() if k != "hidden_target_fraction"}
        p = p.replace(team_data=dataclasses.replace(p.team_data, arena={**p.team_data.arena, **games_arena}))
    return p


def get_profile(name: str) -> Profile:
    """The preset :class:`Profile` called ``name``."""
    if name not in PROFILES:
        raise ValueError(f"profile: expected one of {sorted(PROFILES)}, got {name!r}")
    return PROFILES[name]


# --------------------------------------------------------------------------------------------- stages
def _input(config: Mapping[str, Any], name: str) -> Path:
    return Path(config["inputs"][name])


def stage_sac(config: Mapping[str, Any], work: Path) -> Path:
    """Stage 1: train the MAISAC experts (``mmots.marl.train_sac``); returns the ``train-sac`` directory.

    An interrupted run resumes from its last whole-team checkpoint inside ``work``.
    """
    from mmots.marl.config import TrainSACConfig
    from mmots.marl.train import train_sac

    opts = dict(config["options"])
    arena = {**dict(opts.pop("arena", {})), **dict(config["arena"])}
    cfg = TrainSACConfig.from_dict(
        {
            **opts,
            "arena": arena,
            "seed": int(config["seed"]),
            "progress_bar": bool(config.get("progress", False)),
        }
    )
    from mmots.marl.outputs import run_complete

    out = work / "run"
    if not run_complete(out):
        train_sac(cfg, out, resume=True)  # with no checkpoint yet, resume=True starts fresh
    return out


def stage_data(config: Mapping[str, Any], work: Path) -> Path:
    """Collect the offline dataset with the best stage-1 experts (``mmots.data.collect``); returns its directory."""
    from mmots.data.collect import CollectConfig, collect_to_disk

    opts = dict(config["options"])
    arena = {**dict(opts.pop("arena", {})), **dict(config["arena"])}
    cfg = CollectConfig(
        **{**opts, "policies": str(_input(config, "sac")), "seed": int(config["seed"]), "arena": arena}
    )
    from mmots.data.io import is_dataset_dir

    out = work / "dataset"
    if not is_dataset_dir(out):  # saved atomically: a manifest means a complete table
        collect_to_disk(cfg, out, overwrite=True, progress=bool(config.get("progress", False)))
    return out


def _train_stage2(config: Mapping[str, Any], work: Path, bc: bool) -> Path:
    from mmots.dt.config import DTConfig
    from mmots.dt.train import train_bc, train_dt

    fields = {**config["options"], "seed": int(config["seed"])}
    train = train_bc if bc else train_dt
    from mmots.dt.model import is_model_dir

    out = work / "model"
    if not is_model_dir(out):  # train_dt commits atomically: a manifest means a finished model
        train(
            str(_input(config, "data")), out, DTConfig(**fields), progress=bool(config.get("progress", False))
        )
    return out


def stage_dt(config: Mapping[str, Any], work: Path) -> Path:
    """Stage 2: train MAIDT on the dataset; returns the model directory ``dt:DIR`` loads."""
    return _train_stage2(config, work, bc=False)


def stage_bc(config: Mapping[str, Any], work: Path) -> Path:
    """The behaviour-cloning baseline on the same dataset; returns the model directory ``bc:DIR`` loads."""
    return _train_stage2(config, work, bc=True)


def stage_team_data(config: Mapping[str, Any], work: Path) -> Path:
    """Collect one table per team size (:class:`TeamData`): π* of ``sac`` flies the games of ``n`` pursuers
    into ``work/n<N>/``; returns ``work``."""
    from mmots.data.collect import CollectConfig, collect_to_disk
    from mmots.data.io import is_dataset_dir
    from mmots.dt.team import team_member_dir

    opts = dict(config["options"])
    evaders = list(opts["evaders"])
    shared = {k: v for k, v in dict(config["arena"]).items() if k != "max_steps"}
    shared.update(dict(opts.get("arena", {})))  # TeamData.arena: the games' own layout
    tiers: tuple[str, ...] = ("expert",)  # stage 1's best/
    if opts.get("expert", "best") == "evaluated":
        tiers = (f"expert=sac:{_choose_expert(config, opts, shared, work)}",)
    for n in opts["n_pursuers"]:
        arena = {
            **shared,
            "n_pursuers": int(n),
            "n_evaders": 1,
            "capture_distance": float(opts["capture_distance_m"]),
            "evader": evaders[0],
            "start": opts["start"],
            "start_jitter": float(opts["start_jitter_m"]),
            "max_steps": int(opts["max_steps"]),
        }
        cfg = CollectConfig(
            policies=str(_input(config, "sac")),
            episodes=int(opts["episodes"]),
            mode="game",
            seed=int(config["seed"]),
            arena=arena,
            evaders=tuple(evaders) if len(evaders) > 1 else (),
            tiers=tiers,
        )
        out = team_member_dir(work, n)
        if not is_dataset_dir(out):  # saved atomically: a manifest means a complete table
            collect_to_disk(cfg, out, overwrite=True, progress=bool(config.get("progress", False)))
    return work


def _choose_expert(
    config: Mapping[str, Any], opts: Mapping[str, Any], arena: Mapping[str, Any], work: Path
) -> Path:
    """π* by evaluation (``TeamData.expert="evaluated"``): the chosen policy set of the ``sac`` run, with
    every candidate's selection games in ``work/expert.csv`` (kept, so a resumed stage does not fly them again)."""
    import csv

    from mmots.eval.expert import select_expert
    from mmots.marl.outputs import policy_candidates

    table = work / "expert.csv"
    if table.is_file():  # by candidate name: the stage cache may have moved since
        with table.open(newline="") as f:
            chosen = [r["candidate"] for r in csv.DictReader(f) if r["chosen"] == "True"]
        found = dict(policy_candidates(_input(config, "sac")))
        if chosen and chosen[0] in found:
            return found[chosen[0]]
    path, rows = select_expert(
        _input(config, "sac"),
        [int(n) for n in opts["n_pursuers"]],
        episodes=int(opts["expert_episodes"]),
        capture_distance_m=float(opts["capture_distance_m"]),
        evader=str(opts["evaders"][0]),
        start=opts["start"],
        start_jitter_m=float(opts["start_jitter_m"]),
        max_steps=int(opts["max_steps"]),
        arena=arena,
        progress=bool(config.get("progress", False)),
    )
    work.mkdir(parents=True, exist_ok=True)
    _write_rows(table, rows)
    return path


def _train_team(config: Mapping[str, Any], work: Path, bc: bool) -> Path:
    from mmots.dt.config import DTConfig
    from mmots.dt.team import team_member_dir, train_team
    from mmots.dt.train import train_bc, train_dt

    fields = {**config["options"], "seed": int(config["seed"])}
    tables = _input(config, "team_data")
    sizes = sorted(int(p.name[1:]) for p in tables.iterdir() if p.is_dir() and p.name[1:].isdigit())
    return train_team(
        {n: team_member_dir(tables, n) for n in sizes},
        work / "team",
        train_bc if bc else train_dt,
        DTConfig(**fields),
        policy="bc" if bc else "dt",
        progress=bool(config.get("progress", False)),
    )


def stage_team_dt(config: Mapping[str, Any], work: Path) -> Path:
    """MAIDT per team size on the ``team_data`` tables; returns the team directory ``team:DIR`` flies."""
    return _train_team(config, work, bc=False)


def stage_team_bc(config: Mapping[str, Any], work: Path) -> Path:
    """BC per team size on the ``team_data`` tables (``bc`` options; ``bc10`` options: 10 % BC)."""
    return _train_team(config, work, bc=True)


def policy_spec(policy: str, inputs: Mapping[str, str]) -> str:
    """The ``KIND:PATH`` string of pipeline policy ``policy`` given the artefact paths of its training stages."""
    entry = PIPELINE_POLICIES.get(policy)
    return entry.spec.format(artefact=inputs[entry.stage]) if entry.stage else entry.spec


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


def stage_eval(config: Mapping[str, Any], work: Path) -> Path:
    """Evaluate one policy over the grid; writes a :class:`~mmots.eval.grid.GridResult` into ``work``."""
    grid = Grid.from_dict(config["grid"])
    result = evaluate_grid(
        policy_spec(config["policy"], config["inputs"]),
        grid,
        name=config["policy"],
        pipeline_seed=int(config["seed"]),
        workers=int(config.get("workers_per_grid", 1)),
        checkpoint_dir=work / "cells",  # an interrupted grid resumes cell by cell
        progress=bool(config.get("progress", False)),
    )
    return result.save(work)


#: the evaluation stage (the training stages are in :data:`mmots.registry.PIPELINE_STAGES`)
EVAL_STAGE = "eval"
#: the version of the stage cache keys, recorded in ``run.json``. Bump it with any change that gives a stage
#: another artefact for the same configuration, or another key for an unchanged one: every key then moves,
#: so no cache resumes into the artefacts of the old code. Version 1's keys hold no version field (the
#: scheme of the committed runs); later versions hash ``key_version`` into every stage's key.
STAGE_KEY_VERSION = 1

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


# --------------------------------------------------------------------------------------------- the run
@dataclass
class ReproduceResult:
    """What :func:`reproduce` produced."""

    out_dir: Path
    rows: list[dict[str, Any]]
    stages: list[StageRun]
    files: dict[str, Path]


@dataclass(frozen=True)
class _Job:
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


def _job(name: str, config: dict[str, Any], inputs: Mapping[str, StageRun], label: str = "") -> _Job:
    keyed = _keyed(config, {k: r.key for k, r in inputs.items()})
    return _Job(name, keyed, {k: str(r.artefact) for k, r in inputs.items()}, label or name)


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
    return load_stage(root, stage, _job(stage, stage_config(prof, stage, seed), inputs).config)


def _run_job(root: Path, job: _Job, fn: StageFn, extras: Mapping[str, Any], log: Any) -> StageRun:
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


def _run_phase(
    root: Path,
    jobs: Sequence[_Job],
    fns: Mapping[str, StageFn],
    extras: Mapping[str, Any],
    workers: int,
    log: Any,
    on_done: Callable[[_Job, StageRun], None] | None = None,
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
                        i, job.label, _run_job, (root, job, fns[job.name], more, task_log), job.config, more
                    )
                )
        return tasks

    for i, run in runner.run(ready(), min(workers, len(pending)), ready):
        done[i] = run
        if on_done:
            on_done(jobs[i], run)
    return [done[i] for i in range(len(jobs))]


def _training_jobs(
    prof: Profile, levels: Sequence[Sequence[str]], root: Path
) -> tuple[list[tuple[int, str]], list[_Job], list[dict[str, int]]]:
    """The training stages of every seed as one graph: ``(seed, stage)`` pairs level by level (stage 1 of
    every seed first), each pair's job keyed on its inputs' keys (computed from their configurations, so
    before they run), and ``needs``: each input's index in that list."""
    pairs = [(s, k) for level in levels for s in prof.seeds for k in level]
    index = {pair: n for n, pair in enumerate(pairs)}
    keys: dict[tuple[int, str], str] = {}
    jobs: list[_Job] = []
    needs: list[dict[str, int]] = []
    for s, k in pairs:
        inputs = PIPELINE_STAGES.get(k).inputs
        config = _keyed(stage_config(prof, k, s), {i: keys[(s, i)] for i in inputs})
        keys[(s, k)] = stage_dir(root, k, config)[0]
        jobs.append(_Job(k, config, {}, f"{k} seed {s}"))
        needs.append({i: index[(s, i)] for i in inputs})
    return pairs, jobs, needs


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
        for evader in ("avoid", *prof.extra_evaders)
        for policy in (prof.policies if evader == "avoid" else prof.extra_policies)
    ] + [(s, "avoid", p, lay) for s in prof.seeds for lay in prof.extra_layouts for p in on_layouts]
    total = len(prof.seeds) * sum(len(level) for level in levels) + len(evals)
    finished = 0

    def count(job: _Job, run: StageRun) -> None:  # the pipeline's own progress: stages done/total
        nonlocal finished
        finished += 1
        if log:
            how = "cached" if run.cached else f"{run.seconds:.0f} s"
            log(f"reproduce: {finished}/{total} stages done ({job.label}: {how})")

    def phase(
        jobs: Sequence[_Job],
        workers: int = prof.workers,
        needs: Sequence[Mapping[str, int]] | None = None,
        **more: Any,
    ) -> list[StageRun]:
        done = _run_phase(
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
    pairs, jobs, needs = _training_jobs(prof, levels, root)
    for (s, k), r in zip(pairs, phase(jobs, needs=needs)):
        trained[s][k] = r

    jobs = [
        _job(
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
        _write_rows(out / "layouts.csv", layout_rows)
    files = write_report(out, prof, rows, results, runs, time.perf_counter() - t_start, layout_rows)
    if log:
        log(f"reproduce: wrote {', '.join(sorted(p.name for p in files.values()))} to {out}")
    return ReproduceResult(out, rows, runs, files)


# --------------------------------------------------------------------------------------------- the report
def write_report(
    out: Path,
    prof: Profile,
    rows: Sequence[Mapping[str, Any]],
    results: Sequence[GridResult],
    runs: Sequence[StageRun],
    wall_s: float,
    layout_rows: Sequence[Mapping[str, Any]] = (),
) -> dict[str, Path]:
    """Write the tables, the figures and ``run.json`` of a finished pipeline. ``layout_rows`` (the cells of
    the extra layouts, each naming its ``layout``) are Table 2's extra rows; the figures and ``cells.csv``
    hold Table 2's own layout only."""
    from mmots.eval import figures

    files: dict[str, Path] = {}
    files["table2_md"], files["table2_csv"] = write_table2([*rows, *layout_rows], out)
    files["cells_csv"] = _write_rows(out / "cells.csv", rows)

    sac_runs = [r for r in runs if r.name == "sac"]
    from mmots.dt.model import training_history
    from mmots.marl.outputs import episodes_csv

    csvs = [p for r in sac_runs if (p := episodes_csv(r.artefact)) is not None]
    if csvs:
        files["fig4"] = figures.fig4_sac_returns(csvs, out / "fig4_sac_returns.png")
    # Fig. 5 is the paper's "MAIDT model when the target distance is 8 m and the number of PUAVs is 4": the
    # largest team's model of the default MAIDT when there is one, else the paper-literal MAIDT
    team_runs = [r for r in runs if r.name == "team_dt"]
    dt_runs = [r for r in runs if r.name == "dt"]
    history: list[dict[str, Any]] = []
    if team_runs:
        from mmots.dt.team import read_team, team_member_dir

        largest = max(read_team(team_runs[0].artefact)["team_sizes"])
        history = training_history(team_member_dir(team_runs[0].artefact, largest))
    elif dt_runs:
        history = training_history(dt_runs[0].artefact)
    if history:
        files["fig5"] = figures.fig5_dt_loss(history, out / "fig5_dt_loss.png")
    # Figs. 6 and 7 show MAIDT (the paper's subject) on the paper's example cell, else the first policy.
    featured = _featured(results, prof)
    if featured is not None:
        cell = featured.cell(*FIGURE_CELL) if FIGURE_CELL in _cells(featured) else featured.cells[-1]
        label = f"{policy_label(featured.policy)}, {cell.capture_distance_m:g} m, {cell.n_pursuers} pursuers, seed {featured.pipeline_seed}"
        if cell.sample is not None:
            files["fig6"] = figures.fig6_trajectory(
                cell.sample,
                featured.grid.protocol.arena_config(cell.capture_distance_m, cell.n_pursuers),
                out / "fig6_trajectory.png",
                title=f"Fig. 6 — one evaluation episode ({label})",
            )
        files["fig7"] = figures.fig7_per_uav_returns(
            [o.returns for o in cell.outcomes],
            out / "fig7_per_uav_returns.png",
            title=f"Fig. 7 — return of each UAV over the evaluation episodes ({label})",
        )
    files["fig8"] = figures.fig8_success_bars(rows, out / "fig8_success_rate.png")
    files["run_json"] = atomic_write_json(out / "run.json", run_info(prof, runs, wall_s))
    from mmots.eval.report import ANIMATION_NAME, write_html_report

    files["report"] = write_html_report(out, results, prof.policies)  # report.html + fig6_trajectory.gif
    if (out / ANIMATION_NAME).is_file():
        files["animation"] = out / ANIMATION_NAME  # so that "wrote ..." names it too
    return files


def _write_rows(path: Path, rows: Sequence[Mapping[str, Any]]) -> Path:
    """The tidy per-seed cell rows as a CSV file."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return atomic_write_text(path, buf.getvalue())


def _cells(result: GridResult) -> set[tuple[float, int]]:
    return {(c.capture_distance_m, c.n_pursuers) for c in result.cells}


def _featured(results: Sequence[GridResult], prof: Profile) -> GridResult | None:
    default = [r for r in results if r.grid.protocol.evader == "avoid"]
    for policy in prof.policies:
        for r in default:
            if r.policy == policy:
                return r
    return default[0] if default else None


def _git_commit(here: Path | None = None) -> str:
    """The commit of the code that runs, for ``run.json``: ``git rev-parse HEAD`` (``-dirty`` with local
    changes); outside a checkout (a ``git archive`` export or a forge's source tarball) the commit that
    ``export-subst`` wrote into ``mmots/_git_archival.txt``, marked ``-archive`` (local changes are not
    checked there); else ``unknown``."""
    here = here or Path(__file__).resolve().parents[1]
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=10
        )
        if out.returncode == 0:
            dirty = subprocess.run(
                ["git", "status", "--porcelain"], cwd=here, capture_output=True, text=True, timeout=10
            )
            changed = dirty.returncode == 0 and dirty.stdout.strip()
            return out.stdout.strip() + ("-dirty" if changed else "")
    except (OSError, subprocess.SubprocessError):
        pass
    try:
        node = (here / "_git_archival.txt").read_text().partition("node:")[2].strip()
    except OSError:
        return "unknown"
    return f"{node}-archive" if re.fullmatch(r"[0-9a-f]{40}", node) else "unknown"


def _default_devices() -> str:
    """run.json's ``device`` of a run given no ``--device``: each stage's default, and what ``auto`` picked."""
    from mmots._util import resolve_device

    return f"stage defaults (stage 1 and flight: cpu; DT/BC training: auto, here {resolve_device('auto')})"


def run_info(prof: Profile, runs: Sequence[StageRun], wall_s: float) -> dict[str, Any]:
    """The content of ``run.json``."""
    return {
        "profile": prof.to_dict(),
        "git_commit": _git_commit(),
        "versions": library_versions(),
        "stage_key_version": STAGE_KEY_VERSION,
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(),
            "hostname": platform.node(),
        },
        "wall_s": wall_s,
        "device": os.environ.get("MMOTS_DEVICE") or _default_devices(),
        "stages": [
            {"stage": r.name, "dir": r.root.name, "cached": r.cached, "seconds": r.seconds, "node": r.node}
            for r in runs
        ],
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
