"""No cached number is trusted unchecked: an edited evaluation stage is refused before it is published, and a
checkpoint whose hashes were recomputed after an edit is still range-checked, field by field, in one line."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mmots._fs import file_sha256
from mmots._util import UNSAFE_ADVICE, one_line
from mmots.envs import pursuit_evasion_v0
from mmots.marl import CheckpointError, MultiAgentSAC, load_checkpoint, save_checkpoint

TINY = {"learning_starts": 10, "batch_size": 8, "buffer_size": 500, "policy_kwargs": {"net_arch": [8]}}
ARENA = {"mode": "train", "n_pursuers": 2, "n_evaders": 2, "max_steps": 20}


def make_env():
    return pursuit_evasion_v0.parallel_env(**ARENA)


# --------------------------------------------------------------------------------------------- stages
def test_an_edited_success_rate_in_a_cached_evaluation_stage_is_refused_not_published(tmp_path):
    from mmots.pipeline import Profile, reproduce

    profile = Profile(
        name="test", seeds=(0,), policies=("scripted",), capture_distances_m=(6.0,), n_pursuers=(2,),
        episodes=1, eval_max_steps=5, extra_evaders=(), workers=1,
    )  # fmt: skip
    out = tmp_path / "run"
    reproduce(profile, out, progress=False, log=None)
    table = (out / "table2.csv").read_text()
    (cells,) = (out / "stages").glob("eval-*/cells.json")
    data = json.loads(cells.read_text())
    data["rows"][0]["success_rate"] = 1.0 - float(data["rows"][0]["success_rate"])
    cells.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=r"cells\.json.*SHA-256") as e:
        reproduce(profile, out, progress=False, log=None)
    assert "\n" not in one_line(e.value) and str(cells) in str(e.value)
    assert (out / "table2.csv").read_text() == table  # nothing published


# --------------------------------------------------------------------------------------------- checkpoints
@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    team = MultiAgentSAC(make_env(), sac_kwargs=TINY, seed=4)
    team.learn(episodes=2)
    return save_checkpoint(team, tmp_path_factory.mktemp("run") / "ep000002")


def _edited(checkpoint: Path, tmp_path: Path, edit: Callable[[Path], None]) -> Path:
    """A copy of ``checkpoint`` that ``edit`` changed, its manifest's hashes recomputed (as anyone can)."""
    ck = tmp_path / checkpoint.name
    shutil.copytree(checkpoint, ck)
    edit(ck)
    man = json.loads((ck / "manifest.json").read_text())
    man["files"] = {n: file_sha256(ck / n) for n in man["files"]}
    (ck / "manifest.json").write_text(json.dumps(man))
    return ck


def _json(name: str, edit: Callable[[Any], None]) -> Callable[[Path], None]:
    def apply(ck: Path) -> None:
        data = json.loads((ck / name).read_text())
        edit(data)
        (ck / name).write_text(json.dumps(data))

    return apply


def _npz(name: str, **changes: Any) -> Callable[[Path], None]:
    def apply(ck: Path) -> None:
        with np.load(ck / name, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        arrays.update(changes)
        with open(ck / name, "wb") as f:
            np.savez(f, **arrays)

    return apply


EDITS = {
    "num_episodes=1e9": (
        _json("manager.json", lambda s: s["manager"].__setitem__("num_episodes", 10**9)),
        "manager.json",
        "num_episodes",
    ),
    "num_timesteps=-100": (
        _json("manager.json", lambda s: s["manager"].__setitem__("num_timesteps", -100)),
        "manager.json",
        "num_timesteps",
    ),
    "rng key 2**40": (
        _json("rng.json", lambda s: s["numpy"][1].__setitem__(3, 2**40)),
        "rng.json",
        "numpy[3]",
    ),
    "pos=1e9": (_npz("pursuer_0.replay.npz", pos=np.int64(10**9)), "pursuer_0.replay.npz", "pos"),
    "pos=-5": (_npz("pursuer_0.replay.npz", pos=np.int64(-5)), "pursuer_0.replay.npz", "pos"),
    "rewards as text": (
        _npz("pursuer_0.replay.npz", rewards=np.array(["x"] * 3)),
        "pursuer_0.replay.npz",
        "rewards",
    ),
}


@pytest.mark.parametrize("edit", list(EDITS))
def test_an_out_of_range_checkpoint_field_is_one_line_naming_the_file_and_field(edit, checkpoint, tmp_path):
    change, file, field = EDITS[edit]
    ck = _edited(checkpoint, tmp_path, change)
    with pytest.raises(CheckpointError) as e:
        load_checkpoint(ck, make_env(), sac_kwargs=TINY)
    msg = one_line(e.value)
    assert file in msg and field in msg, msg
    assert "\n" not in str(e.value), str(e.value)


def test_the_unedited_checkpoint_loads(checkpoint):
    manager, _ = load_checkpoint(checkpoint, make_env(), sac_kwargs=TINY)
    assert manager.num_episodes == 2


# --------------------------------------------------------------------------------------------- refusals
def test_one_line_drops_torchs_advice_to_turn_the_safety_check_off():
    torch_text = (
        "Weights only load failed. This file can still be loaded, to do so you have two options\n"
        "(1) In PyTorch 2.6, we changed the default value of the `weights_only` argument in `torch.load`. "
        "Re-running `torch.load` with `weights_only` set to `False` will likely succeed, but it can result "
        "in arbitrary code execution. Do it only if you got the file from a trusted source.\n"
        "(2) Alternatively, to load with `weights_only=True` please check the recommended steps.\n"
        "WeightsUnpickler error: Unsupported global: GLOBAL os.system"
    )
    line = one_line(f"pursuer_0.zip: policy.pth refused ({torch_text})")
    assert "\n" not in line and "os.system" in line
    assert not any(a in line for a in UNSAFE_ADVICE), line


# --------------------------------------------------------------------------------------------- sizes
def test_a_huge_polygon_or_obstacle_list_is_refused_naming_the_limit_before_any_work():
    import math
    import time

    from mmots.envs.config import ArenaConfig
    from mmots.envs.layouts import MAX_OBSTACLES, MAX_POLYGON_VERTICES

    def ring(n: int) -> list[list[float]]:
        return [[100 * math.cos(2 * math.pi * k / n), 100 * math.sin(2 * math.pi * k / n)] for k in range(n)]

    for n in (100_000, 8_000):
        vertices = ring(n)
        t0 = time.perf_counter()
        with pytest.raises(ValueError, match=rf"at most {MAX_POLYGON_VERTICES} vertices"):
            ArenaConfig(obstacles=[{"type": "polygon", "vertices": vertices}])
        assert time.perf_counter() - t0 < 5.0  # refused before any quadratic work on the vertices
    ArenaConfig(obstacles=[{"type": "polygon", "vertices": ring(1000)}])  # a detailed polygon is accepted
    box = {"type": "circle", "center": [0.0, 0.0], "radius": 1.0}
    with pytest.raises(ValueError, match=rf"at most {MAX_OBSTACLES} obstacles"):
        ArenaConfig(obstacles=[box] * (MAX_OBSTACLES + 1))
