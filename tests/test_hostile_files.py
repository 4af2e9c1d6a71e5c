"""Every number a loader uses is covered by a manifest; a flipped byte, an edited number or a truncated file
is a one-line ValueError naming the file, never a traceback or a silently different model."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from mmots._util import UNSAFE_ADVICE
from mmots.data import IntegrityError, load_dataset, rows_to_dataset, save_dataset
from mmots.data.testing import synthetic_rows
from mmots.dt.config import DTConfig
from mmots.dt.model import ModelMeta, build_model, load_model, model_file_hashes

K = 6


def tiny_model(n_layer: int = 2):
    torch.manual_seed(0)
    meta = ModelMeta(
        state_mean=tuple([1.0] * 28),
        state_std=tuple([2.0] * 28),
        return_scale=100.0,
        target_return=1234.0,
        context_length=K,
    )
    cfg = DTConfig(context_length=K, hidden_size=32, n_layer=n_layer, n_head=2, max_ep_len=64, dropout=0.0)
    return build_model(cfg, meta).eval()


def save_with_manifest(model, path: Path) -> Path:
    model.save_pretrained(path)
    (path / "manifest.json").write_text(json.dumps({"kind": "mmots-maidt", "files": model_file_hashes(path)}))
    return path


def one_line_error(fn, match: str) -> str:
    with pytest.raises(ValueError, match=match) as e:
        fn()
    assert "\n" not in str(e.value)
    assert not any(a in str(e.value) for a in UNSAFE_ADVICE), str(e.value)  # never advice to turn a check off
    return str(e.value)


@pytest.fixture()
def model_dir(tmp_path) -> Path:
    return save_with_manifest(tiny_model(), tmp_path / "model")


def test_an_intact_model_loads(model_dir):
    assert load_model(model_dir).config.n_layer == 2


def test_a_flipped_byte_in_the_weights_is_refused_naming_the_file(model_dir):
    w = model_dir / "model.safetensors"
    b = bytearray(w.read_bytes())
    b[-10] ^= 0x01
    w.write_bytes(bytes(b))
    one_line_error(lambda: load_model(model_dir), r"model\.safetensors.*SHA-256")


def test_an_edited_number_in_the_config_is_refused_naming_the_file(model_dir):
    c = model_dir / "config.json"
    cfg = json.loads(c.read_text())
    cfg["mmots"]["context_length"] = 500
    c.write_text(json.dumps(cfg))
    one_line_error(lambda: load_model(model_dir), r"config\.json.*SHA-256")


def test_without_hashes_a_context_the_positions_cannot_hold_is_refused(tmp_path):
    d = tmp_path / "m"
    tiny_model().save_pretrained(d)
    c = d / "config.json"
    cfg = json.loads(c.read_text())
    cfg["mmots"]["context_length"] = 500
    c.write_text(json.dumps(cfg))
    one_line_error(lambda: load_model(d), "context_length 500")


def test_without_hashes_weights_of_another_architecture_are_refused(tmp_path):
    d = tmp_path / "m"
    tiny_model(n_layer=2).save_pretrained(d)
    c = d / "config.json"
    cfg = json.loads(c.read_text())
    cfg["n_layer"] = 3  # a wrong layer count: transformers would initialise the third layer at random
    c.write_text(json.dumps(cfg))
    one_line_error(lambda: load_model(d), "do not fit its config.json")


@pytest.mark.parametrize("name", ["config.json", "model.safetensors"])
def test_a_truncated_file_is_a_one_line_error(tmp_path, name):
    d = tmp_path / "m"
    tiny_model().save_pretrained(d)
    f = d / name
    f.write_bytes(f.read_bytes()[: len(f.read_bytes()) // 2])
    one_line_error(lambda: load_model(d), "model")


def _dataset(tmp_path: Path) -> Path:
    ds = rows_to_dataset(synthetic_rows(3, seed=0))
    save_dataset(ds, tmp_path / "ds", config={"mode": "train", "tiers": ["expert"], "seed": 0})
    return tmp_path / "ds"


@pytest.mark.parametrize(
    "edit",
    [
        lambda m: m["obs_std"].__setitem__(5, 0.0),
        lambda m: m["obs_mean"].__setitem__(0, m["obs_mean"][0] + 1e-9),
        lambda m: m.__setitem__("max_return", 1e9),
    ],
)
def test_an_edited_statistic_in_a_dataset_manifest_is_refused(tmp_path, edit):
    path = _dataset(tmp_path)
    load_dataset(path)
    mpath = path / "manifest.json"
    manifest = json.loads(mpath.read_text())
    edit(manifest)
    mpath.write_text(json.dumps(manifest))
    with pytest.raises(IntegrityError, match=r"manifest\.json: (obs_std|obs_mean|max_return) differs"):
        load_dataset(path)


def test_a_model_without_a_manifest_loads_with_a_warning_naming_the_file(tmp_path):
    """save_pretrained alone writes no manifest (and from_pretrained documents that as enough): loaded, but
    never silently; a train-dt/train-bc directory (manifest present) loads without the warning."""
    import warnings

    d = tmp_path / "m"
    tiny_model().save_pretrained(d)
    with pytest.warns(UserWarning, match=rf"{d / 'manifest.json'}.*missing.*unverified") as caught:
        assert load_model(d).config.n_layer == 2
    assert len(caught) == 1 and "\n" not in str(caught[0].message)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_model(save_with_manifest(tiny_model(), tmp_path / "with"))


# ------------------------------------------------------------------------------------- edited committed files
RESULTS_MODELS = Path(__file__).resolve().parents[1] / "results" / "models"


def test_every_committed_model_manifest_covers_every_file_and_verifies():
    """The published models' manifests hash every file (stage.json, the pipeline's record, and the model
    card aside)."""
    import warnings

    from mmots.dt.model import UNHASHED, verify_model_dir
    from mmots.dt.team import is_team_dir, verify_team_dir
    from mmots.marl.policy import _verified_manifest

    seen = 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # "unverified" would be a warning
        for d in sorted(p for p in RESULTS_MODELS.iterdir() if p.is_dir()):  # index.json lists them
            if is_team_dir(d):
                listed = set(verify_team_dir(d)["files"])
                members = [m for m in d.glob("n*") if m.is_dir()]
                for m in members:
                    assert set(verify_model_dir(m)["files"]) | set(UNHASHED) >= {p.name for p in m.iterdir()}
            elif (d / "model.safetensors").is_file():
                listed = set(verify_model_dir(d)["files"])
            else:
                listed = set(_verified_manifest(d / "best")["sha256"]) | {"best/manifest.json"}
                listed |= {f"best/{n}" for n in listed} | set(_verified_manifest(d, run=True)["sha256"])
            files = {p.relative_to(d).as_posix() for p in d.rglob("*") if p.is_file()}
            # aside: the pipeline's record and the model card (README.md, benchmarks/publish_run.py --cards)
            assert files - listed <= {"manifest.json", "stage.json", "best/manifest.json", "README.md"}, d
            seen += 1
    assert seen >= 18


def test_a_manifest_that_leaves_out_the_config_is_refused(model_dir):
    m = json.loads((model_dir / "manifest.json").read_text())
    del m["files"]["config.json"]
    (model_dir / "manifest.json").write_text(json.dumps(m))
    one_line_error(lambda: load_model(model_dir), r"manifest\.json' does not cover config\.json")


def test_a_manifest_without_hashes_is_refused(model_dir):
    (model_dir / "manifest.json").write_text(json.dumps({"kind": "mmots-maidt"}))
    one_line_error(lambda: load_model(model_dir), r"manifest\.json': files is not an object")


def _team(tmp_path: Path) -> Path:
    from mmots.dt.team import write_team

    root = tmp_path / "team"
    for n in (2, 3):
        save_with_manifest(tiny_model(), root / f"n{n}")
    write_team(root, "dt", [2, 3])
    return root


def test_an_edited_team_member_or_team_file_is_refused_naming_it(tmp_path):
    from mmots.dt.team import TeamPolicy

    root = _team(tmp_path)
    TeamPolicy(root)
    cfg = json.loads((root / "n3" / "config.json").read_text())
    cfg["mmots"]["target_return"] = 1e9
    (root / "n3" / "config.json").write_text(json.dumps(cfg))
    one_line_error(lambda: TeamPolicy(root), r"team: .*n3/config\.json.*SHA-256")
    root = _team(tmp_path / "again")
    t = json.loads((root / "team.json").read_text())
    t["models"] = {"2": "n3", "3": "n2"}  # swapped members
    (root / "team.json").write_text(json.dumps(t))
    one_line_error(lambda: TeamPolicy(root), r"team: .*team\.json.*SHA-256")


def test_an_edited_run_config_is_refused_when_the_run_is_flown(tmp_path):
    import shutil

    from mmots.marl.policy import SACExpertPolicy

    run = tmp_path / "run"
    shutil.copytree(RESULTS_MODELS / "sac-experts-seed0", run)
    SACExpertPolicy.load(run)
    with open(run / "config.json", "a") as f:
        f.write(" ")
    one_line_error(lambda: SACExpertPolicy.load(run), r"policies: .*config\.json.*SHA-256")
    (run / "best" / "pursuer_9.zip").write_bytes((run / "best" / "pursuer_0.zip").read_bytes())
    one_line_error(lambda: SACExpertPolicy.load(run / "best"), r"does not cover pursuer_9\.zip")


def test_the_batch_size_of_a_collection_is_the_same_table_or_recorded_in_its_recipe(tmp_path):
    """``collect --batch-episodes 1`` and ``3`` of the same episodes: either the same table, or the manifest's
    recipe names the batch size, so that the recorded command rebuilds the table it describes."""
    from mmots.cli import main
    from mmots.data import read_manifest

    found = {}
    for b in (1, 3):
        out = tmp_path / f"b{b}"
        argv = ["collect", "--out", str(out), "--tiers", "expert=scripted", "random", "--episodes", "3",
                "--arena", "max_steps=15", "--batch-episodes", str(b), "--no-progress"]  # fmt: skip
        assert main(argv) == 0
        m = read_manifest(out)
        found[b] = (m["content_sha256"], m.get("config", {}).get("batch_episodes"))
    assert found[1][0] == found[3][0] or (found[1][1], found[3][1]) == (1, 3), found
