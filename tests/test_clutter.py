"""Pursuit through clutter: the cluttered layouts, hidden targets, the scripted pursuer's detours,
randomised-layout training, and the seeds of the cluttered evaluation."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from mmots.envs import ArenaConfig, pursuit_evasion_v0
from mmots.envs.behaviours import DetourPursuer, ScriptedPursuer
from mmots.envs.layouts import load_layout
from mmots.envs.layouts_clutter import (
    CLUTTER_STAGE1_ARENA,
    check_layout,
    cluttered_random_layout,
    fig6_points,
    line_of_sight_blocked,
    narrowest_gap_m,
)
from mmots.eval.protocol import Protocol
from mmots.registry import OBSTACLE_LAYOUTS, load_policy
from mmots.rollout import run_episodes


def test_cluttered_layout_validates_and_blocks_every_fig6_line():
    obs = check_layout(load_layout("cluttered"), ArenaConfig(), blocked=True)
    assert OBSTACLE_LAYOUTS.get("cluttered")(ArenaConfig(), np.random.default_rng(0)) == obs
    assert narrowest_gap_m(obs) >= 2 * ArenaConfig().safe_distance + 10.0
    pts = fig6_points()
    assert line_of_sight_blocked(obs, pts[:-1], pts[-1]).all()


def test_default_layout_leaves_the_fig6_lines_open():
    # what the cluttered rows add: the Table 2 layout hides nothing between the starts and the evader
    with pytest.raises(ValueError, match="crosses no obstacle"):
        check_layout(load_layout("default"), ArenaConfig(), blocked=True)


def test_check_layout_refuses_an_obstacle_at_a_start():
    pillar = {"type": "circle", "center": [250.0, 95.0], "radius": 5.0}
    with pytest.raises(ValueError, match=r"Fig. 6 start \[250.0, 80.0\]"):
        check_layout([*load_layout("cluttered"), pillar], ArenaConfig())


def test_line_of_sight_blocked_by_a_pillar_only():
    pillar = [{"type": "circle", "center": [0.0, 0.0], "radius": 5.0}]
    a = np.array([[-20.0, 0.0], [-20.0, 10.0]])
    b = np.array([[20.0, 0.0], [20.0, 10.0]])
    assert line_of_sight_blocked(pillar, a, b).tolist() == [True, False]


@pytest.mark.parametrize("seed", range(12))
def test_random_cluttered_layouts_keep_every_fig6_start_clear(seed):
    cfg = ArenaConfig()
    obs = check_layout(cluttered_random_layout(cfg, np.random.default_rng(seed)), cfg)
    assert len(obs) == 2 + cfg.n_random_obstacles
    # the Fig. 6 protocol's episodes start there: reset validates every start's clearance
    p = Protocol(episodes=3, seed=seed, arena={"obstacles": "cluttered_random"})
    env = pursuit_evasion_v0.parallel_env(p.arena_config(8.0, 4))
    for spec in p.episode_specs(4):
        env.reset(seed=spec.seed, options=spec.options)


def test_random_cluttered_layouts_do_not_keep_the_corridor_clear():
    pts = fig6_points()
    hidden = [
        line_of_sight_blocked(
            cluttered_random_layout(ArenaConfig(), np.random.default_rng(s)), pts[:-1], pts[-1]
        )
        for s in range(20)
    ]
    assert all(h.any() for h in hidden)  # two obstacles on the straight lines, every time


def test_random_cluttered_layout_is_seeded_and_new_every_episode():
    env = pursuit_evasion_v0.parallel_env(obstacles="cluttered_random")
    env.reset(seed=3)
    first = env.obstacles
    env.reset(seed=4)
    assert env.obstacles != first
    env.reset(seed=3)
    assert env.obstacles == first


def test_random_cluttered_layout_says_when_it_cannot_be_placed():
    with pytest.raises(ValueError, match="n_random_obstacles: cluttered_random could place only"):
        cluttered_random_layout(ArenaConfig(n_random_obstacles=200), np.random.default_rng(0))


@pytest.mark.parametrize("seed", [0, *(pytest.param(s, marks=pytest.mark.slow) for s in range(1, 4))])
def test_random_starts_and_respawns_are_never_blocked(seed):
    # train mode in the stage-1 clutter arena: every start and respawn point is clear of every surface
    cfg = ArenaConfig(**{**CLUTTER_STAGE1_ARENA, "mode": "train", "n_pursuers": 2, "n_evaders": 2})
    env = pursuit_evasion_v0.parallel_env(cfg.replace(evader="static", max_steps=400))
    obs, infos = env.reset(seed=seed)
    assert min(i["clearance"] for i in infos.values()) >= cfg.safe_distance + 4.0 - 1e-9
    pilot = ScriptedPursuer()
    pilot.reset(["pursuer_0", "pursuer_1"], env.np_random)
    respawned = 0
    while env.agents:
        acts = pilot.act(np.stack([obs["pursuer_0"], obs["pursuer_1"]]))
        obs, _, _, _, infos = env.step({"pursuer_0": acts[0], "pursuer_1": acts[1]})
        for e in ("evader_0", "evader_1"):
            if infos.get(e, {}).get("captured"):
                respawned += 1
                assert infos[e]["clearance"] >= cfg.safe_distance + 4.0 - 1e-9
    assert respawned > 0


@pytest.mark.slow  # thousands of respawns drawn
def test_hidden_target_fraction_puts_targets_behind_obstacles():
    def hidden_share(frac: float) -> float:
        env = pursuit_evasion_v0.parallel_env(
            **{**CLUTTER_STAGE1_ARENA, "hidden_target_fraction": frac},
            mode="train",
            n_pursuers=2,
            n_evaders=2,
            evader="static",
        )
        hits = []
        for s in range(40):
            env.reset(seed=s)
            pos = env.world.pos
            hits += line_of_sight_blocked(env.world.scene, pos[:2], pos[2:4]).tolist()
        return float(np.mean(hits))

    assert hidden_share(1.0) > 0.3 > 0.1 > hidden_share(0.0)


def test_hidden_target_fraction_zero_leaves_the_episode_streams_unchanged():
    a = pursuit_evasion_v0.parallel_env(mode="train", n_pursuers=2, n_evaders=2, obstacles="random")
    b = pursuit_evasion_v0.parallel_env(
        mode="train", n_pursuers=2, n_evaders=2, obstacles="random", hidden_target_fraction=0.0
    )
    a.reset(seed=11)
    b.reset(seed=11)
    assert np.array_equal(a.world.pos, b.world.pos) and a.np_random.uniform() == b.np_random.uniform()


def test_a_batch_draws_each_episodes_hidden_respawns_as_it_draws_them_alone():
    # the draws live in BatchedArena's reset/respawn, from each episode's own np_random
    cfg = {**CLUTTER_STAGE1_ARENA, "hidden_target_fraction": 1.0, "mode": "train", "max_steps": 40}
    cfg.update(n_pursuers=2, n_evaders=2, evader="static")
    seeds = [5, 6]
    batch = run_episodes(cfg, load_policy("scripted-detour"), seeds)
    alone = [run_episodes(cfg, load_policy("scripted-detour"), [s])[0] for s in seeds]
    assert sum(int(sum(r.captures.values())) for r in batch) > 0  # some evader respawned
    for a, b in zip(batch, alone):
        assert a.obstacles == b.obstacles
        for agent in a.agent_ids:
            np.testing.assert_array_equal(a.positions[agent], b.positions[agent])


def test_hidden_target_fraction_is_validated():
    with pytest.raises(ValueError, match="hidden_target_fraction"):
        ArenaConfig(hidden_target_fraction=1.5)


# ------------------------------------------------------------------------------------------ scripted pursuer
def _fly_scripted(obstacles, evader_xy, max_steps=400, pilot=None):
    cfg = dict(
        mode="game", n_pursuers=1, n_evaders=1, evader="static", obstacles=obstacles, max_steps=max_steps
    )
    start = {"pursuer_0": (0.0, -60.0, math.pi / 2), "evader_0": (*evader_xy, 0.0)}
    pilot = DetourPursuer() if pilot is None else pilot
    return run_episodes(cfg, pilot, [0], options={"start": start}, record=False)[0]


@pytest.mark.parametrize(
    "obstacle",
    [
        {"type": "circle", "center": [0.0, 0.0], "radius": 15.0},
        {"type": "circle", "center": [0.0, 0.0], "radius": 25.0},
        {"type": "polygon", "vertices": [[-40.0, -4.0], [40.0, -4.0], [40.0, 4.0], [-40.0, 4.0]]},
    ],
    ids=["pillar", "wide-pillar", "wall"],
)
def test_scripted_pursuer_flies_around_an_obstacle_between_it_and_its_target(obstacle):
    rec = _fly_scripted([obstacle], (0.0, 60.0))
    assert rec.outcome == "captured" and not rec.collided["pursuer_0"]
    # it went around: its path left the straight line by more than the obstacle's half width
    assert np.abs(rec.positions["pursuer_0"][:, 0]).max() > 15.0


def test_scripted_pursuer_flies_straight_where_the_way_is_clear():
    rec = _fly_scripted([], (0.0, 60.0))
    assert rec.outcome == "captured"
    assert np.abs(rec.positions["pursuer_0"][:, 0]).max() < 1e-6
    plain = _fly_scripted([], (0.0, 60.0), pilot=ScriptedPursuer())
    assert np.array_equal(plain.positions["pursuer_0"], rec.positions["pursuer_0"])


_WALL = {"type": "polygon", "vertices": [[-40.0, -4.0], [40.0, -4.0], [40.0, 4.0], [-40.0, 4.0]]}


def test_the_plain_scripted_pursuer_is_the_baseline_as_it_was_and_stops_at_a_wall():
    # detours are the scripted-detour kind; scripted (Table 2's baseline, golden hashes) has none
    assert not ScriptedPursuer().detour and load_policy("scripted-detour").detour
    rec = _fly_scripted([_WALL], (0.0, 60.0), pilot=load_policy("scripted"))
    assert rec.outcome == "timeout" and not rec.collided["pursuer_0"]


# ------------------------------------------------------------------------------------------ training
@pytest.mark.slow  # two stage-1 trainings
def test_randomised_layout_training_is_seeded_and_reproducible(tmp_path):
    from mmots.marl import TrainSACConfig
    from mmots.marl.train import train_sac

    tiny = {
        "learning_starts": 20,
        "batch_size": 16,
        "buffer_size": 2000,
        "policy_kwargs": {"net_arch": [16, 16]},
    }
    cfg = TrainSACConfig(
        arena={**CLUTTER_STAGE1_ARENA, "max_steps": 30},
        sac=tiny,
        timesteps=90,
        checkpoint_every=100,
        progress_bar=False,
    )

    def episodes(out):
        train_sac(cfg, out)
        with (out / "episodes.csv").open(newline="") as f:
            return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(f)]

    a, b = episodes(tmp_path / "a"), episodes(tmp_path / "b")
    assert a == b and len(a) >= 3
    env = pursuit_evasion_v0.parallel_env(cfg.arena_config())
    layouts = []
    for row in a:  # the seed in episodes.csv replays the episode's own layout
        env.reset(seed=int(row["seed"]))
        layouts.append(env.obstacles)
        env.reset(seed=int(row["seed"]))
        assert env.obstacles == layouts[-1]
    assert len({str(x) for x in layouts}) == len(layouts)  # a new layout every episode


# ------------------------------------------------------------------------------------------ seeds
def test_cluttered_evaluation_seeds_are_disjoint_from_everything_else(load_benchmark):
    bench = load_benchmark("results/clutter/clutter_table")
    from pathlib import Path

    used = bench.used_episode_seeds(Path(__file__).parents[1] / "results")
    assert len(used) > 300  # the committed training, collection and protocol episodes were read
    protocols = [bench.clutter_protocol(lay, s) for lay in bench.LAYOUTS for s in (0, 1, 2)]
    bench.check_disjoint(protocols, used)
    with pytest.raises(AssertionError, match="used by another table"):
        bench.check_disjoint([Protocol(seed=1)], used)


# ------------------------------------------------------------------------------------------ pipeline rows
def _tiny_cluttered_profile(**changes):
    """The scripted pursuer, one seed, one cell (8 m, 2 pursuers), 2 episodes of 30 steps, plus the cluttered
    layout's rows."""
    from mmots.pipeline.profiles import Profile

    base = dict(
        name="test",
        seeds=(0,),
        policies=("scripted",),
        capture_distances_m=(8.0,),
        n_pursuers=(2,),
        episodes=2,
        eval_max_steps=30,
        extra_evaders=(),
        extra_policies=("scripted",),
        extra_layouts=("cluttered",),
        extra_episodes=2,
        workers=1,
    )
    return Profile(**{**base, **changes})


