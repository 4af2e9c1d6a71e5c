"""Careless and hostile use of the commands: ``--trust-pickle`` is the one way (with ``MMOTS_TRUST_PICKLE=1``)
to unpickle from the command line, and a killed ``evaluate --out`` keeps the cells it finished."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import pytest

from mmots import cli
from mmots._util import TRUST_PICKLE_ENV

ARENA = {"mode": "train", "n_pursuers": 2, "n_evaders": 2, "max_steps": 30}
TINY_GRID = ["--capture-distance", "8", "--pursuers", "2", "--episodes", "1", "--max-steps", "20", "--quiet"]


@pytest.fixture(autouse=True)
def no_trust_in_the_environment(monkeypatch):
    """Every test starts without ``MMOTS_TRUST_PICKLE`` and gets the environment back as it was, also when
    ``--trust-pickle`` set it (``delenv`` of an absent name records nothing to undo: ``setenv`` first)."""
    monkeypatch.setenv(TRUST_PICKLE_ENV, "0")
    monkeypatch.delenv(TRUST_PICKLE_ENV)


@pytest.fixture(scope="module")
def foreign_dir(tmp_path_factory) -> Path:
    """A train-sac-like directory whose ``best/`` holds plain SB3 SACs (MlpPolicy): loading them needs
    ``SAC.load``, i.e. unpickling."""
    from stable_baselines3 import SAC

    from mmots.envs import pursuit_evasion_v0
    from mmots.marl.manager import placeholder_env

    env = pursuit_evasion_v0.parallel_env(**ARENA)
    d = tmp_path_factory.mktemp("foreign")
    (d / "best").mkdir()
    for agent in ("pursuer_0", "pursuer_1"):
        sac = SAC("MlpPolicy", placeholder_env(env, agent), policy_kwargs={"net_arch": [8]}, device="cpu")
        sac.save(d / "best" / f"{agent}.zip")
    return d


def test_evaluate_refuses_a_foreign_sb3_zip_naming_the_flag(foreign_dir, capsys):
    rc = cli.main(["evaluate", "--policy", f"sac:{foreign_dir}", *TINY_GRID])
    err = capsys.readouterr().err
    assert rc == 2
    assert "--trust-pickle" in err and "pursuer_0.zip" in err
    assert len(err.strip().splitlines()) == 1


def test_evaluate_trust_pickle_flies_a_foreign_zip_and_says_so(foreign_dir, capsys, monkeypatch):
    rc = cli.main(["evaluate", "--policy", f"sac:{foreign_dir}", "--trust-pickle", *TINY_GRID])
    out = capsys.readouterr()
    assert rc == 0, out.err
    assert "unpickled" in out.err  # the warning on stderr, once per foreign zip
    assert "success rate" in out.out
    import os

    assert os.environ.get(TRUST_PICKLE_ENV) == "1"  # what the worker processes inherit


def test_collect_refuses_a_foreign_zip_naming_the_flag_and_trusts_it_with_the_flag(
    foreign_dir, tmp_path, capsys
):
    common = ["--policies", str(foreign_dir), "--episodes", "1", "--mode", "game", "--no-progress"]
    common += ["--arena", "max_steps=10", "n_pursuers=2", "n_evaders=1"]
    rc = cli.main(["collect", "--out", str(tmp_path / "refused"), *common])
    err = capsys.readouterr().err
    assert rc == 2 and "--trust-pickle" in err
    assert not (tmp_path / "refused" / "manifest.json").exists()
    rc = cli.main(["collect", "--out", str(tmp_path / "trusted"), "--trust-pickle", *common])
    out = capsys.readouterr()
    assert rc == 0, out.err
    assert "unpickled" in out.err
    assert json.loads((tmp_path / "trusted" / "manifest.json").read_text())["episodes"] == 1


@pytest.mark.parametrize("command", ["reproduce", "sweep"])
def test_reproduce_and_sweep_pass_trust_pickle_to_every_stage(command, tmp_path, monkeypatch):
    """A stage may fly a foreign SB3 zip (a sac: policy); the stages (and their worker processes) read the
    choice from the environment."""
    import mmots.pipeline
    import mmots.pipeline.sweep

    seen: list[str | None] = []

    def fake_run(*args, **kwargs):
        import os

        seen.append(os.environ.get(TRUST_PICKLE_ENV))
        (tmp_path / "table2.md").write_text("table\n")
        (tmp_path / "sweep.md").write_text("table\n")
        return SimpleNamespace(out_dir=tmp_path)

    monkeypatch.setattr(mmots.pipeline, "reproduce", fake_run)
    monkeypatch.setattr(mmots.pipeline.sweep, "sweep", fake_run)
    argv = [command, "--profile", "smoke", "--out", str(tmp_path / "o"), "--quiet"]
    if command == "sweep":
        argv += ["--set", "dt.hidden_size=8"]
    assert cli.main(argv) == 0
    assert cli.main([*argv, "--trust-pickle"]) == 0
    assert seen == [None, "1"]


def _trust_seen_by_the_worker():
    import os

    return os.environ.get(TRUST_PICKLE_ENV)


def test_a_ray_task_gets_trust_pickle_from_the_driver_not_from_its_own_environment(monkeypatch, ray_local):
    """A Ray worker (on this node or another) does not inherit what the driver set after ``ray.init``: the
    choice travels with the task, and holds only while it runs."""
    from mmots.pipeline.backends import RayBackend, StageTask, worker_env

    monkeypatch.delenv("MMOTS_DEVICE", raising=False)  # an earlier in-process command may have set it
    backend = RayBackend()
    task = StageTask(0, "trust probe", _trust_seen_by_the_worker)
    assert worker_env() == {} and [r for _, r in backend.run([task], 1)] == [None]
    monkeypatch.setenv(TRUST_PICKLE_ENV, "1")  # what --trust-pickle does, after Ray's workers started
    assert worker_env() == {TRUST_PICKLE_ENV: "1"}
    assert [r for _, r in backend.run([task], 1)] == ["1"]
    monkeypatch.delenv(TRUST_PICKLE_ENV)
    assert [r for _, r in backend.run([task] * 2, 1)] == [None, None]  # restored in the reused workers


def test_the_device_the_driver_resolved_travels_with_a_ray_task(monkeypatch):
    """``--device`` is resolved once, on the driver, into ``$MMOTS_DEVICE``; a node with a GPU must not
    resolve ``auto`` on its own."""
    from mmots.pipeline.backends import worker_env

    monkeypatch.delenv(TRUST_PICKLE_ENV, raising=False)
    monkeypatch.delenv("MMOTS_DEVICE", raising=False)
    assert worker_env() == {}
    monkeypatch.setenv("MMOTS_DEVICE", "cpu")
    assert worker_env() == {"MMOTS_DEVICE": "cpu"}
    monkeypatch.setenv(TRUST_PICKLE_ENV, "1")
    assert worker_env() == {TRUST_PICKLE_ENV: "1", "MMOTS_DEVICE": "cpu"}


def test_the_ray_task_body_sets_the_drivers_choice_only_while_the_job_runs(monkeypatch):
    """The same without Ray installed: ``_ray_task`` with a stand-in ``ray`` module."""
    import os
    import sys

    from mmots.pipeline import backends

    fake = SimpleNamespace(get_runtime_context=lambda: SimpleNamespace(get_node_id=lambda: "n0"))
    monkeypatch.setitem(sys.modules, "ray", fake)
    monkeypatch.setenv(backends.NODE_ENV, "x")
    assert backends._ray_task(_trust_seen_by_the_worker, {TRUST_PICKLE_ENV: "1"}) == "1"
    assert TRUST_PICKLE_ENV not in os.environ
    assert backends._ray_task(_trust_seen_by_the_worker, {}) is None


# ------------------------------------------------------------------------------------------------ evaluate --out
GRID4 = ["--capture-distance", "6", "8", "--pursuers", "2", "3", "--episodes", "2", "--max-steps", "15"]


def _cells_without_seconds(out: Path) -> list[dict[str, str]]:
    import csv

    with open(out / "cells.csv") as f:
        return [{k: v for k, v in row.items() if k != "seconds"} for row in csv.DictReader(f)]


@pytest.mark.slow  # end-to-end: a whole command or pipeline run
def test_a_killed_evaluate_keeps_its_finished_cells_and_a_rerun_runs_only_the_others(
    tmp_path, monkeypatch, keep_sigint
):
    import mmots.eval.grid as grid_module

    real = grid_module.evaluate_cell
    calls: list[tuple[float, int]] = []

    def dies_on_the_third_cell(policy, protocol, cd, n, **kwargs):
        if len(calls) == 2:
            raise KeyboardInterrupt("killed")  # what a kill mid-grid leaves: two cells saved, no cells.json
        calls.append((cd, n))
        return real(policy, protocol, cd, n, **kwargs)

    out = tmp_path / "ev"
    argv = ["evaluate", "--policy", "scripted", *GRID4, "--quiet", "--out", str(out)]
    monkeypatch.setattr(grid_module, "evaluate_cell", dies_on_the_third_cell)
    assert cli.main(argv) == cli.INTERRUPTED_EXIT  # Ctrl-C: one line, exit 130
    assert sorted(p.name for p in (out / "cells").iterdir()) == ["cell_6m_2p.json", "cell_6m_3p.json"]
    assert not (out / "cells.json").exists()

    calls.clear()
    monkeypatch.setattr(grid_module, "evaluate_cell", lambda *a, **k: calls.append(a[2:4]) or real(*a, **k))
    assert cli.main(argv) == 0  # the interrupted output is resumed without --overwrite
    assert calls == [(8.0, 2), (8.0, 3)]  # only the cells that had not finished
    fresh = tmp_path / "fresh"
    assert cli.main([*argv[:-1], str(fresh)]) == 0
    assert _cells_without_seconds(out) == _cells_without_seconds(fresh)  # the same table as one whole run

    def outcomes(d: Path) -> list[dict]:
        return [json.loads(line) for line in (d / "outcomes.jsonl").read_text().splitlines()]

    assert outcomes(out) == outcomes(fresh)  # (a resumed cell's dicts come back with their keys sorted)

    calls.clear()  # finished: a rerun is refused (nothing is overwritten silently) ...
    assert cli.main(argv) == 2 and calls == []
    assert cli.main([*argv, "--overwrite"]) == 0 and len(calls) == 4  # ... --overwrite runs it all again


def test_saved_cells_are_reused_only_for_the_same_arguments(tmp_path, monkeypatch, keep_sigint):
    import mmots.eval.grid as grid_module

    out = tmp_path / "ev"
    argv = ["evaluate", "--policy", "scripted", *GRID4, "--quiet", "--out", str(out)]
    real = grid_module.evaluate_cell

    def interrupted(policy, protocol, cd, n, **kwargs):
        if cd == 8.0:
            raise KeyboardInterrupt("killed")
        return real(policy, protocol, cd, n, **kwargs)

    monkeypatch.setattr(grid_module, "evaluate_cell", interrupted)
    assert cli.main(argv) == cli.INTERRUPTED_EXIT  # Ctrl-C: one line, exit 130
    calls: list[tuple[float, int]] = []
    monkeypatch.setattr(grid_module, "evaluate_cell", lambda *a, **k: calls.append(a[2:4]) or real(*a, **k))
    other = [a if a != "2" or i != argv.index("--episodes") + 1 else "3" for i, a in enumerate(argv)]
    assert other != argv
    assert cli.main(other) == 0  # another protocol (3 episodes): none of the saved cells is its own
    assert len(calls) == 4
    assert {r["episodes"] for r in _cells_without_seconds(out)} == {"3"}


def test_the_content_key_follows_the_flown_files_not_the_logs(tmp_path):
    from mmots.eval.grid import policy_files_key

    d = tmp_path / "run"
    (d / "best").mkdir(parents=True)
    (d / "checkpoints").mkdir()
    (d / "best" / "pursuer_0.zip").write_bytes(b"weights")
    key = policy_files_key(f"sac:{d}")
    assert list(key) == [str(d)]
    assert policy_files_key(f"shielded:sac:{d}") == key
    (d / "checkpoints" / "ep000001").write_bytes(b"a checkpoint")  # not flown: same key
    assert policy_files_key(f"sac:{d}") == key
    (d / "best" / "pursuer_0.zip").write_bytes(b"retrained")  # another model in the same place
    assert policy_files_key(f"sac:{d}") != key
    assert policy_files_key("scripted") == {}
