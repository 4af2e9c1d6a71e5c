"""Loading never unpickles what the project wrote: planted pickles in every file a loader reads never run.

Each payload is a real one (``os.system`` touching a marker file); the control cases show that the
loaders mmots no longer uses (``SAC.load``, ``pickle.loads``) would run it.
"""

from __future__ import annotations

import base64
import glob
import io
import json
import os
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3 import SAC

from mmots._fs import file_sha256
from mmots.envs import pursuit_evasion_v0
from mmots.marl import CheckpointError, MultiAgentSAC, load_checkpoint, save_checkpoint
from mmots.marl._sb3 import load_actor
from mmots.marl.policy import SACExpertPolicy

ROOT = Path(__file__).resolve().parents[1]
TINY = {
    "learning_starts": 20,
    "batch_size": 16,
    "buffer_size": 2000,
    "gradient_steps": 1,
    "policy_kwargs": {"net_arch": [16, 16]},
}
ARENA = {"mode": "train", "n_pursuers": 2, "n_evaders": 2, "max_steps": 30}


class Payload:
    """Unpickling this runs ``touch MARKER``."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def payload_bytes(marker: Path) -> bytes:
    return pickle.dumps(Payload(marker))


def make_env():
    return pursuit_evasion_v0.parallel_env(**ARENA)


def obs_batch(n: int = 64) -> np.ndarray:
    rng = np.random.default_rng(0)
    lidar = rng.uniform(0.0, 50.0, (n, 24))
    rest = np.stack(
        [rng.uniform(0, 700, n), rng.uniform(0, 50, n), rng.uniform(-3, 3, n), rng.uniform(-3, 3, n)], 1
    )
    return np.concatenate([lidar, rest], 1).astype(np.float32)


def rewrite_zip(path: Path, changes: dict[str, bytes]) -> None:
    """Replace (or add) entries of a zip, as an attacker with write access would."""
    with zipfile.ZipFile(path) as z:
        entries = {n: z.read(n) for n in z.namelist()}
    entries.update(changes)
    with zipfile.ZipFile(path, "w") as z:
        for n, b in entries.items():
            z.writestr(n, b)


def plant_in_data(path: Path, marker: Path, key: str = "policy_kwargs") -> None:
    """Swap the pickled ``key`` entry of an SB3 zip's ``data`` JSON for the payload."""
    with zipfile.ZipFile(path) as z:
        data = json.loads(z.read("data"))
    data[key][":serialized:"] = base64.b64encode(payload_bytes(marker)).decode()
    rewrite_zip(path, {"data": json.dumps(data).encode()})


def rehash(ck: Path, **manifest_changes) -> None:
    """Recompute a checkpoint manifest's SHA-256 (it is not a signature: anyone can)."""
    man = json.loads((ck / "manifest.json").read_text())
    files = sorted(p.name for p in ck.iterdir() if p.name != "manifest.json" and not p.name.startswith("."))
    man["files"] = {fn: file_sha256(ck / fn) for fn in files}
    man.update(manifest_changes)
    (ck / "manifest.json").write_text(json.dumps(man))


def rehash_policies(d: Path) -> None:
    """Recompute a policy set's ``sha256`` entries, as an attacker who replaced a file can."""
    man = json.loads((d / "manifest.json").read_text())
    man["sha256"] = {fn: file_sha256(d / fn) for fn in man["sha256"]}
    (d / "manifest.json").write_text(json.dumps(man))


@pytest.fixture(scope="module")
def team_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("team")
    team = MultiAgentSAC(make_env(), sac_kwargs=TINY, seed=3)
    team.learn(total_timesteps=40)
    team.save(d / "best")
    return d / "best"


def test_the_committed_experts_fly_with_the_actions_of_sb3s_loader():
    obs = torch.as_tensor(obs_batch())
    zips = sorted(glob.glob(str(ROOT / "results/models/sac-experts-seed*/best/*.zip")))
    zips += sorted(glob.glob(str(ROOT / "results/shared_sac/seed*/run/best/*.zip")))
    assert len(zips) >= 8
    for z in zips:
        want, got = SAC.load(z, device="cpu").actor, load_actor(z)
        with torch.no_grad():
            for a, b in zip(want.get_action_dist_params(obs)[:2], got.get_action_dist_params(obs)[:2]):
                assert torch.equal(a, b), z


