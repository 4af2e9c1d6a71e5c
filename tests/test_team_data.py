"""Specifications of the stage-2 levers: team data, one model per team size, filtered BC, the
target-return sweep, and the paper-literal profile kept beside the new default."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from mmots.data.collect import CollectConfig, collect, collection_seed
from mmots.dt.collator import Trajectories
from mmots.dt.config import DTConfig
from mmots.dt.synthetic import synthetic_table
from mmots.dt.team import TeamPolicy, read_team, train_team
from mmots.dt.train import prepare, resolve_dataset, train_dt
from mmots.eval.grid import Grid, evaluate_grid
from mmots.eval.levers import target_return_sweep
from mmots.eval.protocol import Protocol
from mmots.pipeline.profiles import PAPER_LITERAL_POLICIES, POLICIES, TeamData, get_profile
from mmots.pipeline.scheduler import stage_config
from mmots.registry import load_policy

TINY = DTConfig(
    context_length=4,
    hidden_size=16,
    n_layer=1,
    n_head=1,
    max_ep_len=64,
    max_steps=4,
    batch_size=8,
    eval_steps=4,
    logging_steps=2,
    warmup_steps=1,
    eval_windows=16,
)


# ----------------------------------------------------------------------------------------- seeds
def test_team_data_seeds_never_overlap_the_protocols_episodes():
    """Collection seeds (every pipeline seed, up to 300 games per block and 2 evader blocks) share no episode
    with any protocol seed a Table 2 or a selection run uses (0-2 and the selection seed 100)."""
    collected = {collection_seed(s, k) for s in range(3) for k in range(600)}
    protocol = set()
    for seed in (0, 1, 2, 100):
        protocol |= set(Protocol(episodes=300, seed=seed).episode_seeds())
    assert len(collected) == 1800 and len(protocol) == 1200
    assert not collected & protocol


def test_team_data_collection_is_seeded_and_its_evader_blocks_are_disjoint():
    arena = {"n_pursuers": 3, "n_evaders": 1, "evader": "avoid", "max_steps": 15, "start": "fig6"}
    # 3 episodes in batches of 2: a block's last batch must not take the next block's episodes
    base = dict(tiers=("expert=scripted",), episodes=3, batch_episodes=2, mode="game", seed=4, arena=arena)
    one = collect(CollectConfig(**base), progress=False)
    again = collect(CollectConfig(**base), progress=False)
    both = collect(CollectConfig(**base, evaders=("avoid", "flee")), progress=False)
    assert one.dataset["observations"] == again.dataset["observations"]
    # the avoid block of the two-behaviour table is exactly the table collected against avoid alone
    first = both.dataset.filter(lambda r: r["episode_id"] < 3)
    assert first["observations"] == one.dataset["observations"]
    assert sorted(set(both.dataset["episode_id"])) == [0, 1, 2, 3, 4, 5]
    seeds = both.config["episode_seeds"]
    assert len(set(seeds)) == 6 and seeds[:3] == one.config["episode_seeds"]
    assert set(both.dataset["seed"]) == set(seeds)


def test_evader_blocks_are_validated_at_the_config():
    with pytest.raises(ValueError, match="evaders"):
        CollectConfig(mode="train", evaders=("flee",))
    with pytest.raises(ValueError, match="evaders"):
        CollectConfig(mode="game", evaders=("flee", "flee"))
    with pytest.raises(ValueError, match="evaders"):
        TeamData(evaders=("sprint",))


# ----------------------------------------------------------------------------------------- filtered BC
def test_filtered_training_keeps_exactly_the_top_fraction_of_episodes():
    table, stats = synthetic_table(n_episodes=20, n_pursuers=2, length=(12, 20), seed=1)
    source = resolve_dataset(table, **stats)
    full = prepare(source, TINY)
    top = prepare(source, TINY.replace(top_fraction=0.1, return_conditioned=False))
    traj: Trajectories = full[0]
    train_all = np.unique(traj.episode_ids[traj.traj_of_step[full[2]]])
    train_top = np.unique(traj.episode_ids[traj.traj_of_step[top[2]]])
    assert len(train_all) == 18  # 2 of 20 episodes held out
    assert len(train_top) == 2  # ceil(0.1 x 18)
    score = {e: traj.episode_returns[traj.episode_ids == e].mean() for e in train_all}
    best = sorted(train_all, key=lambda e: (-score[e], e))[:2]
    assert sorted(train_top) == sorted(best)
    # every trajectory of a kept episode is kept, and the held-out windows do not change
    kept = traj.top_episodes(np.flatnonzero(np.isin(traj.episode_ids, train_all)), 0.1)
    assert set(traj.episode_ids[kept]) == set(best) and len(kept) == 2 * 2
    np.testing.assert_array_equal(full[3], top[3])


def test_top_fraction_is_validated():
    with pytest.raises(ValueError, match="top_fraction"):
        DTConfig(top_fraction=0)
    with pytest.raises(ValueError, match="top_fraction"):
        DTConfig(top_fraction=1.5)


# ----------------------------------------------------------------------------------------- team models
@pytest.fixture(scope="module")
def team_dir(tmp_path_factory):
    """A team directory whose 2- and 3-pursuer models are told apart by their target return."""
    root = tmp_path_factory.mktemp("team")
    tables = {}
    for n, seed in ((2, 1), (3, 2)):
        table, stats = synthetic_table(n_episodes=4, n_pursuers=n, length=(12, 20), seed=seed)
        d = root / f"table{n}"
        tables[n] = (table, stats, d)

    def train(table_key, out, config, progress=False):
        table, stats, _ = tables[int(table_key)]
        return train_dt(
            table, out, config.replace(target_return=100.0 * int(table_key)), progress=progress, **stats
        )

    out = train_team({n: str(n) for n in tables}, root / "team", train, TINY, policy="dt")
    return out


def test_team_directory_lists_its_models(team_dir):
    meta = read_team(team_dir)
    assert meta["team_sizes"] == [2, 3] and meta["policy"] == "dt"
    assert (team_dir / "n2" / "manifest.json").is_file()


def test_each_team_size_is_flown_by_its_own_model(team_dir):
    policy = load_policy(f"team:{team_dir}")
    assert isinstance(policy, TeamPolicy)
    for n in (2, 3):
        ids = [f"pursuer_{i}" for _ in range(5) for i in range(n)]  # 5 episodes of n pursuers
        policy.reset(ids)
        assert policy.n_pursuers == n and policy.active.target_return == 100.0 * n
        act = policy.act(np.zeros((len(ids), 28), dtype=np.float32))
        assert act.shape == (len(ids), 2) and np.all(np.abs(act) <= 1)
    with pytest.raises(ValueError, match="no model for 4 pursuers; it has 2, 3"):
        policy.reset([f"pursuer_{i}" for i in range(4)])


def test_the_evaluation_flies_each_cell_with_the_model_of_its_team_size(team_dir):
    grid = Grid((8.0,), (2, 3), Protocol(episodes=2, seed=7, max_steps=5))
    team = evaluate_grid(f"team:{team_dir}", grid, name="team", progress=False)
    for n in (2, 3):
        alone = evaluate_grid(
            f"dt:{team_dir / f'n{n}'}", Grid((8.0,), (n,), grid.protocol), name="team", progress=False
        )
        a, b = team.cell(8.0, n), alone.cell(8.0, n)
        assert [o.returns for o in a.outcomes] == [o.returns for o in b.outcomes]


def test_a_broken_team_directory_is_refused_in_one_line(tmp_path):
    with pytest.raises(ValueError, match="not a team directory"):
        load_policy(f"team:{tmp_path}")
    (tmp_path / "team.json").write_text(
        json.dumps({"kind": "mmots.team", "policy": "dt", "models": {"2": "../x"}})
    )
    with pytest.raises(ValueError, match="bad entry"):
        read_team(tmp_path)


# ----------------------------------------------------------------------------------------- sweep
def test_target_return_sweep_gives_one_row_per_target_and_cell(team_dir):
    grid = Grid((8.0,), (2,), Protocol(episodes=2, seed=100, max_steps=5))
    rows = target_return_sweep(f"team:{team_dir}", grid, [0.5, 1.0, 2.0])
    assert [r["target_scale"] for r in rows] == [0.5, 1.0, 2.0]
    assert [r["target_return"] for r in rows] == [100.0, 200.0, 400.0]
    assert all(r["n_pursuers"] == 2 and r["episodes"] == 2 for r in rows)
    with pytest.raises(ValueError, match="scales"):
        target_return_sweep(f"team:{team_dir}", grid, [0.0])


# ----------------------------------------------------------------------------------------- profiles
def test_default_profile_flies_the_team_models_beside_the_paper_literal_maidt():
    full, literal = get_profile("full"), get_profile("paper-literal")
    assert full.policies == POLICIES and {"dt-team", "dt"} <= set(full.policies)
    assert literal.policies == PAPER_LITERAL_POLICIES and "dt-team" not in literal.extra_policies
    # the two profiles share stage 1, its dataset and the paper-literal MAIDT (one cache, one training)
    for stage in ("sac", "data", "dt"):
        assert stage_config(full, stage, 0) == stage_config(literal, stage, 0)
    team = stage_config(full, "team_data", 0)["options"]
    assert (
        team["n_pursuers"] == [2, 3, 4] and team["capture_distance_m"] == 8.0 and team["evaders"] == ["avoid"]
    )
    assert stage_config(full, "team_bc10", 0)["options"] == {"top_fraction": 0.1}


def test_full_profile_team_data_keys_are_the_committed_models_inputs():
    """Adding ``TeamData`` fields (``expert``, ``arena``) left the default stage keys as the committed
    models' stage.json files name them (stage 1's key, then the team data's from it)."""
    from mmots.pipeline.cache import stage_dir
    from mmots.pipeline.scheduler import job_for

    root = Path(__file__).resolve().parents[1] / "results" / "models"
    prof = get_profile("full")
    assert "arena" not in prof.team_options()
    for s in (0, 1, 2):
        sac_key, _ = stage_dir("", "sac", job_for("sac", stage_config(prof, "sac", s), {}).config)
        assert sac_key == json.loads((root / f"sac-experts-seed{s}" / "stage.json").read_text())["key"]

        class Sac:  # the stage run job_for reads: its key and where its artefact is
            key, artefact = sac_key, Path("sac")

        job = job_for("team_data", stage_config(prof, "team_data", s), {"sac": Sac()})  # type: ignore[dict-item]
        team = json.loads((root / f"maidt-team-seed{s}" / "stage.json").read_text())
        assert stage_dir("", "team_data", job.config)[0] == team["config"]["inputs"]["team_data"]


