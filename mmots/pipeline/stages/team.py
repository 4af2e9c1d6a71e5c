"""The team stages: ``team_data`` (one table per team size, :class:`~mmots.pipeline.profiles.TeamData`) and
``team_dt``, ``team_bc``, ``team_bc10`` (one MAIDT / BC / 10 % BC model per team size on those tables, flown
by ``team:DIR``).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from mmots.pipeline.cache import input_dir
from mmots.pipeline.report import write_rows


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
            policies=str(input_dir(config, "sac")),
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
        found = dict(policy_candidates(input_dir(config, "sac")))
        if chosen and chosen[0] in found:
            return found[chosen[0]]
    path, rows = select_expert(
        input_dir(config, "sac"),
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
    write_rows(table, rows)
    return path


def _train_team(config: Mapping[str, Any], work: Path, bc: bool) -> Path:
    from mmots.dt.config import DTConfig
    from mmots.dt.team import team_member_dir, train_team
    from mmots.dt.train import train_bc, train_dt

    fields = {**config["options"], "seed": int(config["seed"])}
    tables = input_dir(config, "team_data")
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
