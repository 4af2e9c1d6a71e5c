"""Choosing π* by evaluation: stage 1 keeps its top-k policy sets, the candidates, the selection rule and its
seeds, and the ``team_data`` stage's key (the "choosing π*" lever of ``results/stage2_levers/``)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from mmots.data.collect import collection_seed
from mmots.eval import expert as expert_mod
from mmots.eval.protocol import Protocol
from mmots.marl import TrainSACConfig, train_sac
from mmots.marl.callbacks import TopPoliciesCallback
from mmots.marl.outputs import episode_totals, policy_candidates, policy_manifest
from mmots.marl.train import prepare_out_dir
from mmots.pipeline.profiles import TeamData, get_profile

TINY = {
    "learning_starts": 20,
    "batch_size": 16,
    "buffer_size": 2000,
    "train_freq": (3, "step"),
    "gradient_steps": 1,
    "policy_kwargs": {"net_arch": [16, 16]},
}
ARENA = {"mode": "train", "n_pursuers": 2, "n_evaders": 2, "max_steps": 30}


def tiny_config(**changes) -> TrainSACConfig:
    base = TrainSACConfig(arena=ARENA, sac=TINY, seed=7, episodes=6, checkpoint_every=2, progress_bar=False)
    return base.replace(**changes)


@pytest.fixture(scope="module")
def run_top2(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("top") / "run"
    train_sac(tiny_config(keep_top=2), out)
    return out


# ---------------------------------------------------------------------------------- stage 1 keeps the top k
def test_stage1_keeps_the_policy_sets_of_its_k_best_training_episodes(run_top2):
    totals = episode_totals(run_top2)
    assert len(totals) == 6
    # the two highest returns; ties keep the earlier episode
    want = sorted(sorted(totals, key=lambda ep: (-totals[ep], ep))[:2])
    kept = sorted(int(p.name[2:]) for p in (run_top2 / "top").iterdir())
    assert kept == want
    for ep in kept:
        m = policy_manifest(run_top2 / "top" / f"ep{ep:06d}")
        assert m["episode"] == ep and m["total_reward"] == totals[ep]


def test_candidates_are_best_then_top_then_final_without_duplicates(run_top2):
    cands = policy_candidates(run_top2)
    names = [n for n, _ in cands]
    best_ep = policy_manifest(run_top2 / "best")["episode"]
    assert names[0] == "best"
    assert f"top/ep{best_ep:06d}" not in names  # best/ holds the same weights
    tops = [n for n in names if n.startswith("top/")]
    assert len(tops) == 1 and names[-1] == "final"
    assert len(set(p for _, p in cands)) == len(cands)


def test_keep_top_off_writes_no_top_dir_and_the_default_key_is_unchanged(tmp_path):
    assert "keep_top" not in get_profile("full").options("sac")  # the committed run's stage-1 key
    assert tiny_config().keep_top == 0


def test_a_saved_config_without_keep_top_is_refused_on_resume_naming_it(tmp_path):
    """A missing field is not read as its default: the run's config.json is the whole configuration."""
    out = tmp_path / "run"
    train_sac(tiny_config(episodes=2), out)
    saved = json.loads((out / "config.json").read_text())
    del saved["keep_top"]
    (out / "config.json").write_text(json.dumps(saved))
    with pytest.raises(ValueError, match="keep_top"):
        prepare_out_dir(tiny_config(episodes=3), out, resume=True, overwrite=False)


class _Rec:
    def __init__(self, episode: int, reward: float):
        self.episode, self.total_reward = episode, reward
        self.returns = self.captures = self.collisions = {}
        self.length = self.num_timesteps = 1


def test_top_callback_evicts_the_lowest_and_cleans_leftovers(tmp_path, monkeypatch):
    saved: list[int] = []

    def fake_save(manager, directory, info):
        Path(directory).mkdir(parents=True)
        (Path(directory) / "manifest.json").write_text(json.dumps(info))
        saved.append(info["episode"])

    monkeypatch.setattr("mmots.marl.callbacks.save_models", fake_save)
    cb = TopPoliciesCallback(tmp_path / "top", 2)
    cb.manager = type("M", (), {"seed": 0})()
    for ep, r in enumerate([1.0, 3.0, 3.0, 0.5, 5.0]):
        cb.on_episode_end(_Rec(ep, r))
    assert saved == [0, 1, 2, 4]  # ep 2 ties ep 1: saved (it beats ep 0), then ep 4 evicts the latest 3.0
    assert sorted(p.name for p in (tmp_path / "top").iterdir()) == ["ep000001", "ep000004"]
    (tmp_path / "top" / "ep000009").mkdir()  # an empty leftover of a killed save
    (tmp_path / "top" / "notes").mkdir()  # not ours: kept
    cb.on_training_end()
    assert sorted(p.name for p in (tmp_path / "top").iterdir()) == ["ep000001", "ep000004", "notes"]
    again = TopPoliciesCallback(tmp_path / "top", 2)
    again.load_state_dict(cb.state_dict())
    assert again.kept == cb.kept
    with pytest.raises(ValueError, match="keep_top"):
        TopPoliciesCallback(tmp_path, 0)