def test_team_data_games_fly_on_the_layout_team_data_arena_names(tmp_path):
    from mmots.envs import pursuit_evasion_v0
    from mmots.envs.layouts import load_layout
    from mmots.pipeline.stages.team import stage_team_data

    prof = get_profile("full").replace(
        n_pursuers=(2,),
        eval_max_steps=5,
        team_data=TeamData(episodes=2, arena={"obstacles": "cluttered_random", "n_random_obstacles": 3}),
    )
    config = stage_config(prof, "team_data", 0)
    assert config["options"]["arena"] == {"obstacles": "cluttered_random", "n_random_obstacles": 3}
    sac = Path(__file__).resolve().parents[1] / "results" / "models" / "sac-experts-seed0"
    work = stage_team_data({**config, "inputs": {"sac": str(sac)}}, tmp_path / "team")
    recipe = json.loads((work / "n2" / "manifest.json").read_text())["config"]
    default = [dict(o) for o in load_layout("default")]
    assert len(recipe["layouts"]) == 2  # a new layout every game, none of them the default one
    for k, seed in enumerate(recipe["episode_seeds"]):
        layout = recipe["layouts"][recipe["episode_layouts"][k]]
        assert layout != default and len(layout) == 2 + 3
        env = pursuit_evasion_v0.parallel_env(
            obstacles="cluttered_random", n_random_obstacles=3, mode="game", n_pursuers=2, n_evaders=1
        )
        env.reset(seed=seed)
        assert layout == [dict(o) for o in env.obstacles]


