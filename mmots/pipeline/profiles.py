"""The profiles of the reproduce pipeline: :class:`Profile` (everything one run does), :class:`TeamData` (the
stage-2 data of each team size) and the named presets :data:`PROFILES` (``smoke``, ``quick``, ``full``,
``paper-literal``, ``clutter``; :func:`get_profile`).

A profile holds each stage's own typed config (``sac``, ``data``, ``dt``, ``bc``, ``team_data``, ``bc10``)
and the evaluation grid; :meth:`Profile.options` is the part of a stage's cache key that it sets.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator, Mapping
from dataclasses import field
from typing import Annotated, Any, Literal

from mmots._config import Lax, NonNegativeInt, PositiveFloat, PositiveInt, config, from_mapping, overrides
from mmots.data.config import CollectConfig
from mmots.dt.config import DTConfig
from mmots.envs.config import DEFAULT_EVADER, ArenaOverrides, Start
from mmots.eval.grid import Grid
from mmots.eval.protocol import Protocol
from mmots.marl.config import TrainSACConfig
from mmots.registry import EVADER_BEHAVIOURS, OBSTACLE_LAYOUTS, PIPELINE_POLICIES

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
    evaders: Annotated[tuple[str, ...], Lax] = (DEFAULT_EVADER,)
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
    start: Start = "fig6"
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
            if evader not in EVADER_BEHAVIOURS or evader == DEFAULT_EVADER:
                others = [e for e in EVADER_BEHAVIOURS.names() if e != DEFAULT_EVADER]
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

    def protocol(self, seed: int, evader: str = DEFAULT_EVADER, layout: str | None = None) -> Protocol:
        """The evaluation protocol of pipeline seed ``seed`` (on an extra ``layout``: its own seeds)."""
        arena = {k: v for k, v in self.arena.items() if k not in ("max_steps",)}
        if layout is not None:
            from mmots.envs.layouts_clutter import CLUTTER_PROTOCOL_SEED  # numba (lidar): only when used

            arena, seed = {**arena, "obstacles": layout}, CLUTTER_PROTOCOL_SEED + seed
        if layout is not None:
            episodes = self.layout_episodes or self.extra_episodes
        else:
            episodes = self.episodes if evader == DEFAULT_EVADER else self.extra_episodes
        return Protocol(
            episodes=episodes,
            seed=seed,
            start=self.start,
            start_jitter_m=self.start_jitter_m,
            evader=evader,
            max_steps=self.eval_max_steps,
            arena=arena,
        )

    def grid(self, seed: int, evader: str = DEFAULT_EVADER, layout: str | None = None) -> Grid:
        return Grid(self.capture_distances_m, self.n_pursuers, self.protocol(seed, evader, layout))

    def replace(self, **changes: Any) -> Profile:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The profile as ``run.json`` records it: every stage config as its :meth:`options`."""
        d = dataclasses.asdict(self)
        for f in dataclasses.fields(self):  # the stage configs (team_data: its own options)
            if dataclasses.is_dataclass(getattr(self, f.name)):
                d[f.name] = self.team_options() if f.name == "team_data" else self.options(f.name)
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
