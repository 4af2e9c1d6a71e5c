"""Nothing mmots did not write is touched, and no two writers mix: ownership records, ``--overwrite``, scratch
folders and locks (:mod:`mmots._fs`), tried with real concurrent processes and as the hostile-file review did."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from mmots import _fs
from mmots._util import UNSAFE_ADVICE
from mmots.cli import main

USER_TEXT = "the user's notes\n"
ROOT = Path(__file__).resolve().parents[1]


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}


def _one_error_line(capsys, *needles: str) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert not any(a in err for a in UNSAFE_ADVICE), err  # never advice to turn a safety check off
    for n in needles:
        assert n in err, err
    return err


def _holder(code: str, ready: Path) -> subprocess.Popen:
    """A second process that runs ``code`` (claiming an output), writes ``ready`` and then waits."""
    script = textwrap.dedent(code) + f"\nopen({str(ready)!r}, 'w').write('1')\nimport time\ntime.sleep(60)\n"
    proc = subprocess.Popen([sys.executable, "-c", script], env=_env())
    t0 = time.monotonic()
    while not ready.exists():
        assert proc.poll() is None, "the holder process died"
        assert time.monotonic() - t0 < 60, "the holder process never claimed its output"
        time.sleep(0.05)
    return proc


# --------------------------------------------------------------------------------------------- ownership
def test_the_ownership_record_is_written_first_and_lists_what_mmots_writes(tmp_path):
    out = tmp_path / "run"
    _fs.claim_output_dir(out, "mmots.x", ("table.csv", "models"))
    record = json.loads((out / _fs.OUTPUT_MARKER).read_text())
    assert record["kind"] == "mmots.x"
    assert {"table.csv", "models", _fs.OUTPUT_MARKER} <= set(record["entries"])
    _fs.release_locks(out)
    assert sorted(p.name for p in out.iterdir()) == [_fs.OUTPUT_MARKER]  # the lock went with its holder


def test_another_tools_run_folder_is_refused_even_with_overwrite(tmp_path, capsys):
    p = tmp_path / "P"  # another tool's run: a config.json and checkpoints/, as a train-sac run has
    (p / "checkpoints").mkdir(parents=True)
    (p / "config.json").write_text(USER_TEXT)
    (p / "checkpoints" / "ep1.bin").write_text(USER_TEXT)
    before = _fs.tree_sha256(p)
    rc = main(["train-sac", "--out", str(p), "--overwrite", "--episodes", "1", "--no-progress-bar"])
    assert rc == 2
    _one_error_line(capsys, str(p), "not an mmots output directory")
    assert _fs.tree_sha256(p) == before


def test_reproduce_refuses_a_folder_with_a_stages_folder_it_cannot_prove_it_wrote(tmp_path, capsys):
    u = tmp_path / "U"
    (u / "stages").mkdir(parents=True)
    (u / "report.html").write_text(USER_TEXT)
    (u / "run.json").write_text("{}")
    before = _fs.tree_sha256(u)
    for flags in ([], ["--overwrite"]):
        assert main(["reproduce", "--profile", "smoke", "--out", str(u), "--quiet", *flags]) == 2
        _one_error_line(capsys, str(u), "not an mmots output directory")
    assert _fs.tree_sha256(u) == before


def _fake_replaced_dir(path: Path, kind: str, names: tuple[str, ...]) -> None:
    path.mkdir(parents=True)
    for n in names:
        (path / n).write_text("mmots wrote this")
    entries = sorted({*names, _fs.OUTPUT_MARKER})
    (path / _fs.OUTPUT_MARKER).write_text(json.dumps({"kind": kind, "entries": entries}))


def test_train_dt_needs_overwrite_and_never_replaces_a_model_holding_a_users_file(tmp_path, capsys):
    m = tmp_path / "M"
    _fake_replaced_dir(m, "mmots-maidt", ("manifest.json", "model.safetensors"))
    argv = ["train-dt", "--dataset", str(tmp_path / "no-such-dataset"), "--out", str(m), "--quiet"]
    assert main(argv) == 2  # the output is checked before the dataset is even read
    _one_error_line(capsys, str(m), "already holds a model; pass --overwrite")
    (m / "notes.txt").write_text(USER_TEXT)
    assert main([*argv, "--overwrite"]) == 2
    _one_error_line(capsys, str(m), "did not write (notes.txt)")
    assert (m / "notes.txt").read_text() == USER_TEXT


@pytest.mark.parametrize("command", ["train-dt", "train-bc"])
def test_an_out_path_under_a_file_is_one_line_not_a_traceback(command, tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text(USER_TEXT)
    assert main([command, "--dataset", str(tmp_path), "--out", str(f / "x"), "--quiet"]) == 2
    _one_error_line(capsys, "lies under", str(f))


def test_collect_overwrite_refuses_a_dataset_holding_a_users_file(tmp_path, capsys):
    from mmots.data.io import OWNER_KIND

    ds = tmp_path / "DS"
    _fake_replaced_dir(ds, OWNER_KIND, ("manifest.json", "data-00000-of-00001.arrow"))
    (ds / "notes.txt").write_text(USER_TEXT)
    rc = main(["collect", "--policies", "scripted", "--out", str(ds), "--overwrite", "--episodes", "1"])
    assert rc == 2
    _one_error_line(capsys, str(ds), "notes.txt")
    assert (ds / "notes.txt").read_text() == USER_TEXT and (ds / "manifest.json").is_file()


def test_a_scratch_folder_mmots_did_not_make_is_never_removed(tmp_path):
    user = tmp_path / ".X.work"  # the name an older train-dt used: now nobody's but the user's
    user.mkdir()
    (user / "notes.txt").write_text(USER_TEXT)
    with pytest.raises(ValueError, match="mmots did not make it"):
        _fs.scratch_dir(user, "test")
    assert not _fs.remove_scratch(user) and (user / "notes.txt").read_text() == USER_TEXT
    ours = _fs.scratch_dir(tmp_path / ".X.mmots-work", "test")
    assert _fs.remove_scratch(ours) and not ours.exists()


def test_train_dt_leaves_a_users_dotwork_sibling_alone(tmp_path):
    from mmots.dt.config import DTConfig
    from mmots.dt.synthetic import synthetic_table
    from mmots.dt.train import train_dt

    user = tmp_path / ".X.work"
    user.mkdir()
    (user / "notes.txt").write_text(USER_TEXT)
    table, stats = synthetic_table(n_episodes=4, n_pursuers=2, length=(10, 12), seed=1)
    cfg = DTConfig(context_length=4, hidden_size=16, n_layer=1, n_head=1, max_ep_len=32, max_steps=4,
                   batch_size=8, eval_steps=4, logging_steps=2, warmup_steps=1, eval_windows=16)  # fmt: skip
    train_dt(table, tmp_path / "X", cfg, progress=False, **stats)
    assert (user / "notes.txt").read_text() == USER_TEXT
    assert not (tmp_path / ".X.mmots-work").exists()  # its own scratch folder is gone
    record = _fs.read_output_record(tmp_path / "X")
    assert record and record["kind"] == "mmots-maidt" and "model.safetensors" in record["entries"]


# --------------------------------------------------------------------------------------------- two writers
def test_a_second_process_claiming_an_output_folder_is_refused_in_one_line(tmp_path):
    out = tmp_path / "R"
    holder = _holder(
        f"from mmots._fs import claim_output_dir\nclaim_output_dir({str(out)!r}, 'mmots.x', ('a',))",
        tmp_path / "ready",
    )
    try:
        with pytest.raises(ValueError, match=rf"being written by another mmots process \(pid {holder.pid}\)"):
            _fs.claim_output_dir(out, "mmots.x", ("a",))
    finally:
        holder.kill()
        holder.wait()
    assert _fs.claim_output_dir(out, "mmots.x", ("a",)) == "fresh"  # a killed holder leaves no lock
    _fs.release_locks(out)


def test_a_claim_caught_mid_way_is_another_writer_not_a_foreign_folder(tmp_path):
    # the first writer holds the lock and is writing its record (a temporary of it is all the folder holds)
    out = tmp_path / "R"
    out.mkdir()
    holder = _holder(
        f"from mmots._fs import hold_lock\nhold_lock({str(out / _fs.OUTPUT_LOCK)!r}, 'out')",
        tmp_path / "ready",
    )
    try:
        (_fs.temp_sibling(out / _fs.OUTPUT_MARKER)).write_text("{")
        with pytest.raises(ValueError, match=rf"being written by another mmots process \(pid {holder.pid}\)"):
            _fs.claim_output_dir(out, "mmots.x", ("a",))
    finally:
        holder.kill()
        holder.wait()


def test_a_second_process_writing_one_dataset_or_model_dir_is_refused(tmp_path):
    out = tmp_path / "DS"
    holder = _holder(
        f"from mmots._fs import claim_replaced_dir\nclaim_replaced_dir({str(out)!r}, ('k',))",
        tmp_path / "ready",
    )
    try:
        with pytest.raises(ValueError, match="being written by another mmots process"):
            _fs.claim_replaced_dir(out, ("k",))
    finally:
        holder.kill()
        holder.wait()


def _run_together(commands: list[list[str]], cwd: Path) -> list[subprocess.CompletedProcess]:
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "mmots", *c], cwd=cwd, env=_env(), stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True,
        )
        for c in commands
    ]  # fmt: skip
    out = []
    for p, c in zip(procs, commands):
        stdout, stderr = p.communicate(timeout=300)
        out.append(subprocess.CompletedProcess(c, p.returncode, stdout, stderr))
    return out


@pytest.mark.slow  # an end-to-end run of evaluate in worker processes
def test_two_evaluates_into_one_folder_cannot_both_succeed(tmp_path):
    base = ["evaluate", "--capture-distance", "6", "--pursuers", "2", "--episodes", "2", "--max-steps", "30",
            "--quiet", "--out", str(tmp_path / "E")]  # fmt: skip
    a, b = _run_together([[*base, "--policy", "scripted"], [*base, "--policy", "hover"]], tmp_path)
    assert sorted([a.returncode, b.returncode]) == [0, 2], (a.stderr, b.stderr)
    loser = a if a.returncode else b
    assert len(loser.stderr.strip().splitlines()) == 1, loser.stderr
    assert "being written by another mmots process" in loser.stderr or "pass --overwrite" in loser.stderr
    winner = "scripted" if a.returncode == 0 else "hover"
    cells = json.loads((tmp_path / "E" / "cells.json").read_text())
    assert winner in json.dumps(cells["policy"]) and winner in (tmp_path / "E" / "table2.md").read_text()


@pytest.mark.slow
def test_two_train_sacs_into_one_fresh_folder_cannot_both_succeed(tmp_path):
    base = ["train-sac", "--out", str(tmp_path / "R"), "--episodes", "1", "--no-progress-bar",
            "--arena", "max_steps=20", "--sac", "learning_starts=10", "batch_size=8", "buffer_size=500"]  # fmt: skip
    a, b = _run_together([[*base, "--seed", "1"], [*base, "--seed", "2"]], tmp_path)
    assert sorted([a.returncode, b.returncode]) == [0, 2], (a.stderr, b.stderr)
    rows = (tmp_path / "R" / "episodes.csv").read_text().splitlines()
    assert len(rows) == 2  # a header and one episode, of one seed only


_HOLDER_AFTER_CLAIM = """
import sys, time
from mmots import _fs
from mmots.cli import main

