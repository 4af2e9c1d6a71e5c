"""Specification of the extension points: a plugin outside the package adds a policy kind, an evader
behaviour, an obstacle layout and an offline algorithm (a pipeline stage and the policy flying its artefact),
and `mmots evaluate` and `reproduce` fly them without any edit of mmots."""

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mmots import registry

PLUGIN = '''
"""A third-party plugin: every name it adds is one registration."""
import json
from pathlib import Path

import numpy as np

from mmots.policy import Policy
from mmots.registry import (
    EVADER_BEHAVIOURS, OBSTACLE_LAYOUTS, PIPELINE_POLICIES, PIPELINE_STAGES, POLICY_KINDS,
    PipelinePolicy, PipelineStage,
)


class Straight(Policy):
    """Full throttle, no turning: a policy kind that needs no path."""

    name = "straight"

    def act(self, obs, infos=None):
        return np.tile(np.float32([1.0, 0.0]), (len(obs), 1))


class Circle(Policy):
    """An evader flying a slow circle."""

    name = "circle"

    def act(self, obs, infos=None):
        return np.tile(np.float32([0.2, 0.3]), (len(obs), 1))


class Fitted(Policy):
    """The policy of the 'fitted' offline algorithm: flies the action its stage saved (``fitted:DIR``)."""

    name = "fitted"
    needs_path = True

    def __init__(self, action):
        self.action = np.float32(action)

    @classmethod
    def from_spec(cls, path, **kwargs):
        return cls(json.loads((Path(path) / "action.json").read_text())["action"], **kwargs)

    def act(self, obs, infos=None):
        return np.tile(self.action, (len(obs), 1))


def pillars(config, rng):
    """Two round pillars away from the Fig. 6 starts."""
    return [
        {"type": "circle", "center": [0.0, 0.0], "radius": 10.0},
        {"type": "circle", "center": [-150.0, 60.0], "radius": 8.0},
    ]


def fit(config, work):
    """The 'training' stage: saves its options' action (a real algorithm would read a dataset input)."""
    out = Path(work) / "model"
    out.mkdir(exist_ok=True)
    (out / "action.json").write_text(json.dumps({"action": config["options"]["action"]}))
    return out


def fit_options(profile):
    return {"action": [0.5, 0.0]}


POLICY_KINDS.register("straight", Straight)
POLICY_KINDS.register("fitted", Fitted)
EVADER_BEHAVIOURS.register("circle", Circle)
OBSTACLE_LAYOUTS.register("pillars", pillars)
PIPELINE_STAGES.register("fit", PipelineStage(fit, options=fit_options))
PIPELINE_POLICIES.register("straight", PipelinePolicy("straight ahead", "straight"))
PIPELINE_POLICIES.register("fitted", PipelinePolicy("fitted", "fitted:{artefact}", "fit"))
'''

REGISTRIES = (
    registry.POLICY_KINDS,
    registry.EVADER_BEHAVIOURS,
    registry.OBSTACLE_LAYOUTS,
    registry.PIPELINE_STAGES,
    registry.PIPELINE_POLICIES,
)


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    """The plugin module in ``tmp_path``, named in ``MMOTS_PLUGINS``; the registries are restored after."""
    name = "mmots_test_plugin"
    (tmp_path / f"{name}.py").write_text(PLUGIN)
    for reg in REGISTRIES:
        monkeypatch.setattr(reg, "_entries", dict(reg._entries))
    monkeypatch.setattr(registry, "_loaded", set())
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("MMOTS_PLUGINS", name)
    yield name
    sys.modules.pop(name, None)


