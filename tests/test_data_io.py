"""Specifications of saving and loading dataset directories: atomic, checked, refusing corrupt directories."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import datasets
import numpy as np
import pytest

from mmots import _fs
from mmots.data import (
    IntegrityError,
    content_sha256,
    load_dataset,
    read_manifest,
    rows_to_dataset,
    save_dataset,
)
from mmots.data import io as data_io
from mmots.data.testing import synthetic_rows

REPO = Path(__file__).resolve().parents[1]
OBS_SPACE = (np.zeros(28), np.r_[np.full(27, 50.0), np.inf])


def _save(path, seed=0, **kw):
    ds = rows_to_dataset(synthetic_rows(3, seed=seed))
    return ds, save_dataset(
        ds, path, config={"mode": "train", "tiers": ["expert"], "seed": seed}, obs_space=OBS_SPACE, **kw
    )


def test_save_then_load_keeps_the_content_hash_and_numpy_format(tmp_path):
    ds, manifest = _save(tmp_path / "ds")
    loaded = load_dataset(tmp_path / "ds")
    assert isinstance(loaded, datasets.Dataset)
    assert loaded.format["type"] == "numpy"
    assert content_sha256(loaded) == content_sha256(ds) == manifest["content_sha256"]
    assert isinstance(loaded[0]["observations"], np.ndarray) and loaded[0]["observations"].dtype == np.float32


def test_manifest_holds_counts_normalisation_and_max_return(tmp_path):
    ds, manifest = _save(tmp_path / "ds")
    on_disk = read_manifest(tmp_path / "ds")
    assert on_disk["content_sha256"] == manifest["content_sha256"]
    assert on_disk["rows"] == 9 and on_disk["episodes"] == 3
    assert on_disk["steps"] == int(sum(ds["length"]))
    pursuer_obs = np.concatenate(
        [r["observations"] for r in ds.with_format("numpy") if r["role"] == "pursuer"]
    )
    np.testing.assert_allclose(on_disk["obs_mean"], pursuer_obs.mean(0), rtol=1e-6)
    np.testing.assert_allclose(on_disk["obs_std"], pursuer_obs.std(0), rtol=1e-5)
    pursuer_returns = [float(r["episode_return"]) for r in ds.with_format("numpy") if r["role"] == "pursuer"]
    assert on_disk["max_return"] == max(pursuer_returns)
    assert {"datasets", "numpy", "python"} <= set(on_disk["versions"])
    assert on_disk["spaces"]["observation"]["high"][-1] is None  # inf stored as null


def test_directory_has_a_dataset_card_with_schema_units_and_hash(tmp_path):
    _, manifest = _save(tmp_path / "ds", command="mmots collect --policies X --out ds")
    card = (tmp_path / "ds" / "README.md").read_text()
    assert "returns_to_go" in card and "rad" in card and "(m)" in card
    assert manifest["content_sha256"] in card
    assert "mmots collect --policies X --out ds" in card


def test_existing_dataset_is_replaced_only_with_overwrite(tmp_path):
    _save(tmp_path / "ds", seed=0)
    with pytest.raises(ValueError, match="out: .*already holds a dataset"):
        _save(tmp_path / "ds", seed=1)
    _, m1 = _save(tmp_path / "ds", seed=1, overwrite=True)
    assert read_manifest(tmp_path / "ds")["content_sha256"] == m1["content_sha256"]
    assert [p.name for p in tmp_path.iterdir()] == ["ds"]  # no temporary sibling left behind


def test_a_directory_that_is_not_a_dataset_is_never_replaced(tmp_path):
    (tmp_path / "ds").mkdir()
    (tmp_path / "ds" / "precious.txt").write_text("keep me")
    with pytest.raises(ValueError, match="not an mmots dataset"):
        _save(tmp_path / "ds", overwrite=True)
    assert (tmp_path / "ds" / "precious.txt").read_text() == "keep me"


@pytest.mark.parametrize("stage", ["render_card", "atomic_write_json"])
def test_save_interrupted_by_an_exception_leaves_the_previous_dataset(tmp_path, monkeypatch, stage):
    _, m0 = _save(tmp_path / "ds", seed=0)

    def boom(*a, **k):
        raise RuntimeError("disk full")

    # the card is rendered by mmots.data.io, the manifest written by mmots._fs (last)
    monkeypatch.setattr(data_io if stage == "render_card" else _fs, stage, boom)
    with pytest.raises(RuntimeError, match="disk full"):
        _save(tmp_path / "ds", seed=1, overwrite=True)
    assert content_sha256(load_dataset(tmp_path / "ds")) == m0["content_sha256"]
    assert [p.name for p in tmp_path.iterdir()] == ["ds"]


_KILL_SCRIPT = textwrap.dedent(
    """
    import sys, time
    from pathlib import Path
    import numpy as np
    from mmots import _fs
    from mmots.data import rows_to_dataset, save_dataset
    from mmots.data.testing import synthetic_rows
    path, stage, ready = Path(sys.argv[1]), sys.argv[2], Path(sys.argv[3])

    def hang():
        ready.write_text("x")
        time.sleep(60)

    if stage == "save_to_disk":
        import datasets
        real_save = datasets.Dataset.save_to_disk
        def slow_save(self, p, **k):
            real_save(self, p, **k)
            (Path(p) / "data-00000-of-00001.arrow").write_bytes(b"half written")
            hang()
        datasets.Dataset.save_to_disk = slow_save
    else:
        def slow_manifest(p, obj, **k):
            Path(p).write_text('{"format": "mmots-dataset", "rows": ')  # torn write
            hang()
        _fs.atomic_write_json = slow_manifest
    ds = rows_to_dataset(synthetic_rows(3, seed=1))
    save_dataset(ds, path, overwrite=True)
    """
)


@pytest.mark.parametrize("stage", ["save_to_disk", "atomic_write_json"])
def test_save_killed_midway_leaves_the_previous_dataset_readable(tmp_path, stage):
    _, m0 = _save(tmp_path / "ds", seed=0)
    ready = tmp_path / "ready"
    env = {**os.environ, "PYTHONPATH": str(REPO), "HF_HUB_OFFLINE": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-c", _KILL_SCRIPT, str(tmp_path / "ds"), stage, str(ready)],
        env=env,
        cwd=REPO,
        stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 60
        while not ready.exists():
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "the saving subprocess never reached the kill point"
            time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert content_sha256(load_dataset(tmp_path / "ds")) == m0["content_sha256"]
    leftovers = [p.name for p in tmp_path.iterdir() if p.name.startswith(".ds.tmp-")]
    assert leftovers, "the killed save should have been writing into a temporary sibling"
    _, m1 = _save(tmp_path / "ds", seed=1, overwrite=True)  # the next save cleans up after the dead one
    assert read_manifest(tmp_path / "ds")["content_sha256"] == m1["content_sha256"]
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".ds.tmp-")]


def test_directory_without_manifest_is_refused_as_incomplete(tmp_path):
    rows_to_dataset(synthetic_rows(2)).save_to_disk(str(tmp_path / "ds"))
    with pytest.raises(IntegrityError, match="incomplete: no manifest.json"):
        load_dataset(tmp_path / "ds")


def test_missing_directory_raises_file_not_found(tmp_path):
    with pytest.raises(IntegrityError, match="does not exist"):
        load_dataset(tmp_path / "nope")


def _arrow(path: Path) -> Path:
    return next(path.glob("data-*.arrow"))


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda p: _arrow(p).unlink(), "incomplete: data-.*missing"),
        (lambda p: _arrow(p).write_bytes(_arrow(p).read_bytes()[:-100]), "corrupt: .*bytes"),
        (lambda p: _arrow(p).write_bytes(_arrow(p).read_bytes()[:-8] + b"\x00" * 8), "corrupt: its SHA-256"),
        (lambda p: (p / "manifest.json").write_text("{not json"), "unreadable"),
        (lambda p: (p / "manifest.json").write_text(json.dumps({"format": "other"})), "not an mmots dataset"),
    ],
)
def test_corrupt_directory_is_refused_with_a_clear_error(tmp_path, damage, message):
    _save(tmp_path / "ds")
    damage(tmp_path / "ds")
    with pytest.raises(IntegrityError, match=message):
        load_dataset(tmp_path / "ds")


def test_consistent_files_with_a_tampered_manifest_hash_are_refused(tmp_path):
    _save(tmp_path / "ds")
    m = read_manifest(tmp_path / "ds")
    m["content_sha256"] = "0" * 64
    (tmp_path / "ds" / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(IntegrityError, match="content SHA-256"):
        load_dataset(tmp_path / "ds")


def test_bad_obs_space_raises_value_error_naming_the_field(tmp_path):
    ds = rows_to_dataset(synthetic_rows(1))
    with pytest.raises(ValueError, match="obs_space"):
        save_dataset(ds, tmp_path / "ds", obs_space=(np.zeros(3), np.ones(3)))


def test_a_table_failing_integrity_is_never_written(tmp_path):
    rows = synthetic_rows(2)
    rows[0] = dict(rows[0], returns_to_go=rows[0]["returns_to_go"] + 1)
    with pytest.raises(IntegrityError):
        save_dataset(rows_to_dataset(rows), tmp_path / "ds")
    assert not (tmp_path / "ds").exists()


def test_overwrite_without_atomic_exchange_falls_back_to_two_renames(tmp_path, monkeypatch):
    _save(tmp_path / "ds", seed=0)
    monkeypatch.setattr(_fs, "_exchange", lambda a, b: False)  # e.g. macOS, or an old kernel
    _, m1 = _save(tmp_path / "ds", seed=1, overwrite=True)
    assert content_sha256(load_dataset(tmp_path / "ds")) == m1["content_sha256"]
    assert [p.name for p in tmp_path.iterdir()] == ["ds"]


def test_missing_dataset_after_an_interrupted_fallback_swap_points_to_the_backup(tmp_path):
    _save(tmp_path / "ds")
    (tmp_path / "ds").rename(tmp_path / ".ds.old-999999-abcd")  # killed between the two renames
    with pytest.raises(IntegrityError, match=r"previous dataset at '\.ds\.old-999999-abcd'"):
        load_dataset(tmp_path / "ds")


def test_selecting_pursuer_rows_writes_nothing_into_the_dataset_directory(tmp_path):
    from mmots.data import select_rows

    _save(tmp_path / "ds")
    before = sorted(p.name for p in (tmp_path / "ds").iterdir())
    pursuers = select_rows(load_dataset(tmp_path / "ds"), role="pursuer")
    assert set(np.asarray(pursuers["role"]).tolist()) == {"pursuer"} and len(pursuers) == 6
    assert sorted(p.name for p in (tmp_path / "ds").iterdir()) == before
    load_dataset(tmp_path / "ds")  # still verifies


def test_fast_load_skips_hashing_but_still_catches_a_truncated_file(tmp_path):
    _save(tmp_path / "ds")
    arrow = _arrow(tmp_path / "ds")
    arrow.write_bytes(arrow.read_bytes()[:-1])
    with pytest.raises(IntegrityError, match="corrupt"):
        load_dataset(tmp_path / "ds", verify=False)
