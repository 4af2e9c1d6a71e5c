"""Specifications of mmots._fs: atomic files and directories, manifest last, stale temporaries, SHA-256, JSON."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mmots import _fs


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _listing(root: Path) -> dict[str, str]:
    return {p.relative_to(root).as_posix(): p.read_text() for p in sorted(root.rglob("*")) if p.is_file()}


# ------------------------------------------------------------------------------------------------ files
def test_a_write_failing_midway_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "table.csv"
    _fs.atomic_write_text(path, "old\n")

    def failing_fsync(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(_fs.os, "fsync", failing_fsync)
    with pytest.raises(OSError, match="No space left"):
        _fs.atomic_write_text(path, "new, and much longer than the old content\n")
    assert path.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["table.csv"]


def test_a_writer_raising_after_a_partial_write_leaves_the_old_file(tmp_path):
    path = tmp_path / "fig.png"
    _fs.atomic_write_bytes(path, b"old")
    with pytest.raises(RuntimeError, match="killed"), _fs.atomic_file(path) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".png"  # savefig infers the format from it
        tmp.write_bytes(b"half a PNG")
        raise RuntimeError("killed")
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["fig.png"]


def test_json_files_are_indented_sorted_and_end_with_a_newline(tmp_path):
    path = _fs.atomic_write_json(tmp_path / "a.json", {"b": np.float32(0.5), "a": (1, 2), "p": Path("x")})
    assert path.read_text() == '{\n  "a": [\n    1,\n    2\n  ],\n  "b": 0.5,\n  "p": "x"\n}\n'
    with pytest.raises(ValueError):
        _fs.atomic_write_json(path, {"loss": float("nan")}, allow_nan=False)
    assert json.loads(path.read_text())["b"] == 0.5  # the refused write left the file as it was


def test_config_hash_is_the_sha256_of_the_canonical_json():
    config = {"seed": 0, "arena": {"max_steps": 100}, "cells": (6.0, 7.0), "n": np.int64(3)}
    text = '{"arena":{"max_steps":100},"cells":[6.0,7.0],"n":3,"seed":0}'
    assert _fs.canonical_json(config) == text
    assert _fs.config_hash(config) == hashlib.sha256(text.encode()).hexdigest()[:12]
    assert _fs.config_hash(dict(reversed(list(config.items())))) == _fs.config_hash(config)


def test_sha256_of_known_bytes(tmp_path):
    abc = "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"  # FIPS 180-2, "abc"
    (tmp_path / "d" / "sub").mkdir(parents=True)
    (tmp_path / "d" / "sub" / "abc.txt").write_bytes(b"abc")
    (tmp_path / "d" / "empty").write_bytes(b"")
    assert _fs.bytes_sha256(b"abc") == abc
    assert _fs.file_sha256(tmp_path / "d" / "sub" / "abc.txt", chunk_bytes=2) == abc
    assert _fs.tree_sha256(tmp_path / "d") == {
        "empty": "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855",
        "sub/abc.txt": abc,
    }


# ------------------------------------------------------------------------------------------------ directories
def _build(path: Path, content: str, **kwargs) -> None:
    with _fs.atomic_dir(path, **kwargs) as d:
        (d.path / "weights.bin").write_text(content)
        (d.path / "sub").mkdir()
        (d.path / "sub" / "log.txt").write_text(content * 2)
        d.manifest = {"content": content}


def _complete(path: Path) -> dict[str, str] | None:
    """What a reader sees at ``path``: ``None`` when absent; a half directory fails the assertion."""
    if not path.exists():
        return None
    files = _listing(path)
    assert set(files) == {"weights.bin", "sub/log.txt", "manifest.json"}, files
    content = json.loads(files["manifest.json"])["content"]
    assert files["weights.bin"] == content and files["sub/log.txt"] == content * 2
    return files


@pytest.mark.parametrize("exchange", [True, False], ids=["renameat2", "two-renames"])
def test_the_directory_swap_never_exposes_a_half_directory(tmp_path, monkeypatch, exchange):
    path = tmp_path / "model"
    _build(path, "old")
    seen = []
    real_rename, real_exchange = os.rename, _fs._exchange

    def watch(result):
        seen.append(_complete(path))
        return result

    monkeypatch.setattr(_fs.os, "rename", lambda a, b: watch(real_rename(a, b)))
    monkeypatch.setattr(
        _fs, "_exchange", (lambda a, b: watch(real_exchange(a, b))) if exchange else (lambda a, b: False)
    )
    _build(path, "new")
    assert json.loads((path / "manifest.json").read_text()) == {"content": "new"}
    # after each rename a reader finds the new directory, or (between the fallback's two renames) none
    contents = [None if s is None else json.loads(s["manifest.json"])["content"] for s in seen]
    assert contents == (["new"] if exchange else [None, "new"])
    assert [p.name for p in tmp_path.iterdir()] == ["model"]  # the previous directory is gone


def test_the_manifest_is_written_last(tmp_path, monkeypatch):
    events = []
    real_write, real_replace = _fs.atomic_write_json, _fs.replace_dir

    def write(path, obj, **kwargs):
        events.append(("manifest", sorted(_listing(Path(path).parent))))
        return real_write(path, obj, **kwargs)

    def replace(src, dst):
        events.append(("swap", sorted(_listing(Path(src)))))
        return real_replace(src, dst)

    monkeypatch.setattr(_fs, "atomic_write_json", write)
    monkeypatch.setattr(_fs, "replace_dir", replace)
    _build(tmp_path / "model", "x")
    assert events == [
        ("manifest", ["sub/log.txt", "weights.bin"]),  # every other file is there before it
        ("swap", ["manifest.json", "sub/log.txt", "weights.bin"]),  # and nothing is written after it
    ]


def test_a_failed_or_manifestless_build_leaves_the_previous_directory(tmp_path):
    path = tmp_path / "model"
    _build(path, "old")
    with pytest.raises(RuntimeError, match="boom"), _fs.atomic_dir(path) as d:
        (d.path / "weights.bin").write_text("half")
        raise RuntimeError("boom")
    with pytest.raises(ValueError, match="no manifest"), _fs.atomic_dir(path) as d:
        (d.path / "weights.bin").write_text("new")
    assert _complete(path)["weights.bin"] == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["model"]


def test_a_new_directory_appears_complete(tmp_path):
    _build(tmp_path / "deep" / "model", "first", manifest_name="manifest.json")
    assert _complete(tmp_path / "deep" / "model")["weights.bin"] == "first"


# ------------------------------------------------------------------------------------------------ stale temporaries
def test_stale_cleanup_removes_only_its_own_names_of_dead_processes(tmp_path):
    dead, live, me = _dead_pid(), os.getppid(), os.getpid()
    removed = [f".model.tmp-{dead}-0123abcd", f".model.old-{dead}-deadbeef"]
    kept = [
        f".model.tmp-{me}-0123abcd",  # this process is writing it
        f".model.tmp-{live}-0123abcd",  # another live writer
        f".model.tmp-{dead}-notahex1",  # not a name mmots makes
        f".model.tmp-{dead}",
        f".model2.tmp-{dead}-0123abcd",  # another path's temporary
        f"model.tmp-{dead}-0123abcd",
        "model",
    ]
    for name in removed + kept:
        (tmp_path / name).mkdir()
        (tmp_path / name / "f").write_text("x")
    (tmp_path / f".model.tmp-{dead}-cafebabe").write_text("a killed file write")
    removed.append(f".model.tmp-{dead}-cafebabe")
    got = _fs.remove_stale_temporaries(tmp_path / "model")
    assert sorted(p.name for p in got) == sorted(removed)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(kept)


def test_stale_cleanup_matches_the_suffix_of_file_temporaries(tmp_path):
    dead = _dead_pid()
    (tmp_path / f".fig.png.tmp-{dead}-0123abcd.png").write_bytes(b"x")
    (tmp_path / f".fig.png.tmp-{dead}-0123abcd.jpg").write_bytes(b"x")
    assert [p.name for p in _fs.remove_stale_temporaries(tmp_path / "fig.png")] == [
        f".fig.png.tmp-{dead}-0123abcd.png"
    ]


def test_a_directory_build_clears_the_temporaries_of_a_killed_build(tmp_path):
    leftover = tmp_path / f".model.tmp-{_dead_pid()}-0123abcd"
    leftover.mkdir()
    (leftover / "weights.bin").write_text("half")
    _build(tmp_path / "model", "x")
    assert [p.name for p in tmp_path.iterdir()] == ["model"]


@pytest.fixture
def umask():
    """``umask(0o022)``: set the process umask for one test (and drop the cached file mode), restored after."""
    saved = os.umask(0o022)
    os.umask(saved)

    def set_umask(value: int) -> None:
        os.umask(value)
        _fs.file_mode.cache_clear()

    yield set_umask
    os.umask(saved)
    _fs.file_mode.cache_clear()


def _mode(path: Path) -> int:
    return path.stat().st_mode & 0o777


@pytest.mark.parametrize(("mask", "expected"), [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_files_are_written_with_the_users_umask(tmp_path, umask, mask, expected):
    umask(mask)
    assert _mode(_fs.atomic_write_text(tmp_path / "a.txt", "x")) == expected
    assert _mode(_fs.atomic_write_json(tmp_path / "a.json", {"a": 1})) == expected


def test_a_writer_that_creates_its_file_0600_still_commits_the_umask_mode(tmp_path, umask):
    umask(0o022)
    with _fs.atomic_file(tmp_path / "fig.png") as tmp:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)  # as tempfile.mkstemp does
        os.write(fd, b"png")
        os.close(fd)
    assert _mode(tmp_path / "fig.png") == 0o644


def test_the_files_of_a_directory_are_committed_with_the_umask_mode(tmp_path, umask):
    umask(0o022)
    with _fs.atomic_dir(tmp_path / "d") as d:
        (d.path / "sub").mkdir()
        (d.path / "sub" / "w.bin").write_bytes(b"w")
        os.chmod(d.path / "sub" / "w.bin", 0o600)
        d.manifest = {"ok": True}
    assert _mode(tmp_path / "d" / "sub" / "w.bin") == 0o644
    assert _mode(tmp_path / "d" / _fs.MANIFEST) == 0o644