taken = _fs.hold_lock

def hold_then_park(lock_path, what):  # the real command up to the moment its output is locked, then it waits
    taken(lock_path, what)
    open({ready!r}, "w").write("1")
    time.sleep(120)

_fs.hold_lock = hold_then_park
sys.exit(main({argv!r}))
"""


def _writing_commands(tmp: Path) -> dict[str, list[str]]:
    """Every command that writes an output, with tiny settings (none of them gets past its claim here)."""
    return {
        "demo": ["demo", "--max-steps", "5"],
        "train-sac": ["train-sac", "--episodes", "1", "--no-progress-bar", "--arena", "max_steps=5"],
        "collect": ["collect", "--policies", "scripted", "--episodes", "1", "--arena", "max_steps=5"],
        "train-dt": ["train-dt", "--dataset", str(tmp / "no-dataset"), "--quiet"],
        "train-bc": ["train-bc", "--dataset", str(tmp / "no-dataset"), "--quiet"],
        "evaluate": [
            "evaluate",
            "--policy",
            "scripted",
            *"--capture-distance 6 --pursuers 2".split(),
            *"--episodes 1 --max-steps 5 --quiet".split(),
        ],  # fmt: skip
        "reproduce": ["reproduce", "--profile", "smoke", "--quiet"],
        "sweep": ["sweep", "--profile", "smoke", "--set", "data.episodes=1,2"],
    }


@pytest.mark.parametrize(  # one command in the default run, every other in the slow run
    "command",
    [
        c if c == "train-sac" else pytest.param(c, marks=pytest.mark.slow)
        for c in _writing_commands(Path("."))
    ],
)
def test_a_second_process_of_any_writing_command_is_refused_in_one_line(command, tmp_path, capsys):
    # the first is the real command in another process, parked just after it locked its output; the second,
    # here, must be refused in one line naming the output and the first's pid, before doing any work
    out = tmp_path / "OUT"
    argv = [*_writing_commands(tmp_path)[command], "--out", str(out)]
    ready = tmp_path / "ready"
    holder = subprocess.Popen([sys.executable, "-c", _HOLDER_AFTER_CLAIM.format(ready=str(ready), argv=argv)],
                              env=_env(), cwd=tmp_path)  # fmt: skip
    try:
        t0 = time.monotonic()
        while not ready.exists():
            assert holder.poll() is None, f"the first {command} exited {holder.returncode} before its claim"
            assert time.monotonic() - t0 < 120, f"the first {command} never locked its output"
            time.sleep(0.05)
        capsys.readouterr()
        assert main(argv) == 2
        _one_error_line(capsys, f"mmots {command}: error:", str(out), "being written by another mmots process",
                        f"(pid {holder.pid})")  # fmt: skip
    finally:
        holder.kill()
        holder.wait()


def test_demo_writes_only_into_its_own_output_and_replaces_it_only_with_overwrite(tmp_path, capsys):
    user = tmp_path / "U"
    user.mkdir()
    (user / "summary.json").write_text(USER_TEXT)  # a name the demo writes, but the user's file
    argv = ["demo", "--max-steps", "5"]
    assert main([*argv, "--out", str(user)]) == 2
    _one_error_line(capsys, str(user), "not an mmots output directory")
    assert (user / "summary.json").read_text() == USER_TEXT
    out = tmp_path / "demo"
    assert main([*argv, "--out", str(out)]) == 0
    assert main([*argv, "--out", str(out)]) == 2
    _one_error_line(capsys, str(out), "pass --overwrite")
    assert main([*argv, "--out", str(out), "--overwrite", "--seed", "1"]) == 0
    assert json.loads((out / "summary.json").read_text())["seed"] == 1
    (out / "notes.txt").write_text(USER_TEXT)
    assert main([*argv, "--out", str(out), "--overwrite"]) == 2
    _one_error_line(capsys, "notes.txt")
    assert (out / "notes.txt").read_text() == USER_TEXT