def test_team_data_arena_is_validated_at_the_config():
    with pytest.raises(ValueError, match="arena.n_random_obstacles"):
        TeamData(arena={"n_random_obstacles": -1})
    with pytest.raises(ValueError, match="arena.bogus"):
        TeamData(arena={"bogus": 1})


# ----------------------------------------------------------------------------------------- the levers table
def test_levers_table_gathers_the_full_run_and_every_lever_run(tmp_path, load_benchmark):
    levers = load_benchmark("results/stage2_levers/stage2_levers")
    head = "policy,evader,pipeline_seed,capture_distance_m,n_pursuers,episodes," + ",".join(levers.FIELDS)

    def cells(path: Path, policy: str, seeds: list[int]) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        rows = [head] + [
            f"{p},{e},{s},{d},{n},100,0.5,0.25,20.0"
            for p in (policy, "scripted")
            for e in ("avoid", "flee", "static")
            for s in seeds
            for d in (6.0, 7.0, 8.0)
            for n in (2, 3, 4)
        ]
        path.write_text("\n".join(rows) + "\n")

    full = tmp_path / "full_cells.csv"
    rows = [head]
    for p in ("dt", "dt-team", "bc-team", "sac", "scripted"):
        for s in (0, 1, 2):
            for d in (6.0, 7.0, 8.0):
                for n in (2, 3, 4):
                    rows.append(f"{p},avoid,{s},{d},{n},100,0.5,0.25,20.0")
    full.write_text("\n".join(rows) + "\n")
    out = tmp_path / "runs" / "levers"
    cells(out / "flee-data" / "cells.csv", "dt-team", [0, 1])
    cmd = "/somewhere/results/stage2_levers/stage2_levers.py run --lever flee-data --seeds 0 1"
    (out / "flee-data" / "lever.json").write_text(json.dumps({"lever": "flee-data", "command": cmd}))
    res = tmp_path / "results"
    ns = type("A", (), {"out": str(out), "results": str(res), "full_cells": str(full)})()
    levers.cmd_table(ns)
    with (res / "levers.csv").open() as f:
        got = list(csv.DictReader(f))
    assert (
        len(got) == 4 * 27 + 2 * 2 * 9
    )  # four full-run levers x 3 seeds x 9 cells; flee-data: 2 evaders x 2 seeds
    flee = [r for r in got if r["lever"] == "flee-data"]
    assert {r["evader"] for r in flee} == {"avoid", "flee"}  # the static rows are not levers
    assert (
        flee[0]["command"]
        == "python results/stage2_levers/stage2_levers.py run --lever flee-data --seeds 0 1"
    )
    md = (res / "levers.md").read_text()
    assert md.count("| flee-data:") == 2 and md.count("| sac-experts:") == 1
    assert "50.0 (25 %, 20 s)" in md

    # on a machine without the lever runs the table keeps the measured rows it already holds, byte for byte
    before = ((res / "levers.csv").read_bytes(), md)
    ns.out = str(tmp_path / "fresh" / "levers")
    levers.cmd_table(ns)
    assert ((res / "levers.csv").read_bytes(), (res / "levers.md").read_text()) == before
    # and a run found under --out replaces the kept rows of its lever
    cells(Path(ns.out) / "flee-data" / "cells.csv", "dt-team", [2])
    (Path(ns.out) / "flee-data" / "lever.json").write_text(json.dumps({"lever": "flee-data", "command": cmd}))
    levers.cmd_table(ns)
    with (res / "levers.csv").open() as f:
        flee = [r for r in csv.DictReader(f) if r["lever"] == "flee-data"]
    assert {r["pipeline_seed"] for r in flee} == {"2"} and len(flee) == 2 * 9


