"""The committed ``results/``: its index names every entry, and the published models fly from their folders."""

from pathlib import Path

import pytest

from mmots.envs.config import ArenaConfig
from mmots.registry import load_policy
from mmots.rollout import run_episodes

RESULTS = Path(__file__).parents[1] / "results"


def test_the_index_names_every_file_and_folder_of_results():
    index = (RESULTS / "README.md").read_text()
    entries = [p.name for p in RESULTS.iterdir() if p.name != "README.md"]
    entries += [f"{d}/{p.name}" for d in ("models", "datasets") for p in (RESULTS / d).iterdir()]
    assert len(entries) > 12
    missing = [e for e in entries if f"`{e}" not in index]
    assert not missing


@pytest.mark.parametrize(
    "spec", ["dt:models/maidt-seed0", "bc:models/bc-seed0", "sac:models/sac-experts-seed0"]
)
def test_a_published_model_flies_from_its_folder(spec):
    kind, _, rel = spec.partition(":")
    policy = load_policy(f"{kind}:{RESULTS / rel}")
    (record,) = run_episodes(ArenaConfig(mode="game", n_pursuers=3, max_steps=5), policy, seeds=[0])
    assert record.length == 5
