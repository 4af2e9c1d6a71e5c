"""Specifications of the reproduce pipeline (mmots.pipeline) with stand-in training stages."""

import csv
import json
import time
from pathlib import Path

import pytest
from PIL import Image
from pipeline_stand_ins import tiny

from mmots.eval.grid import Grid, evaluate_grid
from mmots.pipeline import PROFILES, get_profile, reproduce

_tiny = tiny  # the stand-in tests' tiny profile (tests/pipeline_stand_ins.py)


class Stages:
    """Stand-in stage functions that count their calls; ``eval`` flies the scripted pursuer under each name."""

    def __init__(self, fail_once=()):
        self.calls = {k: 0 for k in ("sac", "data", "dt", "bc", "eval")}
        self.fail_once = set(fail_once)

    def _train(self, name):
        def fn(config, work):
            self.calls[name] += 1
            if name in self.fail_once:
                self.fail_once.discard(name)
                raise KeyboardInterrupt(f"{name} interrupted")
            assert all(p for p in config["inputs"].values())  # upstream artefact paths are given
            if name == "sac":
                (work / "episodes.csv").write_text(
                    "episode,return_pursuer_0,return_pursuer_1\n0,1,2\n1,3,4\n"
                )
            if name == "dt":
                (work / "log_history.json").write_text(
                    json.dumps([{"step": 1, "loss": 1.0}, {"step": 2, "loss": 0.5}])
                )
            return work

        return fn

    def _eval(self, config, work):
        self.calls["eval"] += 1
        grid = Grid.from_dict(config["grid"])
        return evaluate_grid(
            "scripted", grid, name=config["policy"], pipeline_seed=config["seed"], progress=False
        ).save(work)

    def mapping(self):
        return {**{k: self._train(k) for k in ("sac", "data", "dt", "bc")}, "eval": self._eval}


def _png(path):
    with Image.open(path) as im:
        im.verify()
        return im.format == "PNG"


def test_pipeline_writes_table_figures_and_run_json(tmp_path):
    stages = Stages()
    result = reproduce(_tiny(), tmp_path, stages=stages.mapping(), progress=False, log=None)
    assert stages.calls == {"sac": 1, "data": 1, "dt": 1, "bc": 1, "eval": 4 + 1}
    with open(tmp_path / "table2.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4 + 4  # avoid rows, then the flee rows
    assert {"dt_mean_pct", "bc_mean_pct", "sac_mean_pct", "scripted_mean_pct", "paper_mean_pct"} <= set(
        rows[0]
    )
    for name in (
        "fig4_sac_returns",
        "fig5_dt_loss",
        "fig6_trajectory",
        "fig7_per_uav_returns",
        "fig8_success_rate",
    ):
        assert _png(tmp_path / f"{name}.png"), name
    run = json.loads((tmp_path / "run.json").read_text())
    assert {"profile", "git_commit", "versions", "machine", "stages"} <= set(run)
    assert all(s["seconds"] >= 0 for s in run["stages"]) and result.files["table2_md"].is_file()


@pytest.mark.slow  # end-to-end: a whole command or pipeline run
def test_interrupted_run_resumes_without_recomputing_finished_stages(tmp_path):
    stages = Stages(fail_once={"dt"})
    with pytest.raises(KeyboardInterrupt):
        reproduce(_tiny(), tmp_path, stages=stages.mapping(), progress=False, log=None)
    assert stages.calls == {"sac": 1, "data": 1, "dt": 1, "bc": 0, "eval": 0}
    reproduce(_tiny(), tmp_path, stages=stages.mapping(), progress=False, log=None)
    assert stages.calls == {"sac": 1, "data": 1, "dt": 2, "bc": 1, "eval": 5}
    again = reproduce(_tiny(), tmp_path, stages=stages.mapping(), progress=False, log=None)
    assert stages.calls == {"sac": 1, "data": 1, "dt": 2, "bc": 1, "eval": 5}  # everything cached
    assert all(run.cached for run in again.stages)


@pytest.mark.slow  # end-to-end: a whole command or pipeline run
def test_changing_the_evaluation_reruns_only_the_evaluation(tmp_path):
    stages = Stages()
    reproduce(_tiny(), tmp_path, stages=stages.mapping(), progress=False, log=None)
    reproduce(_tiny(episodes=3), tmp_path, stages=stages.mapping(), progress=False, log=None)
    assert stages.calls == {"sac": 1, "data": 1, "dt": 1, "bc": 1, "eval": 5 + 4}  # the flee row is reused


@pytest.mark.slow  # an end-to-end pipeline run
def test_scripted_alone_needs_no_training(tmp_path):
    stages = Stages()
    reproduce(
        _tiny(policies=("scripted",), extra_policies=("scripted",)),
        tmp_path,
        stages=stages.mapping(),
        progress=False,
        log=None,
    )
    assert stages.calls == {"sac": 0, "data": 0, "dt": 0, "bc": 0, "eval": 2}


def test_profiles_follow_the_protocol_sizes():
    full = get_profile("full")
    assert (full.seeds, full.episodes, len(full.capture_distances_m) * len(full.n_pursuers)) == (
        (0, 1, 2),
        100,
        9,
    )
    assert set(PROFILES) == {"smoke", "quick", "full", "paper-literal", "clutter"}
    with pytest.raises(ValueError, match="profile"):
        get_profile("huge")


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("policies", ("gpt",)),
        ("seeds", (1, 1)),
        ("extra_evaders", ("dance",)),
    ],
)
def test_bad_profile_raises_value_error_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        _tiny(**{field: value})