def test_levers_summary_averages_the_capture_distances_per_team_size_and_layout(tmp_path, load_benchmark):
    levers = load_benchmark("results/stage2_levers/stage2_levers")
    head = "lever,policy,evader,pipeline_seed,capture_distance_m,n_pursuers,success_rate,layout,obstacle_collision_rate"
    rows = [head]
    for layout, obstacle in (("default", "nan"), ("cluttered", "0.5")):
        for d, success in ((6.0, 0.6), (7.0, 0.7), (8.0, 0.8)):
            for n in (2, 3, 4):
                rows.append(f"clutter-data,dt-team,avoid,0,{d},{n},{success},{layout},{obstacle}")
                rows.append(
                    f"clutter-data,dt-team,flee,0,{d},{n},0.0,{layout},{obstacle}"
                )  # not a summary row
    (tmp_path / "levers.csv").write_text("\n".join(rows) + "\n")
    md = levers.summary_markdown(tmp_path / "levers.csv", ["clutter-data"])
    assert "| clutter-data | `dt-team` | Table 2's own | 0 | 70.0 | 70.0 | 70.0 |" in md
    assert "| clutter-data | `dt-team` | `cluttered` | 0 | 70.0 / 50 | 70.0 / 50 | 70.0 / 50 |" in md
    with pytest.raises(SystemExit, match="clutter-experts"):
        levers.summary_markdown(tmp_path / "levers.csv", ["clutter-data", "clutter-experts"])


