"""Specifications of dataset collection: rows faithful to the episode loop, reproducible, tiers, CLI."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from mmots.cli import main as cli_main
from mmots.data import check_dataset, content_sha256, load_dataset, read_manifest
from mmots.data.collect import (
    CollectConfig,
    arena_for,
    collect,
    collect_to_disk,
    collection_seed,
    expert_dir,
    medium_snapshot,
    resolve_tiers,
)
from mmots.registry import load_policy
from mmots.rollout import run_episodes

SHORT = {"max_steps": 40}


def _cfg(**kw) -> CollectConfig:
    base = dict(episodes=2, tiers=("expert=scripted",), arena=SHORT, batch_episodes=2)
    base.update(kw)
    return CollectConfig(**base)


def test_rows_are_exactly_the_episode_loop_trajectories():
    c = collect(_cfg(), progress=False)
    ds = c.dataset.with_format("numpy")
    arena = arena_for(_cfg())
    records = run_episodes(arena, load_policy("scripted"), [collection_seed(0, k) for k in range(2)])
    rows = list(ds)
    assert len(rows) == 2 * len(arena.agents)
    for rec in records:
        for a in rec.agent_ids:
            (row,) = [r for r in rows if r["seed"] == rec.seed and r["agent_id"] == a]
            np.testing.assert_array_equal(row["observations"], rec.observations[a])
            np.testing.assert_array_equal(row["actions"], rec.actions[a])
            np.testing.assert_array_equal(row["rewards"], rec.rewards[a])
            assert row["episode_return"] == np.float32(rec.returns[a])
            assert row["captures"] == rec.captures[a] and row["collided"] == rec.collided[a]
            assert row["role"] == ("pursuer" if a.startswith("pursuer") else "evader")


def test_collected_table_passes_integrity_inside_the_env_spaces():
    c = collect(_cfg(tiers=("random",)), progress=False)
    from mmots.data.io import space_bounds

    counts = check_dataset(c.dataset, {"spaces": {"observation": space_bounds(*c.obs_space)}})
    assert counts["episodes"] == 2 and counts["joint_steps"] == c.collection["joint_steps"]


def test_same_seed_gives_the_same_sha256_and_another_seed_a_different_one():
    a = content_sha256(collect(_cfg(tiers=("random",), seed=3), progress=False).dataset)
    b = content_sha256(collect(_cfg(tiers=("random",), seed=3), progress=False).dataset)
    c = content_sha256(collect(_cfg(tiers=("random",), seed=4), progress=False).dataset)
    assert a == b
    assert a != c


def test_changing_the_env_config_changes_the_dataset_in_the_same_process():
    a = content_sha256(collect(_cfg(), progress=False).dataset)
    b = content_sha256(collect(_cfg(arena={**SHORT, "capture_distance": 7.0}), progress=False).dataset)
    c = content_sha256(collect(_cfg(arena={**SHORT, "obstacles": "empty"}), progress=False).dataset)
    assert len({a, b, c}) == 3


def test_mixed_tiers_share_seeds_and_get_contiguous_episode_ids():
    c = collect(_cfg(tiers=("expert=scripted", "random")), progress=False)
    ds = c.dataset.with_format("numpy")
    ids, tiers, seeds = (np.asarray(ds[k]) for k in ("episode_id", "tier", "seed"))
    assert sorted(set(ids.tolist())) == [0, 1, 2, 3]
    assert set(tiers[ids < 2]) == {"expert"} and set(tiers[ids >= 2]) == {"random"}
    assert set(seeds[ids < 2]) == set(seeds[ids >= 2])
    assert set(c.policies) == {"expert", "random"} and c.policies["expert"]["spec"] == "scripted"


def test_game_mode_collects_one_evader_and_a_terminal_capture():
    c = collect(_cfg(mode="game", arena={"max_steps": 200, "start": "fig6"}), progress=False)
    ds = c.dataset.with_format("numpy")
    assert sorted(set(np.asarray(ds["agent_id"]).tolist())) == ["evader_0", "pursuer_0", "pursuer_1"]
    assert c.config["env"]["mode"] == "game"
    for row in ds:  # a row ends by a terminal step or by the time limit, exactly one of them
        assert bool(row["terminals"][-1]) != bool(row["truncated"])
    # the scripted pursuers catch the fig6 evader: every episode ends terminal, on a capture
    for e in range(2):
        rows = [r for r in ds if r["episode_id"] == e]
        assert sum(int(r["captures"]) for r in rows if r["role"] == "pursuer") == 1
        assert all(bool(r["terminals"][-1]) for r in rows)


def test_collect_to_disk_round_trips_with_manifest_and_speed(tmp_path):
    m = collect_to_disk(_cfg(), tmp_path / "ds", progress=False, command="mmots collect ...")
    ds = load_dataset(tmp_path / "ds")
    assert content_sha256(ds) == m["content_sha256"] == read_manifest(tmp_path / "ds")["content_sha256"]
    assert m["collection"]["joint_steps_per_s"] > 0
    assert m["config"]["env"]["max_steps"] == 40
    assert len(m["config"]["episode_seeds"]) == 2
    assert m["spaces"]["observation"]["high"][24] > 50  # the target distance's bound, taken from the env


def test_collect_to_disk_refuses_an_existing_dataset_before_rolling_out(tmp_path, monkeypatch):
    collect_to_disk(_cfg(), tmp_path / "ds", progress=False)
    import mmots.data.collect as collect_mod

    monkeypatch.setattr(
        collect_mod, "collect", lambda *a, **k: pytest.fail("collected before checking --out")
    )
    with pytest.raises(ValueError, match="out: .*already holds a dataset"):
        collect_to_disk(_cfg(), tmp_path / "ds", progress=False)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"tiers": ()}, "tiers"),
        ({"tiers": ("legendary",)}, "tiers"),
        ({"tiers": ("random", "random")}, "tiers"),
    ],
)
def test_bad_collect_config_raises_value_error_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        _cfg(**kwargs)


@pytest.mark.parametrize("policies", [None, "/nonexistent/run"])
def test_an_expert_tier_without_its_run_directory_is_refused_before_any_rollout(policies):
    with pytest.raises(ValueError, match="policies"):
        resolve_tiers(_cfg(tiers=("expert",), policies=policies))


def test_bad_arena_field_is_named_when_collecting():
    with pytest.raises(ValueError, match=r"arena\..*capture_distance"):
        arena_for(_cfg(arena={"capture_distance": -1.0}))


def _fake_run(tmp_path, totals, snapshot_episodes, best_episode):
    """A stage-1 run directory layout (no real models): episodes.csv, best/, checkpoints/epNNNNNN/, final/."""
    run = tmp_path / "run"
    (run / "best").mkdir(parents=True)
    (run / "best" / "pursuer_0.zip").write_bytes(b"zip")
    best = {"episode": best_episode, "total_reward": totals[best_episode]}
    (run / "best" / "manifest.json").write_text(json.dumps(best))
    with open(run / "episodes.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["episode", "total_reward"])
        w.writeheader()
        w.writerows({"episode": e, "total_reward": t} for e, t in enumerate(totals))
    for ep in snapshot_episodes:
        d = run / "checkpoints" / f"ep{ep + 1:06d}"
        d.mkdir(parents=True)
        (d / "manifest.json").write_text("{}")
    (run / "final").mkdir()
    (run / "final" / "manifest.json").write_text(json.dumps({"episode": len(totals) - 1}))
    return run


def test_medium_tier_is_the_snapshot_nearest_half_the_best_return(tmp_path):
    totals = [float(10 * e) for e in range(30)]  # best 290 at episode 29 -> target 145
    run = _fake_run(tmp_path, totals, snapshot_episodes=[4, 9, 14, 19, 24], best_episode=29)
    path, info = medium_snapshot(run)
    # window means (5 episodes ending at the snapshot): ep 14 -> 120, ep 19 -> 170; |120-145| = 25 = |170-145|
    # a tie goes to the earlier snapshot
    assert path.name == "ep000015" and info["episode"] == 14
    assert expert_dir(run) == run / "best"


def test_medium_tier_never_picks_the_best_episode_itself(tmp_path):
    totals = [0.0, 0.0, 50.0, 100.0, 20.0]  # target 50: the checkpoint at the best episode would be nearest
    run = _fake_run(tmp_path, totals, snapshot_episodes=[3], best_episode=3)
    path, info = medium_snapshot(run)
    assert path == run / "final" and info["episode"] == 4


def test_medium_tier_without_another_snapshot_raises_naming_policies(tmp_path):
    run = _fake_run(tmp_path, [0.0, 10.0], snapshot_episodes=[], best_episode=1)
    with pytest.raises(ValueError, match="policies: .*medium=sac:DIR"):
        medium_snapshot(run)


def test_resolved_tiers_name_their_policy_and_hash_the_right_files(tmp_path):
    totals = [float(e) for e in range(12)]
    run = _fake_run(tmp_path, totals, snapshot_episodes=[4, 9], best_episode=11)
    cfg = CollectConfig(policies=str(run), tiers=("expert", "medium", "random"), episodes=1)
    tiers = {t["tier"]: t for t in resolve_tiers(cfg)}
    assert tiers["expert"]["spec"] == f"sac:{run / 'best'}"
    assert tiers["medium"]["spec"].startswith("sac:") and "checkpoints" in tiers["medium"]["spec"]
    assert tiers["random"]["spec"] == "random" and tiers["random"]["dir"] is None


def test_cli_collect_writes_a_dataset_and_records_its_command(tmp_path, capsys):
    out = tmp_path / "ds"
    argv = ["collect", "--out", str(out), "--episodes", "2", "--tier", "expert=scripted", "random",
            "--arena", "max_steps=30", "--seed", "5", "--no-progress"]  # fmt: skip
    assert cli_main(argv) == 0
    m = read_manifest(out)
    assert m["episodes"] == 4 and m["config"]["seed"] == 5 and m["config"]["env"]["max_steps"] == 30
    assert m["command"].startswith("mmots collect --out") and "--tiers expert=scripted random" in m["command"]
    assert "content sha256" in capsys.readouterr().out
    assert cli_main(["dataset-info", str(out)]) == 0


def test_cli_bad_argument_exits_2_naming_the_field(tmp_path, capsys):
    assert cli_main(["collect", "--out", str(tmp_path / "ds"), "--episodes", "0"]) == 2
    assert "episodes" in capsys.readouterr().err


@pytest.fixture(scope="module")
def sac_run(tmp_path_factory):
    """A stage-1 run directory with real (untrained) SAC models: best/, checkpoints/ep000002/, final/."""
    from mmots.envs import pursuit_evasion_v0
    from mmots.marl.callbacks import save_models
    from mmots.marl.manager import MultiAgentSAC

    run = tmp_path_factory.mktemp("sac_run")
    arena = {"mode": "train", "n_pursuers": 2, "n_evaders": 2, "evader": "static", "max_steps": 30}
    env = pursuit_evasion_v0.parallel_env(**arena)
    kw = {"learning_starts": 10, "buffer_size": 100, "policy_kwargs": {"net_arch": [8]}}
    for seed, sub, episode, total in [
        (1, "best", 5, 100.0),
        (2, "checkpoints/ep000002", 1, 40.0),
        (3, "final", 7, 90.0),
    ]:
        manager = MultiAgentSAC(env, sac_kwargs=kw, seed=seed)
        save_models(manager, run / sub, {"episode": episode, "total_reward": total})
    totals = [0.0, 40.0, 60.0, 70.0, 80.0, 100.0, 90.0, 90.0]
    (run / "config.json").write_text(json.dumps({"arena": arena}))
    with open(run / "episodes.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["episode", "total_reward"])
        w.writeheader()
        w.writerows({"episode": e, "total_reward": t} for e, t in enumerate(totals))
    return run


def test_expert_and_medium_tiers_fly_the_saved_sac_models_and_hash_their_files(sac_run, tmp_path):
    cfg = CollectConfig(policies=str(sac_run), tiers=("expert", "medium"), episodes=2, batch_episodes=2)
    m = collect_to_disk(cfg, tmp_path / "ds", progress=False)
    assert m["config"]["env"]["max_steps"] == 30  # the arena comes from the run's config.json
    assert m["policies"]["expert"]["spec"] == f"sac:{sac_run / 'best'}"
    assert "pursuer_0.zip" in m["policies"]["expert"]["files"]
    # medium: window means ending at episode 1 -> 20, at episode 7 (final) -> 86; half the best is 50
    assert m["policies"]["medium"]["selected"]["episode"] == 1
    assert m["policies"]["medium"]["spec"].endswith("ep000002")
    ds = load_dataset(tmp_path / "ds")
    expert = np.asarray(ds["tier"]) == "expert"
    acts = [r["actions"] for r in ds]
    # different weights fly differently on the same seeded episodes
    assert not np.array_equal(acts[int(np.flatnonzero(expert)[0])], acts[int(np.flatnonzero(~expert)[0])])


def test_stochastic_sac_collection_is_reproducible_and_differs_from_deterministic(sac_run):
    cfg = dict(policies=str(sac_run), tiers=("expert",), episodes=2, batch_episodes=2)
    a = content_sha256(collect(CollectConfig(**cfg, stochastic=True), progress=False).dataset)
    b = content_sha256(collect(CollectConfig(**cfg, stochastic=True), progress=False).dataset)
    c = content_sha256(collect(CollectConfig(**cfg), progress=False).dataset)
    assert a == b != c


def test_a_fresh_process_regenerates_the_same_sha256(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    out = tmp_path / "ds"
    script = (
        "import sys; from mmots.data.collect import CollectConfig, collect_to_disk; "
        "collect_to_disk(CollectConfig(tiers=('random',), episodes=2, arena={'max_steps': 30}, batch_episodes=2), "
        "sys.argv[1], progress=False)"
    )
    env = {**os.environ, "PYTHONPATH": str(repo), "HF_HUB_OFFLINE": "1", "PYTHONHASHSEED": "123"}
    subprocess.run(
        [sys.executable, "-c", script, str(out)], check=True, env=env, cwd=repo, capture_output=True
    )
    here = collect(
        CollectConfig(tiers=("random",), episodes=2, arena={"max_steps": 30}, batch_episodes=2),
        progress=False,
    )
    assert read_manifest(out)["content_sha256"] == content_sha256(here.dataset)


@pytest.mark.slow
def test_full_length_paper_setting_episodes_round_trip(tmp_path):
    """Two 3000-step train-mode episodes (the paper's setting) with the scripted pursuer: saved, verified, loaded."""
    m = collect_to_disk(
        CollectConfig(tiers=("expert=scripted",), episodes=2), tmp_path / "ds", progress=False
    )
    assert m["config"]["env"]["max_steps"] == 3000 and m["config"]["env"]["n_evaders"] == 2
    ds = load_dataset(tmp_path / "ds")
    assert content_sha256(ds) == m["content_sha256"]
    assert m["max_return"] > 0


def test_collection_progress_in_a_log_file_is_one_line_per_batch_at_most(capsys):
    collect(_cfg(episodes=4, batch_episodes=1, tiers=("random",)), progress=True)  # stderr: not a terminal
    lines = [line for line in capsys.readouterr().err.splitlines() if line.startswith("collect")]
    assert len(lines) == 4 and lines[-1].startswith("collect: 4/4 episodes, tier=random, steps_per_s=")


def test_game_mode_collection_progress_names_the_team_size(capsys):
    # a team stage collects one table per team size: each line says which
    collect(_cfg(episodes=2, mode="game", tiers=("random",), arena={**SHORT, "n_pursuers": 3}), progress=True)
    lines = [line for line in capsys.readouterr().err.splitlines() if line.startswith("collect")]
    assert lines and all(line.startswith("collect n3: ") for line in lines)