def test_reproduce_flies_the_extra_layouts_as_extra_rows_of_table2(tmp_path, load_benchmark):
    import json

    from mmots.pipeline.run import reproduce

    prof = _tiny_cluttered_profile()
    res = reproduce(prof, tmp_path / "out", progress=False, log=None)
    with (tmp_path / "out" / "layouts.csv").open(newline="") as f:
        (row,) = list(csv.DictReader(f))
    assert row["layout"] == "cluttered" and row["policy"] == "scripted" and row["episodes"] == "2"
    assert all("layout" not in r for r in res.rows)  # cells.csv and the figures: the default layout only
    with (tmp_path / "out" / "table2.csv").open(newline="") as f:
        table = list(csv.DictReader(f))
    assert [(r["layout"], r["paper_mean_pct"]) for r in table] == [("default", "83.8"), ("cluttered", "nan")]
    assert {"scripted_obstacle_collision_rate_pct", "scripted_wall_collision_rate_pct"} <= set(table[0])
    md = (tmp_path / "out" / "table2.md").read_text()
    assert "| avoid | cluttered | fig6 | 8 | 2 | — |" in md and "(cluttered layout)" in md
    # results/clutter/table2_clutter.py: the cluttered rows with what went wrong in them
    text = load_benchmark("results/clutter/table2_clutter").clutter_markdown(tmp_path / "out")
    (line,) = [r for r in text.splitlines() if r.startswith("| cluttered | scripted |")]
    cells = [c.strip() for c in line.strip("|").split("|")][2:]
    assert [c == "—" for c in cells] == [True, True, False] + [True] * 6  # only 8 m / 2 pursuers was flown
    assert cells[2].count("/") == 2 and "; " in cells[2]
    grids = [
        json.loads((p / "cells.json").read_text())["grid"]["protocol"]
        for p in (tmp_path / "out" / "stages").glob("eval-*")
        if p.is_dir()  # not a stage's .lock
    ]
    assert sorted((g["seed"], g["arena"].get("obstacles")) for g in grids) == [(0, None), (1800, "cluttered")]


