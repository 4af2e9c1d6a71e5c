"""``mmots export-minari``: the offline data as Minari datasets, loaded back offline with minari.load_dataset
from a local MINARI_DATASETS_PATH, episode for episode the rows of the ``datasets`` table."""

from __future__ import annotations

import numpy as np
import pytest

from mmots.cli import main as cli_main
from mmots.data import load_dataset
from mmots.data.collect import CollectConfig, collect_to_disk
from mmots.envs.single_agent import SingleAgentView

minari = pytest.importorskip("minari")


@pytest.fixture(scope="module")
def tables(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds")
    train = root / "datasets" / "seed0"
    game = root / "datasets" / "team-seed0" / "n3"
    collect_to_disk(
        CollectConfig(tiers=("expert=scripted",), episodes=3, arena={"max_steps": 40}, batch_episodes=3),
        train,
        progress=False,
    )
    collect_to_disk(
        CollectConfig(
            tiers=("expert=scripted",), episodes=3, mode="game", arena={"max_steps": 60, "n_pursuers": 3}
        ),
        game,
        progress=False,
    )
    return train, game


def _load(root, dataset_id, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return minari.load_dataset(dataset_id)


def _check_against_table(mds, rows):
    episodes = list(mds.iterate_episodes())
    assert len(episodes) == len(rows) == mds.total_episodes
    assert mds.total_steps == sum(int(r["length"]) for r in rows)
    for ep, row in zip(episodes, rows, strict=True):
        T = int(row["length"])
        assert ep.actions.shape == (T, 2) and ep.observations.shape == (T + 1, 28)
        np.testing.assert_array_equal(ep.observations[:T], row["observations"])
        np.testing.assert_array_equal(ep.actions, row["actions"])
        np.testing.assert_array_equal(ep.rewards, row["rewards"])
        assert float(np.sum(ep.rewards, dtype=np.float64)) == pytest.approx(float(row["episode_return"]))
        assert float(np.sum(ep.rewards, dtype=np.float64)) == pytest.approx(float(row["returns_to_go"][0]))
        np.testing.assert_array_equal(ep.terminations, row["terminals"])
        # the episode ends exactly once: a terminal of its own, else a truncation at its last step
        ends = ep.terminations | ep.truncations
        assert ends[-1] and not ep.truncations[:-1].any()
        assert ep.truncations[-1] == (not row["terminals"][-1])


def test_a_train_table_becomes_one_minari_dataset_per_learner(tables, tmp_path, monkeypatch):
    from mmots.data.minari import export_minari

    train, _ = tables
    ids = export_minari(train, tmp_path)
    assert ids == ["mmots/pursuit-evasion/seed0-pursuer_0-v0", "mmots/pursuit-evasion/seed0-pursuer_1-v0"]
    table = load_dataset(train)
    for agent, dataset_id in zip(("pursuer_0", "pursuer_1"), ids, strict=True):
        mds = _load(tmp_path, dataset_id, monkeypatch)
        rows = [r for r in table if r["agent_id"] == agent]
        _check_against_table(mds, rows)
        view = SingleAgentView(agent=agent, mode="train", max_steps=40)
        assert mds.observation_space == view.observation_space and mds.action_space == view.action_space
        spec = mds.spec.env_spec
        assert spec.id == "mmots/PursuitEvasion-v0" and spec.kwargs["agent"] == agent
        assert "content SHA-256" in mds.storage.metadata["description"]  # the data card


def test_a_team_table_becomes_one_dataset_of_its_team_size_and_its_env_is_recovered(
    tables, tmp_path, monkeypatch, capsys
):
    _, game = tables
    assert cli_main(["export-minari", str(game), "--root", str(tmp_path)]) == 0
    assert "mmots/pursuit-evasion/team-seed0-n3-v0" in capsys.readouterr().out
    mds = _load(tmp_path, "mmots/pursuit-evasion/team-seed0-n3-v0", monkeypatch)
    table = load_dataset(game)
    _check_against_table(mds, [r for r in table if r["role"] == "pursuer"])
    env = mds.recover_environment()  # the arena of the collection: 3 pursuers, game mode, 60 steps
    obs, _ = env.reset(seed=0)
    assert obs.shape == (28,) and env.unwrapped.parallel.config.n_pursuers == 3
    assert env.unwrapped.parallel.config.max_steps == 60


def test_an_existing_minari_id_is_refused_before_anything_is_written(tables, tmp_path):
    from mmots.data.minari import export_minari

    _, game = tables
    export_minari(game, tmp_path, name="x")
    with pytest.raises(ValueError, match=r"exists under .*\(not replaced\)"):
        export_minari(game, tmp_path, name="x")
    with pytest.raises(ValueError, match="per"):
        export_minari(game, tmp_path, per="agent")  # type: ignore[arg-type]
