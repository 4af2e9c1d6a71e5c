"""Stage 1 checkpoints: atomic whole-team units, bit-identical resume in a new process, broken-checkpoint fallback."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3 import SAC

from mmots.envs import pursuit_evasion_v0
from mmots.marl import (
    CheckpointError,
    MultiAgentSAC,
    TrainSACConfig,
    latest_checkpoint,
    load_checkpoint,
    save_checkpoint,
    train_sac,
    verify_checkpoint,
)
from mmots.marl.checkpoint import list_checkpoints

TINY = {
    "learning_starts": 20,
    "batch_size": 16,
    "buffer_size": 2000,
    "train_freq": (3, "step"),  # chunks straddle episode boundaries: their counters must be checkpointed
    "gradient_steps": 2,
    "policy_kwargs": {"net_arch": [16, 16]},
}
ARENA = {"mode": "train", "n_pursuers": 2, "n_evaders": 2, "max_steps": 40}
ROOT = Path(__file__).resolve().parents[1]


def tiny_config(**changes) -> TrainSACConfig:
    base = TrainSACConfig(arena=ARENA, sac=TINY, seed=5, episodes=4, checkpoint_every=1, progress_bar=False)
    return base.replace(**changes)


def make_env():
    return pursuit_evasion_v0.parallel_env(**ARENA)


def _state(zip_path: Path) -> dict:
    m = SAC.load(zip_path, device="cpu")
    out = {f"policy.{k}": v for k, v in m.policy.state_dict().items()}
    for opt in ("actor", "critic"):
        for i, st in getattr(m, opt).optimizer.state_dict()["state"].items():
            out.update({f"{opt}.opt.{i}.{k}": torch.as_tensor(v) for k, v in st.items()})
    out["log_ent_coef"] = m.log_ent_coef.detach()
    return out


def _run_in_new_process(code: str) -> None:
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    subprocess.run([sys.executable, "-c", textwrap.dedent(code)], check=True, cwd=ROOT, env=env, timeout=600)


def test_split_run_resumed_in_the_same_process_equals_a_straight_run(tmp_path):
    straight = MultiAgentSAC(make_env(), sac_kwargs=TINY, seed=9)
    straight.learn(episodes=4)
    first = MultiAgentSAC(make_env(), sac_kwargs=TINY, seed=9)
    first.learn(episodes=2)
    path = save_checkpoint(first, tmp_path / "ck")
    del first
    torch.manual_seed(0)  # whatever happened in between must not matter
    np.random.seed(0)
    resumed, _ = load_checkpoint(path, make_env(), sac_kwargs=TINY)
    resumed.learn(episodes=4)
    assert resumed.num_timesteps == straight.num_timesteps
    for a, m in straight.models.items():
        sd, rd = m.policy.state_dict(), resumed.models[a].policy.state_dict()
        assert all(torch.equal(sd[k], rd[k]) for k in sd), a
        assert torch.equal(m.log_ent_coef, resumed.models[a].log_ent_coef)


@pytest.mark.slow  # three Python processes, each training a run
def test_split_run_resumed_in_a_new_process_equals_a_straight_run(tmp_path):
    straight = train_sac(tiny_config(), tmp_path / "straight")
    split = tmp_path / "split"
    common = f"""
        from mmots._util import set_torch_threads; set_torch_threads(1)
        from mmots.marl import TrainSACConfig, train_sac
        cfg = TrainSACConfig(arena={ARENA!r}, sac={TINY!r}, seed=5, checkpoint_every=1, progress_bar=False,
                             episodes=EPISODES)
        train_sac(cfg, {str(split)!r}, resume=RESUME)
    """
    _run_in_new_process(common.replace("EPISODES", "2").replace("RESUME", "False"))
    assert [p.name for p in list_checkpoints(split / "checkpoints")] == ["ep000001", "ep000002"]
    _run_in_new_process(common.replace("EPISODES", "4").replace("RESUME", "True"))
    resumed = json.loads((split / "manifest.json").read_text())
    assert resumed["resumed_from"] == "ep000002"
    assert resumed["num_timesteps"] == straight["num_timesteps"]
    for a in ("pursuer_0", "pursuer_1"):
        s, r = _state(tmp_path / "straight" / "final" / f"{a}.zip"), _state(split / "final" / f"{a}.zip")
        assert s.keys() == r.keys()
        for k in s:
            assert torch.equal(s[k], r[k]), (a, k)
    # the episode log of the split run is the straight run's, row for row
    assert (split / "episodes.csv").read_text().splitlines() == _drop_wall(
        tmp_path / "straight" / "episodes.csv", split / "episodes.csv"
    )


def _drop_wall(a: Path, b: Path) -> list[str]:
    """The rows of ``a`` with the wall-clock column taken from ``b`` (wall time differs between runs)."""
    ra, rb = a.read_text().splitlines(), b.read_text().splitlines()
    col = ra[0].split(",").index("wall_s")
    out = [ra[0]]
    for x, y in zip(ra[1:], rb[1:]):
        xs, ys = x.split(","), y.split(",")
        xs[col] = ys[col]
        out.append(",".join(xs))
    return out


def test_checkpoint_holds_replay_buffers_counters_and_rng_and_restores_them(tmp_path):
    team = MultiAgentSAC(make_env(), sac_kwargs=TINY, seed=1)
    team.learn(episodes=2)
    path = save_checkpoint(team, tmp_path / "ck")
    manifest = verify_checkpoint(path)
    assert set(manifest["files"]) == {
        "pursuer_0.zip",
        "pursuer_0.replay.npz",
        "pursuer_1.zip",
        "pursuer_1.replay.npz",
        "pursuer_0.sb3.json",
        "pursuer_1.sb3.json",
        "rng.json",
        "manager.json",
    }
    torch_state, np_state = torch.get_rng_state(), np.random.get_state()
    torch.manual_seed(123)
    np.random.seed(123)  # disturb the global generators: load must restore the saved ones
    loaded, _ = load_checkpoint(path, make_env(), sac_kwargs=TINY)
    assert torch.equal(torch.get_rng_state(), torch_state)
    assert np.random.get_state()[1].tolist() == np_state[1].tolist()
    assert (loaded.num_episodes, loaded.num_timesteps) == (team.num_episodes, team.num_timesteps)
    for a, m in team.models.items():
        lb, b = loaded.models[a].replay_buffer, m.replay_buffer
        assert lb.pos == b.pos
        np.testing.assert_array_equal(lb.observations[: b.pos], b.observations[: b.pos])
        np.testing.assert_array_equal(lb.rewards[: b.pos], b.rewards[: b.pos])
        assert loaded.models[a].num_timesteps == m.num_timesteps
        assert (
            loaded.models[a].action_space.np_random.bit_generator.state
            == m.action_space.np_random.bit_generator.state
        )


def test_no_temporary_directories_are_left_and_old_checkpoints_are_pruned(tmp_path):
    team = MultiAgentSAC(make_env(), sac_kwargs=TINY, seed=2)
    for n in (1, 2, 3):
        team.learn(episodes=n)
        save_checkpoint(team, tmp_path / "ck", keep=2)
    assert sorted(os.listdir(tmp_path / "ck")) == ["ep000002", "ep000003"]


def _two_checkpoints(tmp_path: Path) -> tuple[Path, Path]:
    team = MultiAgentSAC(make_env(), sac_kwargs=TINY, seed=3)
    team.learn(episodes=1)
    old = save_checkpoint(team, tmp_path / "ck", keep=5)
    team.learn(episodes=2)
    new = save_checkpoint(team, tmp_path / "ck", keep=5)
    return old, new


def test_corrupt_checkpoint_gives_a_clear_error_and_the_previous_one_is_used(tmp_path):
    old, new = _two_checkpoints(tmp_path)
    zp = new / "pursuer_1.zip"
    zp.write_bytes(zp.read_bytes()[:-100])  # a torn write
    with pytest.raises(CheckpointError, match=r"pursuer_1\.zip is corrupt"):
        verify_checkpoint(new)
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(new, make_env(), sac_kwargs=TINY)
    with pytest.warns(UserWarning, match="falling back"):
        assert latest_checkpoint(tmp_path / "ck") == old


def test_missing_checkpoint_files_give_a_clear_error_and_the_previous_one_is_used(tmp_path):
    old, new = _two_checkpoints(tmp_path)
    (new / "manifest.json").unlink()  # killed before the manifest was written
    with pytest.raises(CheckpointError, match="incomplete"):
        verify_checkpoint(new)
    with pytest.warns(UserWarning, match="falling back"):
        assert latest_checkpoint(tmp_path / "ck") == old
    (old / "pursuer_0.replay.npz").unlink()
    with pytest.raises(CheckpointError, match=r"pursuer_0\.replay\.npz is missing"):
        verify_checkpoint(old)
    with pytest.warns(UserWarning), pytest.raises(CheckpointError, match="no complete checkpoint"):
        latest_checkpoint(tmp_path / "ck")
    with pytest.raises(CheckpointError, match="none found"):
        latest_checkpoint(tmp_path / "empty")


def test_resume_falls_back_past_a_corrupt_newest_checkpoint(tmp_path):
    out = tmp_path / "run"
    train_sac(tiny_config(episodes=2), out)
    newest = out / "checkpoints" / "ep000002"
    (newest / "rng.json").write_bytes(b"garbage")
    with pytest.warns(UserWarning, match="falling back"):
        manifest = train_sac(tiny_config(episodes=3), out, resume=True)
    assert manifest["resumed_from"] == "ep000001"
    assert manifest["episodes"] == 3
    assert len((out / "episodes.csv").read_text().splitlines()) == 1 + 3


def test_a_fresh_run_refuses_a_directory_that_holds_a_run(tmp_path):
    train_sac(tiny_config(episodes=1), tmp_path / "run")
    with pytest.raises(ValueError, match="--resume"):
        train_sac(tiny_config(episodes=1), tmp_path / "run")


def test_train_sac_writes_the_documented_layout(tmp_path):
    out = tmp_path / "run"
    manifest = train_sac(tiny_config(episodes=2), out)
    for rel in (
        "manifest.json",
        "config.json",
        "episodes.csv",
        "best/pursuer_0.zip",
        "best/pursuer_1.zip",
        "best/normalization.json",
        "best/manifest.json",
        "final/pursuer_0.zip",
        "tensorboard/team",
        "tensorboard/pursuer_0",
        "checkpoints/ep000002/manifest.json",
    ):
        assert (out / rel).exists(), rel
    assert manifest["status"] == "complete" and manifest["episodes"] == 2
    assert any((out / "tensorboard" / "pursuer_0").glob("events.out.tfevents.*"))
    assert TrainSACConfig.from_dict(json.loads((out / "config.json").read_text())) == tiny_config(episodes=2)