@pytest.mark.slow  # end-to-end: a whole command or pipeline run
def test_mmots_evaluate_flies_a_plugin_policy_kind_against_a_plugin_evader(plugin, tmp_path):
    out = tmp_path / "eval"
    repo = Path(__file__).resolve().parents[1]
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(tmp_path), str(repo), os.environ.get("PYTHONPATH", "")]),
    }
    args = "--capture-distance 8 --pursuers 2 5 --start random --episodes 2 --max-steps 30 --quiet"
    cmd = [sys.executable, "-m", "mmots", "evaluate", "--policy", "straight", "--evader", "circle"]
    proc = subprocess.run(
        [*cmd, *args.split(), "--out", str(out)], env=env, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    rows = list(csv.DictReader((out / "table2.csv").open()))
    assert [(r["evader"], r["n_pursuers"]) for r in rows] == [("circle", "2"), ("circle", "5")]
    assert all(r["straight_episodes"] == "2" for r in rows)  # the plugin's policy has its own columns


def test_reproduce_runs_a_plugin_offline_algorithm_on_a_plugin_layout(plugin, tmp_path):
    from mmots.pipeline import Profile, reproduce

    registry.load_plugins()
    profile = Profile(
        name="plugin",
        seeds=(0,),
        policies=("fitted", "straight", "scripted"),
        arena={"obstacles": "pillars"},
        capture_distances_m=(8.0,),
        n_pursuers=(2,),
        episodes=2,
        eval_max_steps=30,
        extra_evaders=("circle",),
        extra_policies=("fitted",),
        extra_episodes=2,
        workers=1,
    )
    result = reproduce(profile, tmp_path / "run", progress=False, log=None)
    assert [r.name for r in result.stages if r.name != "eval"] == ["fit"]  # no SAC, no dataset: not needed
    keys = {(r["policy"], r["evader"]) for r in result.rows}
    assert keys == {
        ("fitted", "avoid"),
        ("straight", "avoid"),
        ("scripted", "avoid"),
        ("fitted", "circle"),
    }
    table = (tmp_path / "run" / "table2.md").read_text()
    assert "straight ahead" in table and "| circle |" in table  # the registered label and evader
    head = next(csv.reader((tmp_path / "run" / "table2.csv").open()))
    # columns in registration order: the built-ins, then the plugin's
    assert head.index("scripted_mean_pct") < head.index("straight_mean_pct") < head.index("fitted_mean_pct")


def test_the_built_in_names_are_found_without_importing_their_implementations():
    """Each package registers its own names (``mmots.plugins`` entry points); a lookup finds them with no
    import by the user, and registering them imports none of the libraries under them."""
    heavy = ("torch", "transformers", "datasets", "stable_baselines3", "numba", "pymunk", "matplotlib")
    code = (
        "import json, sys\n"
        "from mmots.registry import EVADER_BEHAVIOURS, OBSTACLE_LAYOUTS, PIPELINE_POLICIES, PIPELINE_STAGES,"
        " POLICY_KINDS\n"
        "names = {r.concept: list(r.names()) for r in (POLICY_KINDS, EVADER_BEHAVIOURS, OBSTACLE_LAYOUTS,"
        " PIPELINE_STAGES, PIPELINE_POLICIES)}\n"
        f"print(json.dumps([names, sorted(m for m in {heavy!r} if m in sys.modules)]))\n"
    )
    repo = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(repo), os.environ.get("PYTHONPATH", "")])}
    env.pop("MMOTS_PLUGINS", None)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    import json

    names, loaded = json.loads(out.stdout.strip().splitlines()[-1])
    assert loaded == []
    assert {"scripted", "random", "hover", "sac", "dt", "bc", "team", "shielded", "radar", "default"} <= set(
        names["policy kind"]
    )
    assert names["evader behaviour"][:3] == ["avoid", "flee", "static"]  # the rows' order
    assert {"default", "random", "empty", "cluttered"} <= set(names["obstacle layout"])
    assert names["pipeline stage"][:4] == ["sac", "data", "dt", "bc"]
    assert names["pipeline policy"][0] == "default"  # the columns' order


def test_the_installed_entry_points_are_those_of_setup_cfg():
    """A source checkout whose installed metadata predates a change of ``setup.cfg``'s entry points finds
    none of the names they register: reinstall it (``pip install -e .``)."""
    import configparser
    from importlib import metadata

    cfg = configparser.ConfigParser()
    cfg.read(Path(__file__).resolve().parents[1] / "setup.cfg")
    declared = {
        tuple(part.strip() for part in line.split("=", 1))
        for line in cfg["options.entry_points"][registry.PLUGIN_GROUP].strip().splitlines()
    }
    installed = {(ep.name, ep.value) for ep in metadata.distribution("mmots").entry_points}
    assert declared <= installed, "the installed mmots metadata is stale: run `pip install -e .` again"
