"""Every configuration dataclass refuses a wrong type, an out-of-range value and an unknown key at construction,
naming the field; a profile's stage configs are typed; and stage cache keys are those of the committed runs.

The per-field rules live in the annotations (pydantic, ``mmots._config``): one case of each kind per class
covers the mechanism. The checks across fields are specified beside each config's own tests.
"""

from __future__ import annotations

import pytest

from mmots._config import overrides
from mmots.data.config import CollectConfig
from mmots.dt.config import DTConfig
from mmots.envs.config import ArenaConfig
from mmots.eval.grid import Grid, evaluate_grid
from mmots.eval.protocol import Protocol
from mmots.marl.config import TrainSACConfig
from mmots.pipeline import Profile, get_profile, reproduce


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


#: ``ls results/full_run`` at commit 83284cc: the stage directories of the committed full run of that time,
#: whose profile is now ``paper-literal``
FULL_RUN = """
bc-48a35619362f bc-5d66795f5dfe bc-955886327e7a data-398ff853f975 data-da7f811f1d20 data-f75d4dea1005
dt-5fbd295a4645 dt-6ee476adfada dt-dbb011e431eb eval-1a03e88737e6 eval-2d7086611206 eval-46a51e35a437
eval-47cb5aee2787 eval-48340de18ac7 eval-544648ff0782 eval-6f4c709352e6 eval-80fbaf24b094 eval-8b0750ccbc67
eval-8d368c925b66 eval-9a3fd67cd8a9 eval-a0bedfbb04c8 eval-a6fe13f05afc eval-afc322e76127 eval-b3cde737a817
eval-bb13ce0f477d eval-beeec47b0c58 eval-c10208f46c10 eval-c4d00de6194a eval-cddc7e8ef14e eval-db6b7089c01b
eval-e1373ab089bf eval-e609b3a82fa7 eval-fd1619892d77 sac-428e9a9299b9 sac-e680c023369e sac-e9e6d282a261
""".split()


def test_paper_literal_profile_stage_keys_are_the_committed_run_directories(tmp_path):
    """The keys come from the pipeline itself: stand-in stages, each grid flown for one step of one cell."""

    def train(config, work):
        return work

    def one_step_grid(config, work):
        grid = Grid.from_dict(config["grid"])
        tiny = Grid(
            grid.capture_distances_m[:1], grid.n_pursuers[:1], grid.protocol.replace(episodes=1, max_steps=1)
        )
        return evaluate_grid("scripted", tiny, name=config["policy"], progress=False).save(work)

    stages = {"sac": train, "data": train, "dt": train, "bc": train, "eval": one_step_grid}
    result = reproduce(
        get_profile("paper-literal").replace(workers=1), tmp_path, stages=stages, progress=False, log=None
    )
    assert sorted(f"{run.name}-{run.key}" for run in result.stages) == FULL_RUN


@pytest.mark.parametrize("name", ["smoke", "quick", "full", "paper-literal"])
def test_every_stage_2_model_of_a_profile_trains_as_long_as_maidt(name):
    """BC and 10 % BC are baselines of MAIDT: same step budget (the quick profile once trained 10 % BC
    for the full 5000 steps, 10x its MAIDT)."""
    from mmots.pipeline.run import get_profile

    prof = get_profile(name)
    assert prof.bc.max_steps == prof.bc10.max_steps == prof.dt.max_steps
    assert 0 < prof.bc10.top_fraction < 1