def _stand_in_sac(config, work):
    return work


def _stand_in_team_data(config, work):
    """A team-data stage: one table per size whose content hash says whether π* was chosen by evaluation,
    and, when it was, the selection games of two candidates (the second chosen on seed 0 only)."""
    evaluated = config["options"].get("expert") == "evaluated"
    for n in (2, 3):
        (work / f"n{n}").mkdir()
        sha = f"top-{config['seed']}" if evaluated and config["seed"] == 0 else "best"
        (work / f"n{n}" / "manifest.json").write_text(json.dumps({"content_sha256": f"{sha}-{n}"}))
    if evaluated:
        sac = Path(config["inputs"]["sac"])
        rows = ["candidate,dir,episode,n_pursuers,success_rate,uav_collision_rate,chosen"]
        for cand, ep in (("best", 4), ("top/ep000003", 3)):
            chosen = (cand != "best") == (config["seed"] == 0)
            rows += [f"{cand},{sac / cand},{ep},{n},0.5,0.1,{chosen}" for n in (2, 3)]
        (work / "expert.csv").write_text("\n".join(rows) + "\n")
    return work


def test_expert_selection_rows_name_each_candidate_and_compare_the_tables(tmp_path, load_benchmark):
    """``stage2_levers.py selection``: the candidates' selection games of each lever and seed, their dirs
    relative to the cache, and whether the tables collected are the default team data's (by content hash)."""
    from mmots.pipeline.profiles import get_profile
    from mmots.pipeline.scheduler import run_phase, training_jobs

    levers = load_benchmark("results/stage2_levers/stage2_levers")
    fns = {"sac": _stand_in_sac, "team_data": _stand_in_team_data}
    for prof in (get_profile("full"), levers.lever_profile("expert-top5", [0, 1])):
        _, jobs, needs = training_jobs(prof.replace(seeds=(0, 1)), [["sac"], ["team_data"]], tmp_path)
        run_phase(tmp_path, jobs, fns, {"progress": False}, workers=1, log=None, needs=needs)
    rows = levers.selection_rows(["expert-top5"], [0, 1], tmp_path)
    assert [(r["pipeline_seed"], r["candidate"], r["n_pursuers"]) for r in rows] == [
        (s, c, n) for s in (0, 1) for c in ("best", "top/ep000003") for n in ("2", "3")
    ]
    chosen = {(r["pipeline_seed"], r["candidate"]) for r in rows if r["chosen"] == "True"}
    assert chosen == {(0, "top/ep000003"), (1, "best")}
    assert [r["tables_identical_to_team_data"] for r in rows] == [False] * 4 + [True] * 4
    assert all(
        r["dir_in_cache"].startswith("sac-") and r["dir_in_cache"].endswith(r["candidate"]) for r in rows
    )
    with pytest.raises(SystemExit, match="stage sac of seed 2 is not in .*; run the lever first"):
        levers.selection_rows(["expert-top5"], [2], tmp_path)


def test_an_experts_lever_flies_the_stage_1_its_twin_trains(load_benchmark):
    # `sac-150-experts` measures the teachers of `sac-150-episodes`: the same stage-1 configuration (so the same
    # cache directory), and only the SAC experts are flown; the default stage 1 is another one
    from mmots.pipeline.profiles import get_profile
    from mmots.pipeline.scheduler import stage_config

    levers = load_benchmark("results/stage2_levers/stage2_levers")
    twin = levers.lever_profile("sac-150-episodes", [0, 1, 2])
    experts = levers.lever_profile("sac-150-experts", [0, 1, 2])
    for seed in (0, 1, 2):
        assert stage_config(experts, "sac", seed) == stage_config(twin, "sac", seed)
        assert stage_config(experts, "sac", seed) != stage_config(get_profile("full"), "sac", seed)
    assert experts.sac.episodes == 150 and experts.sac.timesteps is None
    assert experts.policies == ("sac",) and levers.LEVERS["sac-150-experts"].policy == "sac"
    assert twin.policies == ("dt-team",)
