"""``benchmarks/perf.py --add``: a long section measured by its own script goes into perf.json beside the rest."""

from __future__ import annotations

import json

import pytest


def test_a_section_measured_alone_is_merged_with_its_own_command(tmp_path, load_benchmark):
    perf = load_benchmark("perf")
    out = tmp_path / "perf.json"
    earlier = {"meta": {"sections": {"arena": {"command": "python benchmarks/perf.py --sections arena"}}}}
    out.write_text(json.dumps({"results": {"batched_steps_per_s_5uav_n1": 8769.0}, **earlier}))
    alone = tmp_path / "stage.json"
    alone.write_text(
        json.dumps(
            {
                "eval_stage_command": "python benchmarks/perf_eval_stage.py --seed 0 --out stage.json",
                "eval_stage_commit": "abc1234",
                "eval_stage_speedup_cpu": 2.4,
                "eval_stage_load_start": 3.0,
            }
        )
    )
    assert perf.main(["--add", f"eval_stage={alone}", "--out", str(out)]) == 0
    got = json.loads(out.read_text())
    assert got["results"]["batched_steps_per_s_5uav_n1"] == 8769.0  # the other sections are kept
    assert got["results"]["eval_stage_speedup_cpu"] == 2.4 and got["targets"]["eval_stage_speedup_cpu"] == 2.0
    entry = got["meta"]["sections"]["eval_stage"]
    assert (
        entry["command"].startswith("python benchmarks/perf_eval_stage.py") and entry["commit"] == "abc1234"
    )
    assert "arena" in got["meta"]["sections"]


@pytest.mark.parametrize("spec", ["arena=x.json", "eval_stage", "eval_stage=missing.json"])
def test_a_bad_add_is_refused_in_one_line(spec, tmp_path, load_benchmark):
    perf = load_benchmark("perf")
    with pytest.raises(SystemExit, match="--add"):
        perf.main(["--add", spec, "--out", str(tmp_path / "perf.json")])
