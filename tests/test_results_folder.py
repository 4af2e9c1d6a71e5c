"""The committed ``results/``: its index names every entry, every study's README names each file beside it
and the commands that made them, and the published models fly from their folders."""

import re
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


#: a command as a results README quotes it (in a code block or in backticks)
COMMAND = re.compile(r"(?m)(?:^|`)(?:\$ )?(?:python|mmots|bash|HF_HUB_OFFLINE=1 python) \S+")


@pytest.mark.parametrize("readme", sorted(RESULTS.glob("*/README.md")), ids=lambda p: p.parent.name)
def test_a_study_readme_names_every_file_beside_it_and_its_commands(readme):
    """A file is named by its name or by its stem (``table.md``, ``.csv``); the README quotes at least one
    command (what made the files; a ``run.sh`` beside it counts as the list of commands)."""
    text = readme.read_text(encoding="utf-8")
    here = [p for p in sorted(readme.parent.iterdir()) if p.name != "README.md"]
    unnamed = [p.name for p in here if p.name not in text and p.name.split(".")[0] not in text]
    assert not unnamed, f"{readme.relative_to(RESULTS)} does not name {unnamed}"
    assert COMMAND.search(text) or (readme.parent / "run.sh").is_file(), readme


@pytest.mark.parametrize(
    "spec", ["dt:models/maidt-seed0", "bc:models/bc-seed0", "sac:models/sac-experts-seed0"]
)
def test_a_published_model_flies_from_its_folder(spec):
    kind, _, rel = spec.partition(":")
    policy = load_policy(f"{kind}:{RESULTS / rel}")
    (record,) = run_episodes(ArenaConfig(mode="game", n_pursuers=3, max_steps=5), policy, seeds=[0])
    assert record.length == 5
