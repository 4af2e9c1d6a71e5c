"""The smoke profile end to end with the real stages (part of the default suite, so CI runs it)."""

import csv
import json

import pytest
from PIL import Image

from mmots.eval.tables import LOSSES_TITLE
from mmots.pipeline import get_profile, reproduce

FIGURES = ("fig4_sac_returns", "fig5_dt_loss", "fig6_trajectory", "fig7_per_uav_returns", "fig8_success_rate")


@pytest.mark.slow  # end-to-end: a whole command or pipeline run
def test_smoke_profile_writes_table2_every_figure_and_resumes_from_cache(tmp_path, load_benchmark):
    profile = get_profile("smoke")
    first = reproduce(profile, tmp_path, progress=False, log=None)

    with open(tmp_path / "table2.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    cells = len(profile.capture_distances_m) * len(profile.n_pursuers)
    assert len(rows) == cells * (1 + len(profile.extra_evaders))
    assert [r["evader"] for r in rows[:cells]] == ["avoid"] * cells
    for policy in profile.policies:
        assert all(r[f"{policy}_episodes"] == str(profile.episodes) for r in rows[:cells]), policy
    success, losses = (tmp_path / "table2.md").read_text().split(LOSSES_TITLE)
    assert sum(line.startswith("| avoid") for line in success.splitlines()) == cells
    assert sum(line.startswith("| avoid") for line in losses.splitlines()) == cells  # one losses row per cell
    for name in FIGURES:
        with Image.open(tmp_path / f"{name}.png") as im:
            im.verify()
            assert im.format == "PNG", name
    run = json.loads((tmp_path / "run.json").read_text())
    assert {s["stage"] for s in run["stages"]} == {
        "sac",
        "data",
        "dt",
        "team_data",
        "team_dt",
        "team_bc",
        "team_bc10",
        "eval",
    }
    assert not any(s.cached for s in first.stages)

    again = reproduce(profile, tmp_path, progress=False, log=None)
    assert all(s.cached for s in again.stages)  # nothing is recomputed
    assert json.dumps(again.rows) == json.dumps(first.rows)  # NaN-aware

    # benchmarks/publish_run.py keeps the report and the small artefacts under semantic names; models still fly
    from mmots.registry import load_policy
    from mmots.rollout import run_episodes

    publish_run = load_benchmark("publish_run")
    out = tmp_path / "published"
    assert publish_run.main(["--run", str(tmp_path), "--out", str(out)]) == 0
    assert (out / "table2.md").read_text() == (tmp_path / "table2.md").read_text()
    assert all((out / f"{name}.png").is_file() for name in FIGURES)
    assert not list(out.rglob("*.arrow")) and not list(out.rglob("checkpoints"))
    assert not list(out.rglob("outcomes.jsonl")) and not (out / "stages").exists()
    (seed,) = profile.seeds
    assert json.loads((out / f"datasets/seed{seed}/manifest.json").read_text())["content_sha256"]
    arena = profile.grid(seed).protocol.arena_config(profile.capture_distances_m[0], profile.n_pursuers[0])
    for kind, folder in (
        ("dt", "maidt"),
        ("team", "maidt-team"),
        ("team", "bc-team"),
        ("team", "bc10-team"),
        ("sac", "sac-experts"),
    ):
        model = out / "models" / f"{folder}-seed{seed}"
        assert json.loads((model / "stage.json").read_text())["config"]["seed"] == seed
        if kind == "team":  # the team's manifest goes with it, so the loader still checks what it flies
            assert json.loads((model / "manifest.json").read_text())["kind"] == "mmots.team"
        (record,) = run_episodes(arena.replace(max_steps=5), load_policy(f"{kind}:{model}"), seeds=[0])
        assert record.length <= 5
        assert (model / "README.md").read_text().startswith("---\nlibrary_name: mmots\n")  # its model card
    index = json.loads((out / "models" / "index.json").read_text())["models"]
    assert sorted(e["name"] for e in index) == sorted(
        p.name for p in (out / "models").iterdir() if p.is_dir()
    )
    assert publish_run.main(["--run", str(tmp_path), "--out", str(out)]) == 0  # the same run again: a no-op
    (out / "table2.md").write_text("edited")
    assert publish_run.main(["--run", str(tmp_path), "--out", str(out)]) == 2  # never overwrites
    bare = tmp_path / "bare"
    assert publish_run.main(["--run", str(tmp_path), "--out", str(bare), "--no-weights"]) == 0
    assert not list(bare.rglob("*.zip")) and not list(bare.rglob("*.safetensors"))
    assert (bare / f"models/sac-experts-seed{seed}/episodes.csv").is_file()
    assert publish_run.main(["--run", str(tmp_path / "nothing"), "--out", str(out)]) == 2


@pytest.mark.slow  # end-to-end: a whole command or pipeline run
def test_shared_target_ablation_trains_stage1_with_one_evader_and_evaluates_the_same_grid(
    tmp_path, load_benchmark
):
    mod = load_benchmark("results/ablation_shared_target/ablation_shared_target")
    prof = mod.shared_target_profile("smoke", (0,))
    base = get_profile("smoke")
    assert prof.grid(0).to_dict() == base.grid(0).to_dict()  # the same evaluation episodes
    assert prof.dt == base.dt and prof.data == base.data

    assert mod.main(["--base", "smoke", "--seeds", "0", "--out", str(tmp_path), "--quiet"]) == 0
    (sac,) = (p for p in (tmp_path / "stages").glob("sac-*") if p.is_dir())  # not the stage's .lock
    assert json.loads((sac / "run" / "config.json").read_text())["arena"]["n_evaders"] == 1
    (data,) = (p for p in (tmp_path / "stages").glob("data-*") if p.is_dir())
    assert json.loads((data / "dataset" / "manifest.json").read_text())["config"]["env"]["n_evaders"] == 1
    with open(tmp_path / "table2.csv", newline="") as f:
        head = next(csv.reader(f))
    assert "dt_mean_pct" in head and "sac_mean_pct" in head and "bc_mean_pct" not in head
    assert mod.main(["--base", "nope", "--out", str(tmp_path)]) == 2


def test_publish_run_copies_the_cluttered_cells_when_the_run_flew_them(tmp_path, load_benchmark):
    publish_run = load_benchmark("publish_run")
    run = tmp_path / "run"
    run.mkdir()
    (run / "run.json").write_text('{"stages": []}')
    (run / "table2.md").write_text("| table |")
    (run / "layouts.csv").write_text("layout,policy\ncluttered,dt-team\n")
    pairs, _ = publish_run.plan(run)
    assert sorted(str(dst) for _, dst in pairs) == ["layouts.csv", "run.json", "table2.md"]