def test_a_payload_in_a_policy_zips_data_never_runs_when_flown(team_dir, tmp_path):
    marker = tmp_path / "ran"
    before = SACExpertPolicy.load(team_dir)
    before.reset(["pursuer_0", "pursuer_1"])
    want = before.act(obs_batch(2))
    plant_in_data(team_dir / "pursuer_0.zip", marker)
    plant_in_data(team_dir / "pursuer_1.zip", marker, key="observation_space")
    with pytest.raises(ValueError, match=r"pursuer_0\.zip.*SHA-256"):
        SACExpertPolicy.load(team_dir)  # the manifest's hashes catch the change ...
    rehash_policies(team_dir)  # ... and when they are recomputed, nothing runs all the same
    pol = SACExpertPolicy.load(team_dir)
    pol.reset(["pursuer_0", "pursuer_1"])
    np.testing.assert_array_equal(pol.act(obs_batch(2)), want)
    assert not marker.exists()
    with pytest.raises(TypeError):  # control: SB3's loader runs it (then trips over os.system's 0)
        SAC.load(team_dir / "pursuer_0.zip", device="cpu")
    assert marker.exists()


def test_a_pickled_object_in_the_weights_is_refused_without_running(team_dir, tmp_path):
    marker = tmp_path / "ran"
    buf = io.BytesIO()
    torch.save({"actor.mu.weight": Payload(marker)}, buf)
    bad = tmp_path / "best"
    bad.mkdir()
    for f in team_dir.iterdir():
        (bad / f.name).write_bytes(f.read_bytes())
    rewrite_zip(bad / "pursuer_0.zip", {"policy.pth": buf.getvalue()})
    rehash_policies(bad)
    with pytest.raises(ValueError, match=r"pursuer_0\.zip"):
        SACExpertPolicy.load(bad)
    assert not marker.exists()


def test_a_pickled_object_in_the_weights_is_one_line_without_torchs_advice_even_when_trusted(
    team_dir, tmp_path
):
    from mmots._util import UNSAFE_ADVICE, one_line

    marker = tmp_path / "ran"
    buf = io.BytesIO()
    torch.save({"actor.mu.weight": Payload(marker)}, buf)
    bad = tmp_path / "best"
    bad.mkdir()
    for f in team_dir.iterdir():
        (bad / f.name).write_bytes(f.read_bytes())
    rewrite_zip(bad / "pursuer_0.zip", {"policy.pth": buf.getvalue()})
    rehash_policies(bad)
    for trust in (False, True):  # trusted, SAC.load reads it and torch's own check refuses it
        with pytest.raises(ValueError, match=r"pursuer_0\.zip") as e:
            SACExpertPolicy.load(bad, trust_pickle=trust)
        line = one_line(e.value)
        assert "UnpicklingError" in line and not any(a in line for a in UNSAFE_ADVICE), line
    assert not marker.exists()


