"""Specifications of the dataset schema, returns-to-go, canonical hashing and integrity checks (no env needed)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mmots.data import (
    FEATURES,
    IntegrityError,
    check_dataset,
    content_sha256,
    make_row,
    returns_to_go,
    rows_to_dataset,
)
from mmots.data.hashing import rows_sha256
from mmots.data.testing import synthetic_rows


def test_returns_to_go_are_exact_suffix_sums_of_integer_rewards():
    rewards = np.array([2, -2, 80, 0, -500, 2], dtype=np.float32)
    expected = [sum(int(r) for r in rewards[t:]) for t in range(len(rewards))]
    assert returns_to_go(rewards).tolist() == expected
    assert returns_to_go(rewards).dtype == np.float32


def test_returns_to_go_match_fsum_on_a_3000_step_float_episode():
    r = np.random.default_rng(1).normal(size=3000).astype(np.float32)
    rtg = returns_to_go(r)
    exact = np.array([math.fsum(r[t:].astype(np.float64)) for t in range(0, 3000, 37)], dtype=np.float32)
    assert np.array_equal(rtg[::37], exact)


def test_returns_to_go_rejects_nan():
    with pytest.raises(ValueError, match="rewards"):
        returns_to_go([1.0, float("nan")])


def test_features_declare_float32_for_every_float_column():
    for name in ("observations", "actions"):
        assert FEATURES[name].dtype == "float32"
    for name in ("rewards", "returns_to_go"):
        assert FEATURES[name].feature.dtype == "float32"
    assert FEATURES["episode_return"].dtype == "float32"


def test_table_built_from_float64_input_stores_float32_with_declared_schema():
    ds = rows_to_dataset(synthetic_rows(2)).with_format("numpy")
    row = ds[0]
    assert row["observations"].dtype == np.float32 and row["observations"].shape[1] == 28
    assert row["actions"].dtype == np.float32 and row["actions"].shape[1] == 2
    assert row["rewards"].dtype == np.float32 and row["returns_to_go"].dtype == np.float32
    assert row["timesteps"].tolist() == list(range(int(row["length"])))
    assert row["episode_return"] == row["returns_to_go"][0]


@pytest.mark.parametrize(
    ("field", "kwargs"),
    [
        ("observations", {"observations": np.zeros((4, 27))}),
        ("actions", {"actions": np.zeros((3, 2))}),
        ("rewards", {"rewards": np.array([0.0, np.inf, 0.0, 0.0])}),
        ("role", {"role": "referee"}),
        ("tier", {"tier": "legendary"}),
        ("episode_id", {"episode_id": -1}),
        ("truncated", {"terminated": True, "truncated": True}),
    ],
)
def test_make_row_rejects_bad_input_naming_the_field(field, kwargs):
    base = dict(
        observations=np.zeros((4, 28)),
        actions=np.zeros((4, 2)),
        rewards=np.zeros(4),
        terminated=False,
        truncated=True,
        episode_id=0,
        agent_id="pursuer_0",
        role="pursuer",
        tier="expert",
        seed=0,
        captures=0,
        collided=False,
    )
    base.update(kwargs)
    with pytest.raises(ValueError, match=field):
        make_row(**base)


def test_content_hash_of_table_equals_hash_of_the_rows_it_was_built_from():
    rows = synthetic_rows(3)
    assert content_sha256(rows_to_dataset(rows)) == rows_sha256(rows)


def test_arrow_built_table_equals_the_from_dict_table():
    import datasets

    rows = synthetic_rows(5)
    cols = {name: [r[name] for r in rows] for name in FEATURES}
    reference = datasets.Dataset.from_dict(cols, features=FEATURES)
    built = rows_to_dataset(rows, chunk_rows=2)  # several record batches
    assert built.features == reference.features
    assert content_sha256(built) == content_sha256(reference)


def test_content_hash_changes_when_one_reward_changes():
    rows = synthetic_rows(3)
    before = rows_sha256(rows)
    rows[4]["rewards"] = rows[4]["rewards"].copy()
    rows[4]["rewards"][0] += 1.0
    assert rows_sha256(rows) != before


def test_content_hash_is_independent_of_the_datasets_fingerprint():
    rows = synthetic_rows(2)
    a, b = rows_to_dataset(rows), rows_to_dataset(rows)
    b = b.flatten_indices()  # a transform: new fingerprint, same content
    assert content_sha256(a) == content_sha256(b)


def test_integrity_counts_rows_episodes_and_steps():
    rows = synthetic_rows(3)
    counts = check_dataset(rows_to_dataset(rows))
    assert counts["rows"] == 9 and counts["episodes"] == 3
    assert counts["steps"] == sum(r["length"] for r in rows)
    assert counts["joint_steps"] == sum(r["length"] for r in rows[::3])


def _corrupt(rows, i, **changes):
    rows = [dict(r) for r in rows]
    rows[i].update(changes)
    return rows


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda r: _corrupt(r, 1, length=r[1]["length"] + 1), "observations shape"),
        (lambda r: _corrupt(r, 1, rewards=r[1]["rewards"][:-1]), "rewards has"),
        (lambda r: _corrupt(r, 1, returns_to_go=r[1]["returns_to_go"] + 1), "returns_to_go"),
        (lambda r: _corrupt(r, 1, actions=r[1]["actions"] * 3), "action space"),
        (lambda r: _corrupt(r, 1, timesteps=r[1]["timesteps"] + 1), "timesteps"),
        (lambda r: _corrupt(r, 1, agent_id="pursuer_0"), "appears twice"),
        (lambda r: _corrupt(r, 1, seed=7), "two seeds"),
        (
            lambda r: [dict(x, episode_id=x["episode_id"] + 1) if x["episode_id"] >= 1 else x for x in r],
            "contiguous",
        ),
        (lambda r: r[3:] + r[:3], "contiguous"),
        (lambda r: _corrupt(r, 0, episode_return=np.float32(1e6)), "episode_return"),
    ],
)
def test_integrity_check_refuses_an_inconsistent_table(change, message):
    rows = change(synthetic_rows(3))
    with pytest.raises(IntegrityError, match=message):
        check_dataset(rows_to_dataset(rows))


def test_integrity_check_refuses_an_early_terminal_flag():
    rows = synthetic_rows(2)
    term = rows[0]["terminals"].copy()
    term[0] = True
    with pytest.raises(IntegrityError, match="terminal flag before the last step"):
        check_dataset(rows_to_dataset(_corrupt(rows, 0, terminals=term)))


def test_integrity_check_refuses_observations_outside_the_recorded_space():
    rows = synthetic_rows(2)
    spaces = {"observation": {"low": [0.0] * 28, "high": [50.0] * 27 + [None]}}
    check_dataset(rows_to_dataset(rows), {"spaces": spaces})  # inside: accepted
    obs = rows[2]["observations"].copy()
    obs[-1, 3] = 50.5
    with pytest.raises(IntegrityError, match=r"row 2 .*observations\[:, 3\] outside the observation space"):
        check_dataset(rows_to_dataset(_corrupt(rows, 2, observations=obs)), {"spaces": spaces})


def test_integrity_check_refuses_counts_that_disagree_with_the_manifest():
    ds = rows_to_dataset(synthetic_rows(2))
    counts = check_dataset(ds)
    with pytest.raises(IntegrityError, match="steps: the table has"):
        check_dataset(ds, {**counts, "steps": counts["steps"] + 1})


@pytest.mark.parametrize("with_evader", [True, False])
def test_stage2_synthetic_tables_satisfy_the_dataset_contract(with_evader):
    from mmots.dt.synthetic import synthetic_table

    table, stats = synthetic_table(n_episodes=3, n_pursuers=2, length=(5, 9), seed=1, with_evader=with_evader)
    counts = check_dataset(table)  # the dataset's own check: schema, per-row and per-episode rules
    assert counts["rows"] == 3 * (3 if with_evader else 2)
    assert content_sha256(table)  # hashable like a collected table (every column of the schema)
    assert stats["max_return"] == max(
        r for r, role in zip(table["episode_return"], table["role"]) if role == "pursuer"
    )
