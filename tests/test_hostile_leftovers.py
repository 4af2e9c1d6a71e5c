"""What killed runs leave behind is cleaned by the next writer; a run is resumed only as what it was."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from mmots._fs import remove_dead_temporaries, temp_sibling
from mmots.envs import pursuit_evasion_v0
from mmots.marl import MultiAgentSAC, TrainSACConfig, save_checkpoint, train_sac

TINY = {"learning_starts": 20, "batch_size": 16, "buffer_size": 2000, "policy_kwargs": {"net_arch": [8]}}
ARENA = {"mode": "train", "n_pursuers": 2, "n_evaders": 2, "max_steps": 20}


def dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def planted_temporaries(directory: Path) -> dict[str, Path]:
    directory.mkdir(parents=True, exist_ok=True)
    dead = dead_pid()
    names = {
        "dead_dir": directory / f".ep000003.tmp-{dead}-0123abcd",
        "dead_file": directory / f".config.json.tmp-{dead}-89abcdef.json",
        "live": directory / f".ep000004.tmp-{os.getppid()}-0123abcd",
        "user": directory / ".ep000003.tmp-notes",  # not a temporary name: the user's
    }
    for key, p in names.items():
        if key.endswith("file") or key == "user":
            p.write_text("x")
        else:
            p.mkdir()
    return names


def test_only_dead_writers_temporaries_are_removed(tmp_path):
    t = planted_temporaries(tmp_path)
    assert temp_sibling(tmp_path / "ep000003").name.startswith(".ep000003.tmp-")
    removed = remove_dead_temporaries(tmp_path)
    assert sorted(removed) == sorted([t["dead_dir"], t["dead_file"]])
    assert t["live"].exists() and t["user"].exists()


def test_a_checkpoint_writer_removes_what_a_killed_one_left(tmp_path):
    t = planted_temporaries(tmp_path / "ck")
    team = MultiAgentSAC(pursuit_evasion_v0.parallel_env(**ARENA), sac_kwargs=TINY, seed=0)
    team.learn(episodes=1)
    save_checkpoint(team, tmp_path / "ck")
    assert not t["dead_dir"].exists() and t["live"].exists() and t["user"].exists()


def test_a_shared_run_is_not_resumed_as_an_independent_one(tmp_path):
    cfg = TrainSACConfig(arena=ARENA, sac=TINY, seed=1, episodes=2, checkpoint_every=1, progress_bar=False)
    train_sac(cfg.replace(sharing="shared"), tmp_path / "run")
    with pytest.raises(ValueError, match="sharing: .*--sharing shared"):
        train_sac(cfg.replace(episodes=3), tmp_path / "run", resume=True)


def test_a_resumed_run_shows_each_tensorboard_step_once(tmp_path):
    import shutil

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out = tmp_path / "run"
    cfg = TrainSACConfig(
        arena=ARENA, sac=TINY, seed=1, episodes=3, checkpoint_every=1, progress_bar=False, log_interval=1
    )
    train_sac(cfg, out)
    shutil.rmtree(
        out / "checkpoints" / "ep000003"
    )  # killed after episode 3 was logged, before its checkpoint
    (out / "manifest.json").unlink()
    train_sac(cfg, out, resume=True)
    for name in ("team", "pursuer_0"):
        acc = EventAccumulator(str(out / "tensorboard" / name))
        acc.Reload()
        for tag in acc.Tags()["scalars"]:
            steps = [e.step for e in acc.Scalars(tag)]
            assert steps == sorted(set(steps)), (name, tag, steps)  # without the purge: [30, 60, 65, 65]
        assert len(acc.Scalars("team/total_reward" if name == "team" else "rollout/ep_len_mean")) == 3
