"""Ctrl-C at any moment: one line, exit 130, what finished is kept, never swallowed (a pool's workers ignore
it and are ended by the parent at once)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mmots.cli import INTERRUPTED_EXIT, INTERRUPTED_LINE, main

ROOT = Path(__file__).resolve().parents[1]


def test_ctrl_c_in_any_command_is_one_line_and_exit_130(monkeypatch, capsys, keep_sigint):
    import mmots.cli.dt

    def pressed(command, argv):
        raise KeyboardInterrupt

    monkeypatch.setattr(mmots.cli.dt, "main", pressed)
    assert main(["train-dt", "--dataset", "d", "--out", "m"]) == INTERRUPTED_EXIT == 130
    err = capsys.readouterr().err
    assert err == f"mmots train-dt: {INTERRUPTED_LINE}\n"
    assert INTERRUPTED_LINE == "interrupted; run the same command again to resume"


def _worker_sigint() -> tuple[bool, bool]:
    """In a pool worker: (SIGINT ignored, SIGINT still blocked)."""
    return signal.getsignal(signal.SIGINT) == signal.SIG_IGN, signal.SIGINT in signal.pthread_sigmask(
        signal.SIG_BLOCK, set()
    )


def test_ctrl_c_pressed_while_workers_spawn_waits_for_the_parent_and_never_reaches_a_starting_worker(
    keep_sigint,
):
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    from mmots._util import one_thread_per_worker, sigint_held

    signal.signal(signal.SIGINT, signal.default_int_handler)
    # a child started while it is held inherits the block through exec: a Ctrl-C reaching it while it still
    # imports (before any handler of its own) only waits, here to be seen pending
    code = (
        "import os, signal; os.kill(os.getpid(), signal.SIGINT); print(signal.SIGINT in signal.sigpending())"
    )
    with sigint_held():
        child = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert child.returncode == 0 and child.stdout.strip() == "True", child.stderr
    # a pool's workers, once started, ignore it and no longer hold it
    with ProcessPoolExecutor(2, mp_context=get_context("spawn"), initializer=one_thread_per_worker) as ex:
        with sigint_held():
            futures = [ex.submit(_worker_sigint) for _ in range(2)]
        assert [f.result(timeout=120) for f in futures] == [(True, False)] * 2
    # this process gets the press it held back as soon as the block ends: nothing swallowed
    with pytest.raises(KeyboardInterrupt):
        with sigint_held():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
        time.sleep(1.0)  # not reached: the pending signal is delivered when the block ends
    # a press that another thread (one that does not block it) receives is recorded, not raised, inside the
    # block (a worker's start is never broken off half-way), and raised when the block ends
    import threading

    go = threading.Event()
    other = threading.Thread(target=go.wait)
    other.start()
    inside = []
    with pytest.raises(KeyboardInterrupt):
        with sigint_held():
            assert other.ident is not None
            signal.pthread_kill(other.ident, signal.SIGINT)
            time.sleep(0.2)  # the handler runs in this thread meanwhile: it only records
            inside.append("reached")
            go.set()
            other.join()
    assert inside == ["reached"]


def _default_sigint():
    """In the child: Ctrl-C's default disposition (an ignored SIGINT is inherited, and Python then installs no
    KeyboardInterrupt handler), as a terminal's foreground command has it."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.slow  # an end-to-end run of evaluate in worker processes
def test_ctrl_c_during_a_parallel_evaluate_exits_130_in_one_line_and_keeps_finished_cells(tmp_path):
    out = tmp_path / "E"
    # 9 cells: after the first one finishes, enough are left that Ctrl-C lands mid-run on a fast machine too
    argv = [sys.executable, "-m", "mmots", "evaluate", "--policy", "scripted", "--capture-distance", "6", "7", "8",
            "--pursuers", "2", "3", "4", "--episodes", "4", "--max-steps", "1000", "--workers", "2", "--quiet",
            "--out", str(out)]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(ROOT), "HF_HUB_OFFLINE": "1"}
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=_default_sigint)  # fmt: skip
    t0 = time.monotonic()
    while not list((out / "cells").glob("cell_*.json")) and proc.poll() is None:
        assert time.monotonic() - t0 < 240, "no cell finished"
        time.sleep(0.02)
    if proc.poll() is not None:
        pytest.skip("the evaluation finished before Ctrl-C could be pressed")
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal does: to the parent and its workers
    t1 = time.monotonic()
    _, err = proc.communicate(timeout=60)
    assert time.monotonic() - t1 < 30, "the running cells were waited for"
    assert proc.returncode == 130, err
    assert err.strip() == f"mmots evaluate: {INTERRUPTED_LINE}", err
    kept = sorted(p.name for p in (out / "cells").glob("cell_*.json"))
    assert kept and not (out / "cells.json").exists()
    r = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert set(kept) <= {p.name for p in (out / "cells").glob("cell_*.json")}


def _interrupt(argv: list[str], when, timeout_s: float = 300.0) -> subprocess.CompletedProcess:
    """Start ``mmots ARGV`` in its own process group and press Ctrl-C (SIGINT to the whole group, as a terminal
    does) as soon as ``when()`` holds; fails when the signal is swallowed (still running 120 s later)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "HF_HUB_OFFLINE": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "mmots", *argv], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=_default_sigint)  # fmt: skip
    deadline = time.monotonic() + timeout_s
    while not when() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail("Ctrl-C was swallowed: still running 120 s later")
    return subprocess.CompletedProcess(argv, proc.returncode, out, err)


@pytest.mark.slow  # four reproduce runs interrupted, then one finished
def test_ctrl_c_during_reproduce_at_any_moment_is_one_line_and_the_same_command_finishes_the_run(tmp_path):
    out = tmp_path / "R"
    stages = out / "stages"
    argv = ["reproduce", "--profile", "smoke", "--policies", "scripted", "--seeds", "0", "1", "2", "3",
            "--episodes", "3", "--eval-max-steps", "300", "--workers", "2", "--quiet", "--out", str(out)]  # fmt: skip
    t0 = [0.0]
    moments = {
        "at start-up": lambda: time.monotonic() - t0[0] > 0.5,
        "as the first stage starts": lambda: any(stages.glob("*.partial")),
        "mid-stage": lambda: (
            any(stages.glob("*.partial/cells/cell_*.json")) or any(stages.glob("*/stage.json"))
        ),
        "after a stage finished": lambda: any(stages.glob("*/stage.json")),
    }
    for moment, when in moments.items():
        t0[0] = time.monotonic()
        r = _interrupt(argv, when)
        if r.returncode == 0:  # the run finished before the moment came: nothing left to interrupt
            continue
        lines = [ln for ln in r.stderr.splitlines() if ln.strip() and "warning" not in ln.lower()]
        assert r.returncode == INTERRUPTED_EXIT, (moment, r.stderr[-300:])
        assert len(lines) == 1 and INTERRUPTED_LINE in lines[0], (moment, r.stderr[-300:])
    env = {**os.environ, "PYTHONPATH": str(ROOT), "HF_HUB_OFFLINE": "1"}
    r = subprocess.run(
        [sys.executable, "-m", "mmots", *argv], env=env, capture_output=True, text=True, timeout=600
    )
    assert r.returncode == 0, r.stderr[-300:]
    assert (out / "table2.csv").is_file()