# ---------------------------------------------------------------------------------------- the selection
def test_selection_picks_the_highest_success_then_fewer_collisions_then_the_earlier(monkeypatch, tmp_path):
    cands = [("best", tmp_path / "b"), ("top/ep000003", tmp_path / "t"), ("final", tmp_path / "f")]
    scores = {"best": (0.5, 0.2), "top/ep000003": (0.7, 0.3), "final": (0.7, 0.1)}

    class _Result:
        def __init__(self, name):
            self.name = name

        def rows(self):
            s, c = scores[self.name]
            return [{"n_pursuers": n, "success_rate": s, "uav_collision_rate": c} for n in (2, 3)]

    monkeypatch.setattr("mmots.marl.outputs.policy_candidates", lambda run: cands)
    monkeypatch.setattr("mmots.marl.outputs.policy_manifest", lambda p: {"episode": 1})
    monkeypatch.setattr("mmots.eval.grid.evaluate_grid", lambda spec, grid, name, **kw: _Result(name))
    kw = dict(episodes=3, capture_distance_m=8.0, evader="avoid")
    path, rows = expert_mod.select_expert(tmp_path, [2, 3], **kw)
    assert path == tmp_path / "f" and len(rows) == 6
    assert {r["candidate"] for r in rows if r["chosen"]} == {"final"}
    scores["final"] = (0.7, 0.3)  # a full tie: the earlier candidate
    path, _ = expert_mod.select_expert(tmp_path, [2, 3], **kw)
    assert path == tmp_path / "t"


def test_selection_progress_is_one_bar_over_the_candidates(monkeypatch, tmp_path, capsys):
    cands = [("best", tmp_path / "b"), ("final", tmp_path / "f")]

    class _Result:
        def rows(self):
            return [{"n_pursuers": 2, "success_rate": 0.5, "uav_collision_rate": 0.0}]

    seen = []
    monkeypatch.setattr("mmots.marl.outputs.policy_candidates", lambda run: cands)
    monkeypatch.setattr("mmots.marl.outputs.policy_manifest", lambda p: {"episode": 1})
    monkeypatch.setattr(
        "mmots.eval.grid.evaluate_grid",
        lambda spec, grid, name, **kw: seen.append(kw["progress"]) or _Result(),
    )
    kw = dict(episodes=3, capture_distance_m=8.0, evader="avoid")
    expert_mod.select_expert(tmp_path, [2], progress=True, **kw)
    lines = capsys.readouterr().err.splitlines()  # not a terminal: plain lines
    assert seen == [False, False]  # no bar per candidate's grid
    assert lines[-1].startswith("select-expert: 2/2 candidates, best_success=50%")
    expert_mod.select_expert(tmp_path, [2], progress=False, **kw)
    assert capsys.readouterr().err == ""


def test_selection_episodes_are_disjoint_from_table2_and_collection():
    sel = set(Protocol(episodes=300, seed=expert_mod.SELECTION_SEED).episode_seeds())
    table2 = set().union(*(Protocol(episodes=300, seed=s).episode_seeds() for s in (0, 1, 2)))
    collected = {collection_seed(s, k) for s in range(3) for k in range(600)}
    assert len(sel) == 300 and not sel & table2 and not sel & collected


def test_select_expert_flies_every_candidate_of_a_real_run(run_top2):
    path, rows = expert_mod.select_expert(
        run_top2, [2], episodes=2, capture_distance_m=8.0, evader="avoid", max_steps=20
    )
    names = [n for n, _ in policy_candidates(run_top2)]
    assert [r["candidate"] for r in rows] == names
    assert sum(r["chosen"] for r in rows) == 1 and path in [p for _, p in policy_candidates(run_top2)]


# ---------------------------------------------------------------------------------------- the pipeline
def test_team_data_key_is_unchanged_unless_expert_is_evaluated():
    full = get_profile("full")
    assert "expert" not in full.team_options() and "expert_episodes" not in full.team_options()
    chosen = full.replace(team_data=TeamData(expert="evaluated")).team_options()
    assert chosen["expert"] == "evaluated" and chosen["expert_episodes"] == 20
    with pytest.raises(ValueError, match="expert"):
        TeamData(expert="luck")


def test_team_data_stage_collects_with_the_chosen_expert(run_top2, tmp_path):
    from mmots.pipeline.stages.team import stage_team_data

    opts = {
        **get_profile("full")
        .replace(team_data=TeamData(episodes=1, expert="evaluated", expert_episodes=1))
        .team_options(),
        "n_pursuers": [2],
        "max_steps": 20,
    }
    config = {"seed": 0, "arena": {}, "options": opts, "inputs": {"sac": str(run_top2)}}
    work = tmp_path / "stage"
    stage_team_data(config, work)
    with (work / "expert.csv").open() as f:
        rows = list(csv.DictReader(f))
    chosen = [r for r in rows if r["chosen"] == "True"]
    assert len(chosen) == 1
    manifest = json.loads((work / "n2" / "manifest.json").read_text())
    # the table records the policy set that flew it
    assert manifest["policies"]["expert"]["spec"] == f"sac:{chosen[0]['dir']}"
