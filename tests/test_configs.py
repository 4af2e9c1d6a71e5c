"""Every configuration dataclass refuses a wrong type, an out-of-range value and an unknown key at construction,
naming the field; a profile's stage configs are typed; and stage cache keys are those of the committed run at its key version.

The per-field rules live in the annotations (pydantic, ``mmots._config``): one case of each kind per class
covers the mechanism. The checks across fields are specified beside each config's own tests.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mmots._config import overrides
from mmots.data.config import CollectConfig
from mmots.dt.config import DTConfig
from mmots.envs.config import ArenaConfig
from mmots.eval.grid import Grid, evaluate_grid
from mmots.eval.protocol import Protocol
from mmots.marl.config import TrainSACConfig
from mmots.pipeline import Profile, get_profile, reproduce, scheduler
from mmots.pipeline import run as pipeline_run
from mmots.registry import PIPELINE_STAGES


def _profile(**kw):
    return Profile(name="x", **kw)


#: (class, a field with a wrong type, one out of range, an unknown key)
CASES = [
    (ArenaConfig, ("n_pursuers", 2.5), ("capture_distance", -1.0), "capture_distanse"),
    (TrainSACConfig, ("checkpoint_every", "often"), ("torch_threads", 0), "wibble"),
    (CollectConfig, ("stochastic", "yes"), ("batch_episodes", -1), "tier"),
    (DTConfig, ("batch_size", True), ("dropout", 1.0), "hiden_size"),
    (Protocol, ("episodes", "100"), ("start_jitter_m", -1.0), "jitter"),
    (_profile, ("seeds", "012"), ("workers", 0), "sed"),
]


@pytest.mark.parametrize(("cls", "wrong_type", "out_of_range", "unknown"), CASES)
def test_bad_fields_fail_at_construction_naming_field_and_value(cls, wrong_type, out_of_range, unknown):
    for field, value in (wrong_type, out_of_range):
        with pytest.raises(ValueError, match=f"^{field}: .*got {value!r}"):
            cls(**{field: value})
    with pytest.raises(ValueError, match=f"^{unknown}: unknown .* field"):
        cls(**{unknown: 1})


def test_a_misspelled_stage_option_fails_when_the_profile_is_built():
    with pytest.raises(ValueError, match=r"^dt\.hiden_size: unknown DTConfig field \(value 64\)"):
        Profile(name="x", dt={"hiden_size": 64})
    with pytest.raises(ValueError, match=r"^arena\.max_stepz: unknown ArenaConfig field"):
        Profile(name="x", arena={"max_stepz": 100})
    with pytest.raises(
        ValueError, match=r"^sac\.arena\.n_evaders: input should be greater than or equal to 1"
    ):
        Profile(name="x", sac={"arena": {"n_evaders": 0}})


def test_stage_configs_of_a_profile_are_typed_and_a_dict_is_converted():
    prof = get_profile("smoke")
    assert isinstance(prof.sac, TrainSACConfig) and isinstance(prof.data, CollectConfig)
    assert isinstance(prof.dt, DTConfig) and isinstance(prof.bc, DTConfig)
    assert prof.dt.max_steps == 20 and prof.data.episodes == 2 and prof.sac.timesteps == 300
    assert Profile(name="x", dt=DTConfig(max_steps=7)).dt == Profile(name="x", dt={"max_steps": 7}).dt


@pytest.mark.parametrize(
    ("cfg", "changed"),
    [
        (DTConfig(max_steps=500, dropout=0.0), {"max_steps": 500, "dropout": 0.0}),
        # episodes is derived from timesteps; the arena is kept as its changes over STAGE1_ARENA
        (
            TrainSACConfig(timesteps=100_000, arena={"n_evaders": 1}),
            {"timesteps": 100_000, "arena": {"n_evaders": 1}},
        ),
        (CollectConfig(episodes=2, tiers=["random"]), {"episodes": 2, "tiers": ["random"]}),
    ],
)
def test_overrides_are_the_fewest_fields_that_rebuild_the_config(cfg, changed):
    assert overrides(cfg) == changed and type(cfg)(**overrides(cfg)) == cfg
    assert overrides(type(cfg)()) == {}


def test_numbers_keep_their_json_type():
    d = get_profile("smoke").to_dict()
    assert d["dt"]["max_steps"] == 20 and type(d["dt"]["max_steps"]) is int
    assert type(d["start_jitter_m"]) is float and d["sac"]["sac"]["policy_kwargs"] == {"net_arch": [32, 32]}


RESULTS = Path(__file__).resolve().parents[1] / "results"


def _stage_dirs(prof, tmp_path, monkeypatch):
    """The stage directories ``reproduce`` keys for ``prof``: stand-in stages, each grid flown for one step of
    one cell, no report (the keys come from the pipeline itself, not from a copy of its rules)."""

    def train(config, work):
        return work

    def one_step_grid(config, work):
        grid = Grid.from_dict(config["grid"])
        tiny = Grid(
            grid.capture_distances_m[:1], grid.n_pursuers[:1], grid.protocol.replace(episodes=1, max_steps=1)
        )
        return evaluate_grid("scripted", tiny, name=config["policy"], progress=False).save(work)

    monkeypatch.setattr(pipeline_run, "write_report", lambda *a, **k: {})
    stages = {name: train for name in PIPELINE_STAGES.names()}
    stages[scheduler.EVAL_STAGE] = one_step_grid
    result = reproduce(prof.replace(workers=1), tmp_path / "out", stages=stages, progress=False, log=None)
    return sorted(run.root.name for run in result.stages)


def test_the_committed_run_has_the_stage_keys_of_its_key_version(tmp_path, monkeypatch):
    """``results/run.json`` records the key version of its stage directories; while the code keys at that
    version, its keys are the committed run's. A change that moves a key must bump ``STAGE_KEY_VERSION``."""
    run = json.loads((RESULTS / "run.json").read_text())
    if run["stage_key_version"] != scheduler.STAGE_KEY_VERSION:
        pytest.skip("the committed run was keyed at another version: its keys are not the code's")
    recorded = run["profile"]
    # the columns the run flew (a column added since adds its own evaluation stages, moving no key)
    prof = get_profile(recorded["name"]).replace(
        policies=tuple(recorded["policies"]), extra_policies=tuple(recorded["extra_policies"])
    )
    assert _stage_dirs(prof, tmp_path, monkeypatch) == sorted(s["dir"] for s in run["stages"])


def test_a_new_key_version_moves_every_stage_key(tmp_path, monkeypatch):
    prof = get_profile("smoke").replace(seeds=(0,))
    before = _stage_dirs(prof, tmp_path / "a", monkeypatch)
    monkeypatch.setattr(scheduler, "STAGE_KEY_VERSION", scheduler.STAGE_KEY_VERSION + 1)
    after = _stage_dirs(prof, tmp_path / "b", monkeypatch)
    assert len(after) == len(before) > 1 and not set(after) & set(before)
    assert [d.split("-")[0] for d in after] == [d.split("-")[0] for d in before]


@pytest.mark.parametrize("name", ["smoke", "quick", "full", "paper-literal"])
def test_every_stage_2_model_of_a_profile_trains_as_long_as_maidt(name):
    """BC and 10 % BC are baselines of MAIDT: same step budget (the quick profile once trained 10 % BC
    for the full 5000 steps, 10x its MAIDT)."""
    from mmots.pipeline.profiles import get_profile

    prof = get_profile(name)
    assert prof.bc.max_steps == prof.bc10.max_steps == prof.dt.max_steps
    assert 0 < prof.bc10.top_fraction < 1