@pytest.mark.parametrize(
    "damage",
    [
        lambda b: b[: len(b) // 2],
        lambda b: b"not a zip",
        lambda b: b[:100] + bytes([b[100] ^ 0xFF]) + b[101:],
    ],
)
def test_a_truncated_or_garbled_zip_is_a_one_line_value_error(team_dir, tmp_path, damage):
    z = tmp_path / "pursuer_0.zip"
    z.write_bytes(damage((team_dir / "pursuer_0.zip").read_bytes()))
    with pytest.raises(ValueError, match=r"pursuer_0\.zip") as e:
        load_actor(z)
    assert "\n" not in str(e.value)


def test_a_foreign_sb3_zip_needs_trust_pickle_and_says_so_on_stderr(tmp_path, capsys, monkeypatch):
    env = pursuit_evasion_v0.parallel_env(**ARENA)
    from mmots.marl.manager import placeholder_env

    d = tmp_path / "foreign"
    d.mkdir()
    SAC("MlpPolicy", placeholder_env(env, "pursuer_0"), policy_kwargs={"net_arch": [8]}, device="cpu").save(
        d / "pursuer_0.zip"
    )
    with pytest.raises(ValueError, match="trust_pickle"):
        SACExpertPolicy.load(d)
    pol = SACExpertPolicy.load(d, trust_pickle=True)
    assert "unpickled" in capsys.readouterr().err
    pol.reset(["pursuer_0"])
    assert pol.act(obs_batch(1)).shape == (1, 2)
    monkeypatch.setenv("MMOTS_TRUST_PICKLE", "1")  # what reaches evaluate/collect and their workers
    SACExpertPolicy.load(d)
    assert "unpickled" in capsys.readouterr().err


def _checkpoint(tmp_path: Path) -> Path:
    team = MultiAgentSAC(make_env(), sac_kwargs=TINY, seed=4)
    team.learn(episodes=1)
    return save_checkpoint(team, tmp_path / "ck")


def test_payloads_planted_in_a_checkpoint_never_run_on_resume(tmp_path):
    marker = tmp_path / "ran"
    ck = _checkpoint(tmp_path)
    (ck / "rng.pkl").write_bytes(payload_bytes(marker))  # an old-format RNG file beside the JSON one
    plant_in_data(ck / "pursuer_0.zip", marker)
    plant_in_data(ck / "pursuer_1.zip", marker, key="ep_info_buffer")
    rehash(ck)
    manager, _ = load_checkpoint(ck, make_env(), sac_kwargs=TINY)
    assert manager.num_episodes == 1
    assert not marker.exists()


@pytest.mark.parametrize("trusted", [False, True])
def test_a_format_1_checkpoint_is_refused_even_when_pickles_are_trusted(tmp_path, monkeypatch, trusted):
    """Only format 2 is read: a checkpoint of another format (the pickled ``rng.pkl`` of format 1) is refused
    by its manifest, and nothing in it runs, whatever ``MMOTS_TRUST_PICKLE`` says."""
    if trusted:
        monkeypatch.setenv("MMOTS_TRUST_PICKLE", "1")
    marker = tmp_path / "ran"
    ck = _checkpoint(tmp_path)
    (ck / "rng.json").unlink()
    (ck / "rng.pkl").write_bytes(payload_bytes(marker))
    rehash(ck, format=1)
    with pytest.raises(CheckpointError, match=r"format 1, expected one of \(2,\)"):
        load_checkpoint(ck, make_env(), sac_kwargs=TINY)
    assert not marker.exists()


def test_a_non_numeric_replay_buffer_is_refused(tmp_path):
    ck = _checkpoint(tmp_path)
    with open(ck / "pursuer_0.replay.npz", "wb") as f:
        np.savez(f, pos=np.int64(0), full=np.bool_(False), observations=np.array([Payload(tmp_path / "x")]))
    rehash(ck)
    with pytest.raises(CheckpointError, match=r"pursuer_0\.replay\.npz: not a valid replay buffer"):
        load_checkpoint(ck, make_env(), sac_kwargs=TINY)
    assert not (tmp_path / "x").exists()


def test_pickles_beside_an_evaluation_are_never_loaded(tmp_path):
    from mmots.eval.grid import Grid, GridResult, evaluate_grid
    from mmots.eval.protocol import Protocol

    marker = tmp_path / "ran"
    grid = Grid((6.0,), (2,), Protocol(episodes=2, max_steps=30))
    ckpt = tmp_path / "cells"
    first = evaluate_grid("scripted", grid, progress=False, checkpoint_dir=ckpt, sample_cells=[(6.0, 2)])
    assert [p.name for p in ckpt.iterdir()] == ["cell_6m_2p.json"]
    (ckpt / "cell_6m_2p.pkl").write_bytes(payload_bytes(marker))
    again = evaluate_grid("scripted", grid, progress=False, checkpoint_dir=ckpt, sample_cells=[(6.0, 2)])
    assert again.rows() == first.rows()  # from the JSON checkpoint
    out = tmp_path / "eval"
    first.save(out)
    saved = GridResult.load(out)
    assert saved.rows() == first.rows()
    np.testing.assert_array_equal(
        saved.cells[0].sample.positions["pursuer_0"], first.cells[0].sample.positions["pursuer_0"]
    )
    (out / "sample_episodes.json").unlink()
    (out / "sample_episodes.pkl").write_bytes(payload_bytes(marker))
    assert GridResult.load(out).rows() == first.rows()  # without its recorded episodes
    assert not marker.exists()


def test_a_resume_refused_for_a_format_1_checkpoint_keeps_the_run_finished(tmp_path):
    """The manifest goes only once the checkpoint loaded: a refused resume leaves the run as it was."""
    from mmots.marl import TrainSACConfig
    from mmots.marl.train import train_sac

    cfg = TrainSACConfig(arena=ARENA, sac=TINY, seed=0, episodes=2, checkpoint_every=1, progress_bar=False)
    train_sac(cfg, tmp_path)
    before = (tmp_path / "manifest.json").read_bytes()
    for ck in sorted((tmp_path / "checkpoints").iterdir()):
        (ck / "rng.json").unlink()
        (ck / "rng.pkl").write_bytes(payload_bytes(tmp_path / "ran"))
        rehash(ck, format=1)
    with (
        pytest.warns(UserWarning, match="format 1, expected one of"),
        pytest.raises(CheckpointError, match="or of another format"),
    ):
        train_sac(cfg.replace(episodes=3), tmp_path, resume=True)
    assert (tmp_path / "manifest.json").read_bytes() == before
    assert not (tmp_path / "ran").exists()