def _picklable_stage(config, work):
    """A module-level stage function (worker processes import it by name) that leaves a mark."""
    (work / "seed.txt").write_text(str(config["seed"]))
    return work


def test_seeds_of_a_training_phase_run_in_parallel_processes_and_are_cached(tmp_path):
    from mmots.pipeline.scheduler import job_for, run_phase

    jobs = [job_for("sac", {"seed": s}, {}) for s in (0, 1)]
    fns = {"sac": _picklable_stage}
    runs = run_phase(tmp_path, jobs, fns, {"progress": False}, workers=2, log=None)
    assert [(r.artefact / "seed.txt").read_text() for r in runs] == ["0", "1"]
    assert not any(r.cached for r in runs)
    again = run_phase(tmp_path, jobs, fns, {"progress": False}, workers=2, log=None)
    assert all(r.cached for r in again) and [r.root for r in again] == [r.root for r in runs]


def _stage1_of_seed_2_waits_for_data_of_seed_0(config, work):
    """A stage-1 stand-in (module-level: worker processes import it): seed 2's run ends only once seed 0's
    data stage has run beside it, which a level-by-level scheduler (all stage 1s, then all data) never does."""
    (work / "seed.txt").write_text(str(config["seed"]))
    if config["seed"] == 2:
        mark, deadline = work.parent / "data-seed0.mark", time.monotonic() + 60
        while not mark.exists():
            if time.monotonic() > deadline:
                raise RuntimeError("seed 0's data stage did not run while seed 2's stage 1 did")
            time.sleep(0.02)
    return work


def _data_marks_its_seed(config, work):
    assert (Path(config["inputs"]["sac"]) / "seed.txt").read_text() == str(config["seed"])  # its own input
    (work.parent / f"data-seed{config['seed']}.mark").write_text("")
    return work


def test_a_training_stage_starts_as_soon_as_its_own_inputs_are_done(tmp_path):
    """Stage 1 of seeds 0 and 1 on the two workers, then seed 2's stage 1 beside seed 0's data stage: no
    worker waits for a whole level of the stage graph; the inputs' keys and artefact paths are each seed's."""
    from mmots.pipeline.scheduler import run_phase, training_jobs

    pairs, jobs, needs = training_jobs(_tiny(seeds=(0, 1, 2)), [["sac"], ["data"]], tmp_path)
    assert pairs == [(0, "sac"), (1, "sac"), (2, "sac"), (0, "data"), (1, "data"), (2, "data")]
    assert needs == [{}, {}, {}, {"sac": 0}, {"sac": 1}, {"sac": 2}]
    fns = {"sac": _stage1_of_seed_2_waits_for_data_of_seed_0, "data": _data_marks_its_seed}
    runs = run_phase(tmp_path, jobs, fns, {"progress": False}, workers=2, log=None, needs=needs)
    assert [r.name for r in runs] == ["sac"] * 3 + ["data"] * 3 and not any(r.cached for r in runs)
    assert [j.config["inputs"] for j in jobs[3:]] == [{"sac": r.key} for r in runs[:3]]
    again = run_phase(tmp_path, jobs, fns, {"progress": False}, workers=2, log=None, needs=needs)
    assert all(r.cached for r in again) and [r.root for r in again] == [r.root for r in runs]


@pytest.mark.slow  # end-to-end: a whole command or pipeline run
def test_the_pipeline_logs_stages_done_out_of_total_and_names_each_grid(tmp_path):
    lines = []
    reproduce(_tiny(), tmp_path, stages=Stages().mapping(), progress=False, log=lines.append)
    done = [line for line in lines if "stages done" in line]
    assert len(done) == 4 + 5  # sac, data, dt, bc; four avoid grids and one flee grid
    assert done[0].startswith("reproduce: 1/9 stages done (sac seed 0: ") and done[-1].startswith(
        "reproduce: 9/9 stages done"
    )
    assert any(line.startswith("eval dt vs flee, seed 0: running (eval-") for line in lines)
    assert any("(eval scripted vs avoid, seed 0: " in line for line in done)
    lines.clear()
    reproduce(_tiny(), tmp_path, stages=Stages().mapping(), progress=False, log=lines.append)
    assert "reproduce: 9/9 stages done (eval dt vs flee, seed 0: cached)" in lines


def test_the_schedule_estimate_replays_both_schedules(load_benchmark):
    """benchmarks/schedule_estimate.py: 3 seeds' stage 1 (10 s) and data (1 s) on 2 workers take 22 s level by
    level (seed 2's stage 1 alone, then the data stages) and 21 s as a graph (seeds 0 and 1's data beside it)."""
    est = load_benchmark("schedule_estimate")
    sac = [{"name": "sac", "key": f"s{i}", "seconds": 10.0, "seed": i, "inputs": []} for i in range(3)]
    data = [
        {"name": "data", "key": f"d{i}", "seconds": 1.0, "seed": i, "inputs": [f"s{i}"]} for i in range(3)
    ]
    grid = [{"name": "eval", "key": "e", "seconds": 5.0, "seed": 0, "inputs": ["d0"]}]
    assert est.estimate(sac + data + grid, 2) == {
        "training_levels_s": 22.0,
        "training_graph_s": 21.0,
        "eval_s": 5.0,
    }
    assert (
        est.estimate(sac + data, 3)["training_graph_s"]
        == est.estimate(sac + data, 3)["training_levels_s"]
        == 11.0
    )
