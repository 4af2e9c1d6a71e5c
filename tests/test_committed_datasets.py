"""A committed dataset holds its manifest and card but not its Arrow table: the loaders and ``mmots
dataset-info`` name the one ``mmots collect`` command that rebuilds it to the same content hash."""

from __future__ import annotations

import json
import shlex
import shutil
from pathlib import Path

import pytest

from mmots.cli import main as cli_main
from mmots.data import load_dataset, read_manifest
from mmots.data.collect import CollectConfig, collect_to_disk
from mmots.data.integrity import IntegrityError
from mmots.data.io import rebuild_command, rebuild_out, table_files_present

ROOT = Path(__file__).resolve().parents[1]


def _sac_run(run: Path) -> None:
    """A stage-1 run directory holding real (untrained) SAC models in best/."""
    from mmots.envs import pursuit_evasion_v0
    from mmots.marl.callbacks import save_models
    from mmots.marl.manager import MultiAgentSAC

    arena = {"mode": "train", "n_pursuers": 2, "n_evaders": 2, "evader": "static", "max_steps": 30}
    env = pursuit_evasion_v0.parallel_env(**arena)
    kw = {"learning_starts": 10, "buffer_size": 100, "policy_kwargs": {"net_arch": [8]}}
    save_models(MultiAgentSAC(env, sac_kwargs=kw, seed=1), run / "best", {"episode": 0, "total_reward": 1.0})
    (run / "config.json").write_text(json.dumps({"arena": arena}))


@pytest.fixture(scope="module")
def committed(tmp_path_factory):
    """A results/ folder as committed: the SAC run under models/, the dataset under datasets/ without its
    table, and the run directory the dataset was collected from gone."""
    root = tmp_path_factory.mktemp("clone")
    stage_run = root / "stages" / "sac-0123" / "run"
    _sac_run(stage_run)
    cfg = CollectConfig(
        policies=str(stage_run), episodes=3, mode="game", seed=4, arena={"max_steps": 25, "n_pursuers": 2}
    )
    collect_to_disk(cfg, root / "made", progress=False)
    shutil.copytree(stage_run, root / "results" / "models" / "sac-experts-seed4")
    shutil.rmtree(root / "stages")
    ds = root / "results" / "datasets" / "seed4"
    ds.parent.mkdir(parents=True)
    shutil.move(root / "made", ds)
    for arrow in ds.glob("*.arrow"):
        arrow.unlink()
    return root, ds


def test_the_rebuild_command_names_the_committed_models_folder_with_the_same_files(committed, monkeypatch):
    root, ds = committed
    monkeypatch.chdir(root)
    cmd = rebuild_command("results/datasets/seed4")
    assert cmd.startswith(
        "mmots collect --policies results/models/sac-experts-seed4 --out runs/datasets/seed4"
    )
    assert "--mode game --seed 4 --tiers expert" in cmd and "max_steps=25" in cmd
    assert rebuild_out("results/datasets/team-seed0/n2") == "runs/datasets/team-seed0/n2"


def test_loading_a_committed_dataset_names_the_command_that_rebuilds_it(committed, monkeypatch):
    root, ds = committed
    monkeypatch.chdir(root)
    assert not table_files_present(ds, read_manifest(ds))
    with pytest.raises(
        IntegrityError, match=r"is missing; its table is not committed: rebuild it .*`mmots collect"
    ):
        load_dataset("results/datasets/seed4")


def test_the_named_command_rebuilds_the_same_content_hash(committed, monkeypatch, capsys):
    root, ds = committed
    monkeypatch.chdir(root)
    assert cli_main(["dataset-info", "results/datasets/seed4"]) == 0
    out = capsys.readouterr().out
    assert "table: not in this folder" in out
    cmd = out.strip().splitlines()[-1].strip()
    assert cmd == rebuild_command("results/datasets/seed4")
    argv = shlex.split(cmd)
    assert argv[0] == "mmots"
    assert cli_main([*argv[1:], "--no-progress"]) == 0
    rebuilt = read_manifest(root / "runs" / "datasets" / "seed4")
    assert rebuilt["content_sha256"] == read_manifest(ds)["content_sha256"]
    load_dataset(root / "runs" / "datasets" / "seed4")  # complete and verified
    assert not any(ds.glob("*.arrow"))  # the committed folder is left as it was


def test_missing_stage1_policies_are_named_instead_of_a_command(tmp_path):
    run = tmp_path / "run"
    _sac_run(run)
    cfg = CollectConfig(policies=str(run), episodes=1, mode="game", arena={"max_steps": 5})
    collect_to_disk(cfg, tmp_path / "ds", progress=False)
    shutil.rmtree(run)
    with pytest.raises(ValueError, match="stage-1 policies .* are not there"):
        rebuild_command(tmp_path / "ds")


@pytest.mark.parametrize("name", sorted(p.name for p in (ROOT / "results" / "datasets").glob("seed*")))
def test_every_committed_stage1_dataset_has_a_rebuild_command_on_committed_models(name, monkeypatch):
    monkeypatch.chdir(ROOT)
    cmd = rebuild_command(f"results/datasets/{name}")
    seed = name.removeprefix("seed")
    assert f"--policies results/models/sac-experts-seed{seed} " in cmd and f"--seed {seed} " in cmd
