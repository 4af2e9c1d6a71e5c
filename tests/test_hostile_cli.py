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
    """Every test starts without ``MMOTS_TRUST_PICKLE`` and gets the environment back as it was."""
    monkeypatch.delenv(TRUST_PICKLE_ENV, raising=False)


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
    """Their stage 1 may resume a format-1 checkpoint a killed run left; the stages (and their worker
    processes) read the choice from the environment."""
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


def test_the_checkpoint_refusal_names_the_flag_and_the_environment_trusts_too(tmp_path, monkeypatch):
    """A format-1 checkpoint: refused naming ``--trust-pickle``; ``MMOTS_TRUST_PICKLE=1`` (what the flag of
    reproduce sets for its stages) unpickles it, as ``trust_pickle=True`` does."""
    from test_hostile_pickle import TINY, make_env, payload_bytes, rehash

    from mmots.envs import pursuit_evasion_v0
    from mmots.marl import CheckpointError, MultiAgentSAC, load_checkpoint, save_checkpoint

    marker = tmp_path / "ran"
    team = MultiAgentSAC(pursuit_evasion_v0.parallel_env(**ARENA), sac_kwargs=TINY, seed=4)
    team.learn(episodes=1)
    ck = save_checkpoint(team, tmp_path / "ck")
    (ck / "rng.json").unlink()
    (ck / "rng.pkl").write_bytes(payload_bytes(marker))
    rehash(ck, format=1)
    with pytest.raises(CheckpointError, match="--trust-pickle on train-sac --resume, reproduce or sweep"):
        load_checkpoint(ck, make_env(), sac_kwargs=TINY)
    assert not marker.exists()
    monkeypatch.setenv(TRUST_PICKLE_ENV, "1")
    with pytest.raises(Exception):  # noqa: B017 - the payload ran; restoring its return value then fails
        load_checkpoint(ck, make_env(), sac_kwargs=TINY)
    assert marker.exists()
