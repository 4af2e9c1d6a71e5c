"""The committed models are findable: results/models/index.json lists each one, each folder has a model card
in the Hugging Face Hub's form, and the cards (or any other extra file) leave what the loaders verify alone."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import yaml

from mmots.registry import load_policy

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
INDEX = json.loads((RESULTS / "models" / "index.json").read_text())["models"]
FLIGHTS = json.loads((RESULTS / "models" / "index.json").read_text())["flights"]


def _front_matter(text: str) -> dict:
    assert text.startswith("---\n")
    return yaml.safe_load(text.split("---\n", 2)[1])


def test_the_index_lists_every_committed_model_folder():
    folders = sorted(p.name for p in (RESULTS / "models").iterdir() if p.is_dir())
    assert [e["name"] for e in INDEX] == folders


def test_index_and_cards_are_what_the_generator_writes_from_the_committed_results(
    load_benchmark, monkeypatch
):
    publish_run = load_benchmark("publish_run")
    monkeypatch.chdir(ROOT)
    entries = publish_run.model_index(Path("results"))
    assert entries == INDEX
    flights = publish_run.flight_index(Path("results"), entries)
    assert flights == FLIGHTS
    for e in entries:
        card = (RESULTS / "models" / e["name"] / "README.md").read_text()
        assert card == publish_run.model_card(e, [f for f in flights if f["wraps"] == e["name"]]), (
            f"{e['name']}: run python benchmarks/publish_run.py --cards results"
        )


@pytest.mark.parametrize("entry", INDEX, ids=lambda e: e["name"])
def test_each_entry_names_its_kind_seed_team_sizes_data_and_table2_cells(entry):
    name = entry["name"]
    assert entry["spec"] == f"{entry['kind']}:results/models/{name}"
    assert name.endswith(f"-seed{entry['pipeline_seed']}")
    assert entry["team_sizes"] == ([2, 3, 4] if entry["kind"] == "team" else [2])
    for d in entry["trained_on"]:
        if "folder" in d:  # the dataset's own manifest holds the same content hash
            manifest = json.loads((ROOT / d["folder"] / "manifest.json").read_text())
            assert manifest["content_sha256"] == d["content_sha256"]
    if entry["table2_column"] is not None:
        cells = {(c["evader"], c["capture_distance_m"], c["n_pursuers"]) for c in entry["cells"]}
        assert {(cd, n) for e, cd, n in cells if e == "avoid"} == {
            (cd, n) for cd in (6.0, 7.0, 8.0) for n in (2, 3, 4)
        }


def test_the_index_cells_are_the_cells_csv_rows_of_the_seed():
    import csv

    with open(RESULTS / "cells.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["policy"] == "dt-team" and r["pipeline_seed"] == "0"]
    entry = next(e for e in INDEX if e["name"] == "maidt-team-seed0")
    got = {
        (c["evader"], c["capture_distance_m"], c["n_pursuers"]): c["success_rate_pct"] for c in entry["cells"]
    }
    want = {
        (r["evader"], float(r["capture_distance_m"]), int(r["n_pursuers"])): round(
            100 * float(r["success_rate"]), 2
        )
        for r in rows
    }
    assert got == want


@pytest.mark.parametrize("entry", INDEX, ids=lambda e: e["name"])
def test_each_card_is_a_hub_model_card_with_metrics_and_the_command_that_measured_them(entry):
    from huggingface_hub import ModelCard

    path = RESULTS / "models" / entry["name"] / "README.md"
    meta = _front_matter(path.read_text())
    assert meta["library_name"] == "mmots" and "reinforcement-learning" in meta["tags"]
    for d in meta.get("datasets", []):
        assert (ROOT / d / "manifest.json").is_file()
    card = ModelCard.load(path)  # the Hub library parses model-index into its EvalResult objects
    results = card.data.eval_results or []
    flights = [f for f in FLIGHTS if f["wraps"] == entry["name"]]
    assert len(results) == len(entry["cells"]) + sum(len(f["cells"]) for f in flights)
    specs = [entry["spec"], *(f["spec"] for f in flights)]
    for r in results:
        assert r.metric_type == "success_rate" and 0 <= r.metric_value <= 100
        assert any(
            r.source_name.startswith(f"mmots evaluate --policy {s} --seed {entry['pipeline_seed']}")
            for s in specs
        )


def test_a_flight_around_a_model_is_listed_with_its_cells_and_shown_on_that_models_card(
    load_benchmark, monkeypatch, tmp_path
):
    import csv

    from huggingface_hub import ModelCard

    publish_run = load_benchmark("publish_run")
    results = tmp_path / "results"
    for name in ("maidt-team-seed0", "maidt-seed0"):
        shutil.copytree(RESULTS / "models" / name, results / "models" / name)
    with open(RESULTS / "cells.csv", newline="") as f:
        reader = csv.DictReader(f)
        fields, rows = reader.fieldnames, [r for r in reader if r["policy"] == "dt-team"]
    with open(results / "cells.csv", "w", newline="") as f:  # the same cells again under the flight's column
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows([*rows, *({**r, "policy": "guarded"} for r in rows)])
    spec = "radar:team:results/models/maidt-team-seed{seed}"
    monkeypatch.setitem(
        publish_run.FLIGHTS, "guarded", (spec, "maidt-team", "the team MAIDT behind a filter")
    )
    publish_run.write_model_cards(results)

    index = json.loads((results / "models" / "index.json").read_text())
    [flight] = [f for f in index["flights"] if f["table2_column"] == "guarded"]
    assert flight["name"] == "guarded-seed0" and flight["wraps"] == "maidt-team-seed0"
    assert flight["spec"] == spec.format(seed=0) and flight["table2_column"] == "guarded"
    seed0 = [r for r in rows if r["pipeline_seed"] == "0"]
    assert len(flight["cells"]) == len(seed0)
    card_path = results / "models" / "maidt-team-seed0" / "README.md"
    card = ModelCard.load(card_path)
    sources = {r.source_name for r in card.data.eval_results}
    assert f"mmots evaluate --policy {spec.format(seed=0)} --seed 0" in sources
    flown = [r for r in card.data.eval_results if spec.format(seed=0) in r.source_name]
    assert len(flown) == len(seed0)  # the flight's cells, beside the model's own
    assert f"## Flown as `guarded`: `--policy {spec.format(seed=0)}`" in card_path.read_text()
    assert "Flown as" not in (results / "models" / "maidt-seed0" / "README.md").read_text()


def test_the_generator_never_replaces_a_card_it_did_not_write(load_benchmark, tmp_path):
    publish_run = load_benchmark("publish_run")
    results = tmp_path / "results"
    shutil.copytree(RESULTS / "models" / "maidt-seed0", results / "models" / "maidt-seed0")
    (results / "models" / "maidt-seed0" / "README.md").write_text("# my own notes\n")
    with pytest.raises(ValueError, match="not written by this script"):
        publish_run.write_model_cards(results)
    assert (results / "models" / "maidt-seed0" / "README.md").read_text() == "# my own notes\n"


@pytest.mark.parametrize("name", ["sac-experts-seed0", "maidt-seed0", "bc-seed0", "maidt-team-seed0"])
def test_a_card_and_other_extra_files_in_a_model_folder_leave_loading_alone(name, tmp_path):
    spec = next(e["spec"] for e in INDEX if e["name"] == name)
    kind = spec.split(":", 1)[0]
    folder = tmp_path / name
    shutil.copytree(RESULTS / "models" / name, folder)
    assert (folder / "README.md").is_file()
    for sub in [folder, *(p for p in folder.iterdir() if p.is_dir())]:
        (sub / "NOTES.txt").write_text("a reader's notes\n")
    policy = load_policy(f"{kind}:{folder}")
    assert policy is not None
    # a tampered listed file is still refused: the extra files did not switch verification off
    listed = next(p for p in sorted(folder.rglob("*.json")) if p.name == "config.json")
    listed.write_text(listed.read_text() + " ")
    with pytest.raises(ValueError):
        load_policy(f"{kind}:{folder}")


def test_the_card_is_not_part_of_a_policy_folders_evaluate_key(tmp_path):
    from mmots.eval.grid import policy_files_key

    folder = tmp_path / "maidt-seed0"
    shutil.copytree(RESULTS / "models" / "maidt-seed0", folder)
    before = policy_files_key(f"dt:{folder}")
    (folder / "README.md").write_text("another card\n")
    assert policy_files_key(f"dt:{folder}") == before