def test_profile_refuses_an_unknown_extra_layout():
    from mmots.pipeline.profiles import Profile

    with pytest.raises(ValueError, match="extra_layouts: unknown layout 'clutered'"):
        Profile(name="x", extra_layouts=("clutered",))


def test_dataset_records_each_episodes_layout(tmp_path):
    import json

    from mmots.data.collect import CollectConfig, collect_to_disk

    arena = {**CLUTTER_STAGE1_ARENA, "max_steps": 20}
    cfg = CollectConfig(tiers=("expert=scripted",), episodes=3, arena=arena, batch_episodes=3)
    collect_to_disk(cfg, tmp_path / "ds", progress=False)
    recipe = json.loads((tmp_path / "ds" / "manifest.json").read_text())["config"]
    env = pursuit_evasion_v0.parallel_env(**{**CLUTTER_STAGE1_ARENA, "mode": "train", "n_evaders": 2})
    for k, seed in enumerate(recipe["episode_seeds"]):
        env.reset(seed=seed)
        assert recipe["layouts"][recipe["episode_layouts"][k]] == [dict(o) for o in env.obstacles]
    assert len(recipe["layouts"]) == 3  # a new layout every episode


def test_dataset_records_the_layout_of_every_evader_blocks_episode(tmp_path):
    import json

    from mmots.data.collect import CollectConfig, arena_for, collect_to_disk

    cfg = CollectConfig(
        tiers=("expert=scripted",),
        mode="game",
        evaders=("avoid", "flee"),
        episodes=2,
        arena={"obstacles": "cluttered_random", "max_steps": 5},
        batch_episodes=2,
    )
    collect_to_disk(cfg, tmp_path / "ds", progress=False)
    recipe = json.loads((tmp_path / "ds" / "manifest.json").read_text())["config"]
    seeds = recipe["episode_seeds"]
    assert len(seeds) == len(recipe["episode_layouts"]) == 4  # two blocks of two episodes
    for k, seed in enumerate(seeds):  # block k // 2 flies evaders[k // 2]
        env = pursuit_evasion_v0.parallel_env(arena_for(cfg, evader=cfg.evaders[k // 2]))
        env.reset(seed=seed)
        assert recipe["layouts"][recipe["episode_layouts"][k]] == [dict(o) for o in env.obstacles]
    assert len(recipe["layouts"]) == 4


def test_the_cluttered_rows_have_their_own_episode_count():
    from mmots.pipeline.profiles import get_profile

    full = get_profile("full").replace(extra_layouts=("cluttered",))
    assert full.layout_episodes is None and full.grid(0, layout="cluttered").protocol.episodes == 100
    cut = full.replace(layout_episodes=50)
    assert cut.grid(0, layout="cluttered").protocol.episodes == 50
    assert cut.grid(0, layout="cluttered").protocol.seed == 1800
    # the other rows keep theirs (and so their cache keys)
    assert cut.grid(0, "flee").to_dict() == full.grid(0, "flee").to_dict()
    assert cut.grid(0).to_dict() == get_profile("full").grid(0).to_dict()


def test_layout_policies_choose_who_flies_the_cluttered_rows(tmp_path):
    from mmots.pipeline.run import reproduce

    prof = _tiny_cluttered_profile(
        extra_evaders=("flee",), layout_policies=("scripted", "scripted-detour"), layout_episodes=3
    )
    reproduce(prof, tmp_path / "out", progress=False, log=None)
    with (tmp_path / "out" / "layouts.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["policy"], r["episodes"]) for r in rows] == [("scripted", "3"), ("scripted-detour", "3")]
    with (tmp_path / "out" / "cells.csv").open(newline="") as f:
        assert [(r["policy"], r["evader"]) for r in csv.DictReader(f)] == [
            ("scripted", "avoid"),
            ("scripted", "flee"),
        ]
    with pytest.raises(ValueError, match="layout_policies: unknown pipeline policy 'scriptd'"):
        prof.replace(layout_policies=("scriptd",))


def test_the_shielded_columns_fly_the_default_models_behind_the_shield():
    from pathlib import Path

    from mmots.dt.team import TeamPolicy
    from mmots.registry import PIPELINE_POLICIES, load_policy
    from mmots.safety import Shielded

    root = Path(__file__).resolve().parents[1] / "results" / "models"
    for name, stage, model in (
        ("dt-team-shielded", "team_dt", "maidt-team-seed0"),
        ("sac-shielded", "sac", "sac-experts-seed0"),
    ):
        entry = PIPELINE_POLICIES.get(name)
        assert entry.stage == stage and entry.label.endswith("+ shield")
        policy = load_policy(entry.spec.format(artefact=root / model))
        assert isinstance(policy, Shielded)
        assert isinstance(policy.inner, TeamPolicy) == (name == "dt-team-shielded")


@pytest.mark.parametrize("lever", ["clutter-experts", "clutter-data"])
def test_a_shielded_clutter_lever_flies_its_twins_models_behind_the_shield(lever, load_benchmark):
    # the shield is a runtime layer: the shielded lever trains nothing of its own, every stage it needs is the
    # unshielded lever's (the same cache keys), and only the policy flown differs
    from mmots.pipeline.scheduler import stage_config
    from mmots.registry import PIPELINE_POLICIES

    levers = load_benchmark("results/stage2_levers/stage2_levers")
    plain = levers.lever_profile(lever, [0, 1, 2])
    shielded = levers.lever_profile(f"{lever}-shielded", [0, 1, 2])
    for stage in ("sac", "team_data", "team_dt"):
        for seed in (0, 2):
            assert stage_config(shielded, stage, seed) == stage_config(plain, stage, seed)
    policy = levers.LEVERS[f"{lever}-shielded"].policy
    assert shielded.policies == (policy,) and shielded.extra_policies == (policy,)
    assert PIPELINE_POLICIES.get(policy).spec.startswith("shielded:")
    assert PIPELINE_POLICIES.get(policy).stage == PIPELINE_POLICIES.get(levers.LEVERS[lever].policy).stage
    assert shielded.extra_layouts == plain.extra_layouts == levers.CLUTTER_LAYOUTS


def test_the_clutter_profile_trains_what_the_clutter_levers_train(load_benchmark):
    # `mmots reproduce --profile clutter` is the clutter-data / clutter-experts rows in one command: the same
    # stage configurations (so the same cache keys), flown bare and behind the shield on the cluttered rows
    from mmots.envs.layouts_clutter import CLUTTER_STAGE1_ARENA
    from mmots.pipeline.profiles import CLUTTER_LAYOUTS, CLUTTER_POLICIES, get_profile
    from mmots.pipeline.scheduler import stage_config

    levers = load_benchmark("results/stage2_levers/stage2_levers")
    prof = get_profile("clutter")
    data = levers.lever_profile("clutter-data", [0, 1, 2])
    for stage in ("sac", "team_data", "team_dt"):
        assert stage_config(prof, stage, 1) == stage_config(data, stage, 1)
    assert stage_config(prof, "sac", 0) == stage_config(
        levers.lever_profile("clutter-experts", [0]), "sac", 0
    )
    assert stage_config(prof, "sac", 0) != stage_config(get_profile("full"), "sac", 0)
    assert dict(prof.sac.arena).items() >= dict(CLUTTER_STAGE1_ARENA).items()
    assert "hidden_target_fraction" not in prof.team_data.arena  # Fig. 6 starts: nothing to hide
    assert prof.policies == CLUTTER_POLICIES and prof.extra_layouts == CLUTTER_LAYOUTS
    assert prof.extra_evaders == () and prof.layout_episodes == 50


def test_train_on_clutter_switches_stage1_and_the_games_separately():
    from mmots.pipeline.profiles import get_profile, train_on_clutter

    full = get_profile("full")
    experts = train_on_clutter(full, stage1=True, games=False)
    games = train_on_clutter(full, stage1=False, games=True)
    assert experts.sac.arena["obstacles"] == "cluttered_random" and not experts.team_data.arena
    assert games.sac == full.sac and games.team_data.arena["obstacles"] == "cluttered_random"
    assert train_on_clutter(full, stage1=False, games=False) == full
