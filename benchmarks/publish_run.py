"""Copy a finished ``mmots reproduce`` run into a results folder that fits in git, under names a reader knows.

    python benchmarks/publish_run.py --run runs/full --out results [--no-weights]

What it writes (``<s>`` is the pipeline seed, read from each stage's ``stage.json``):

- ``OUT/table2.md``, ``table2.csv``, ``cells.csv``, ``layouts.csv`` (the ``--extra-layouts`` cells, when flown),
  ``run.json``, ``fig*.png``: the report, as the run wrote it;
- ``OUT/models/sac-experts-seed<s>/``: stage 1's best policy set π* (``best/``: one SB3 zip per pursuer, the
  observation normalization, its manifest), ``episodes.csv`` (Fig. 4), ``config.json``, ``manifest.json``;
- ``OUT/datasets/seed<s>/``: the offline dataset's ``manifest.json`` (recipe, file and content SHA-256: the Arrow
  table is regenerated bit-identically from it), its card ``README.md`` and ``dataset_info.json``;
- ``OUT/models/maidt-seed<s>/`` and ``OUT/models/bc-seed<s>/``: the paper-literal stage-2 models (weights,
  ``config.json``, ``train_config.json``, ``log_history.json`` (Fig. 5), loss curve, manifest);
- ``OUT/datasets/team-seed<s>/n<N>/``, ``OUT/models/maidt-team-seed<s>/``, ``OUT/models/bc-team-seed<s>/`` and
  ``OUT/models/bc10-team-seed<s>/`` (10 % BC): the default profile's tables and models of each team size ``N`` (``team:OUT/models/maidt-team-seed0``
  flies every cell with the model of its team size; the team's ``manifest.json``, which the loader checks, goes with it).

Every folder also gets its stage's ``stage.json`` (configuration, inputs' keys, seconds); its ``key`` is the
``<kind>-<key>`` directory that ``run.json`` lists. ``sac:OUT/models/sac-experts-seed0``,
``dt:OUT/models/maidt-seed0``, ``bc:OUT/models/bc-seed0`` and ``team:OUT/models/maidt-team-seed0`` load directly. Only the stages ``run.json`` lists
are published (a reused output directory may cache stages of other profiles).

Left out: the evaluation grids (``outcomes.jsonl``, ``cells.json``: ``mmots evaluate`` flies the published
models on the same seeded episodes again in minutes, and ``cells.csv`` holds every cell's metrics), stage 1's
``final/`` policies, replay buffers, checkpoints, TensorBoard logs, the Arrow files and pickled sample
episodes. ``--no-weights`` also leaves out the weights (``*.zip``, ``*.safetensors``): the folders then keep
what a figure is made from and how each model was trained, and no longer fly.

It never overwrites: a file that exists with other content stops the run before anything is copied
(publishing the same run twice is a no-op).

Then it writes ``OUT/models/index.json`` (every published model: its ``KIND:PATH`` spec, what it is, its
pipeline seed and team sizes, the dataset it was trained on, its cells of ``cells.csv`` under its Table 2
column) and a model card ``README.md`` in each model folder: YAML front matter in the Hugging Face Hub's form
(``library_name``, ``tags``, ``datasets``, ``model-index`` with the success rate of every cell and the
``mmots evaluate`` command that measured it), then what the model is and how to fly it. The loaders verify
only the files their manifest lists, so a card (or any other extra file) in a model folder changes nothing
they load. ``--cards OUT`` regenerates only the index and the cards of an existing results folder (a
``README.md`` the generator did not write is never replaced).

A flight that wraps a committed model and has no weights of its own (a safety layer around one, flown as its
own Table 2 column) is listed under ``flights`` in ``index.json`` (its spec, the model it wraps, its cells),
and the wrapped model's card shows its cells beside the model's own: one entry in :data:`FLIGHTS` each.
"""

from __future__ import annotations

import argparse
import csv
import filecmp
import json
import re
import shutil
import sys
from pathlib import Path
from typing import Any

REPORT = ("table2.md", "table2.csv", "cells.csv", "layouts.csv", "run.json")
#: per stage kind: the published folder (``{seed}`` = the pipeline seed) and the paths, relative to the
#: stage's artefact directory, worth committing
LAYOUT: dict[str, tuple[str, tuple[str, ...]]] = {
    "sac": ("models/sac-experts-seed{seed}", ("best", "episodes.csv", "config.json", "manifest.json")),
    "data": ("datasets/seed{seed}", ("manifest.json", "README.md", "dataset_info.json")),
    "dt": (
        "models/maidt-seed{seed}",
        (
            "config.json",
            "model.safetensors",
            "manifest.json",
            "train_config.json",
            "log_history.json",
            "loss_curve.png",
            ".mmots-output.json",  # the ownership record a team's manifest hashes with each member
        ),
    ),
}
LAYOUT["bc"] = ("models/bc-seed{seed}", LAYOUT["dt"][1])
#: the default profile's per-team-size stages (``team:DIR`` flies a team folder; ``n<N>/`` are dt:/bc: models)
TEAM_SIZES = (2, 3, 4)
LAYOUT["team_data"] = (
    "datasets/team-seed{seed}",
    tuple(f"n{n}/{f}" for n in TEAM_SIZES for f in LAYOUT["data"][1]),
)
LAYOUT["team_dt"] = (
    "models/maidt-team-seed{seed}",
    ("team.json", "manifest.json", *(f"n{n}/{f}" for n in TEAM_SIZES for f in LAYOUT["dt"][1])),
)
LAYOUT["team_bc"] = ("models/bc-team-seed{seed}", LAYOUT["team_dt"][1])
LAYOUT["team_bc10"] = ("models/bc10-team-seed{seed}", LAYOUT["team_dt"][1])
WEIGHTS = (".zip", ".safetensors")


def plan(run: Path, weights: bool = True) -> tuple[list[tuple[Path, Path]], dict[str, str]]:
    """The ``(source, destination relative to OUT)`` file pairs that publishing ``run`` copies, and the
    published folder of every stage (``{"models/maidt-seed0": "dt-dbb011e431eb", ...}``)."""
    if not (run / "run.json").is_file():
        raise ValueError(f"run: {run} has no run.json (is the reproduce run finished?)")
    pairs: list[tuple[Path, Path]] = []

    def add(src: Path, dst: Path) -> None:
        files = sorted(p for p in src.rglob("*") if p.is_file()) if src.is_dir() else [src]
        for f in files:
            if weights or f.suffix not in WEIGHTS:
                pairs.append((f, dst / f.relative_to(src) if src.is_dir() else dst))

    for name in REPORT:
        if (run / name).is_file():
            add(run / name, Path(name))
    for fig in sorted(run.glob("fig*.png")):
        add(fig, Path(fig.name))
    folders: dict[str, str] = {}
    listed = [s["dir"] for s in json.loads((run / "run.json").read_text()).get("stages", [])]
    for name in listed:
        stage = run / "stages" / name
        kind = name.split("-", 1)[0]
        if kind not in LAYOUT:
            continue
        meta_file = stage / "stage.json"
        if not meta_file.is_file():
            raise ValueError(f"run: {stage} is listed in run.json but has no stage.json")
        meta = json.loads(meta_file.read_text())
        folder, keep = LAYOUT[kind]
        dest = folder.format(seed=int(meta["config"]["seed"]))
        if dest in folders:
            raise ValueError(f"run: stages {folders[dest]} and {name} both publish to {dest}")
        folders[dest] = name
        add(meta_file, Path(dest) / "stage.json")
        for rel in keep:
            if (stage / meta["artefact"] / rel).exists():
                add(stage / meta["artefact"] / rel, Path(dest) / rel)
    return pairs, folders


def publish(run: Path, out: Path, weights: bool = True) -> tuple[list[Path], dict[str, str]]:
    """Copy the report and the small stage artefacts of ``run`` into ``out``; returns the published files and
    the published folder of every stage (see :func:`plan`)."""
    pairs, folders = plan(run, weights)
    clash = [
        str(out / dst)
        for src, dst in pairs
        if (out / dst).exists() and not filecmp.cmp(src, out / dst, False)
    ]
    if clash:
        raise ValueError(
            f"out: {len(clash)} file(s) exist with other content, e.g. {clash[0]} (not overwritten)"
        )
    written = []
    for src, dst in pairs:
        (out / dst).parent.mkdir(parents=True, exist_ok=True)
        if not (out / dst).exists():
            shutil.copy2(src, out / dst)
        written.append(out / dst)
    return written, folders


#: per published model folder prefix: the policy kind that flies it, its column in table2.csv/cells.csv
#: (``None``: not a Table 2 column), tags and a one-line description
MODEL_KINDS: dict[str, tuple[str, str | None, tuple[str, ...], str]] = {
    "sac-experts": (
        "sac",
        "sac",
        ("sac", "stable-baselines3", "online-rl"),
        "stage 1's best SAC policy set (π*, MAISAC): one stable-baselines3 SAC per pursuer, trained in "
        "lock-step in the paper's 2-vs-2 training game",
    ),
    "maidt": (
        "dt",
        "dt",
        ("decision-transformer", "offline-rl", "transformers"),
        "the paper-literal MAIDT: one Decision Transformer (GPT-2 blocks) per pursuer, trained on stage 1's "
        "2-vs-2 training data, flown by teams of 2, 3 and 4",
    ),
    "bc": (
        "bc",
        None,
        ("behavior-cloning", "offline-rl", "transformers"),
        "behaviour cloning on stage 1's 2-vs-2 training data (the Decision Transformer network without "
        "return conditioning)",
    ),
    "maidt-team": (
        "team",
        "dt-team",
        ("decision-transformer", "offline-rl", "transformers"),
        "the default MAIDT: one Decision Transformer per team size, each trained on π*'s games of that "
        "team size (team:DIR flies every cell with the model of its team size)",
    ),
    "bc-team": (
        "team",
        "bc-team",
        ("behavior-cloning", "offline-rl", "transformers"),
        "behaviour cloning per team size on the same tables as the default MAIDT",
    ),
    "bc10-team": (
        "team",
        "bc10-team",
        ("behavior-cloning", "offline-rl", "transformers"),
        "10 % behaviour cloning per team size: BC on the 10 % highest-return trajectories of each table",
    ),
}
#: flights without weights of their own that wrap a published model, per Table 2 column (in ``cells.csv``):
#: ``(the spec that flies it, with {seed} for the pipeline seed, the model folder prefix it wraps (a key of
#: MODEL_KINDS), a one-line description)``. An entry such as ``"default": ("default:{seed}", "maidt-team",
#: "the shipped flight: the default MAIDT behind the radar safety filter")`` lists ``default:0`` .. under
#: ``flights`` in index.json and puts its cells on the card of ``maidt-team-seed<s>``; a column with no rows
#: in ``cells.csv`` is listed with no cells.
FLIGHTS: dict[str, tuple[str, str, str]] = {
    "default": (
        "default:{seed}",
        "maidt-team",
        "the shipped flight: the team MAIDT behind the radar safety filter with memory and corner guards (mmots.eval.default_flight)",
    ),
}
CARD_MARK = "<!-- model card generated by benchmarks/publish_run.py: regenerate it, do not edit it -->"
COMMON_TAGS = ("reinforcement-learning", "multi-agent", "pursuit-evasion", "uav", "pettingzoo", "mmots")


def _read_json(path: Path) -> Any:
    return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else None


def _dataset_folders(results: Path) -> dict[str, str]:
    """``{content_sha256: "datasets/..."}`` of the published datasets."""
    out = {}
    for m in sorted((results / "datasets").glob("**/manifest.json")):
        sha = (_read_json(m) or {}).get("content_sha256")
        if sha:
            out[sha] = f"{results.resolve().name}/{m.parent.relative_to(results).as_posix()}"
    return out


def _trained_on(folder: Path, results: Path, by_sha: dict[str, str]) -> list[dict[str, Any]]:
    """The datasets (content SHA-256 and published folder) the models of ``folder`` were trained on."""
    subs = [folder / f"n{n}" for n in TEAM_SIZES if (folder / f"n{n}").is_dir()] or [folder]
    out = []
    for sub in subs:
        d = (_read_json(sub / "manifest.json") or {}).get("dataset") or {}
        sha = d.get("content_sha256")
        if sha:
            out.append({"content_sha256": sha, "folder": by_sha.get(sha)})
    return out


def _cells(results: Path, column: str | None, seed: int) -> list[dict[str, Any]]:
    """The model's cells of ``cells.csv`` (its Table 2 column, its pipeline seed), numbers in %."""
    path = results / "cells.csv"
    if column is None or not path.is_file():
        return []
    out = []
    with open(path, newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            if row["policy"] != column or int(row["pipeline_seed"]) != seed:
                continue
            out.append(
                {
                    "evader": row["evader"],
                    "start": row["start"],
                    "capture_distance_m": float(row["capture_distance_m"]),
                    "n_pursuers": int(row["n_pursuers"]),
                    "episodes": int(row["episodes"]),
                    "success_rate_pct": round(100 * float(row["success_rate"]), 2),
                    "wilson_low_pct": round(100 * float(row["wilson_low"]), 2),
                    "wilson_high_pct": round(100 * float(row["wilson_high"]), 2),
                    "episodes_losing_a_pursuer_pct": round(100 * float(row["collision_rate"]), 2),
                }
            )
    return out


def evaluate_command(spec: str, seed: int, evader: str = "avoid") -> str:
    """The ``mmots evaluate`` command that flies ``spec`` on the Table 2 episodes of pipeline seed ``seed``."""
    extra = "" if evader == "avoid" else f" --evader {evader}"
    return f"mmots evaluate --policy {spec} --seed {seed}{extra}"


def model_index(results: Path) -> list[dict[str, Any]]:
    """One entry per published model folder of ``results/models`` (see the module docstring)."""
    by_sha = _dataset_folders(results)
    entries = []
    for folder in sorted(p for p in (results / "models").iterdir() if p.is_dir()):
        m = re.fullmatch(r"(?P<prefix>.+)-seed(?P<seed>\d+)", folder.name)
        if m is None or m["prefix"] not in MODEL_KINDS:
            continue
        kind, column, _, what = MODEL_KINDS[m["prefix"]]
        seed = int(m["seed"])
        stage = _read_json(folder / "stage.json") or {}
        team = _read_json(folder / "team.json")
        if team is not None:
            sizes = [int(n) for n in team["team_sizes"]]
        elif kind == "sac":
            sizes = list((_read_json(folder / "manifest.json") or {}).get("learners", []))
            sizes = [len(sizes)] if sizes else [2]
        else:
            sizes = [2]  # trained on stage 1's 2-vs-2 data
        path = f"{results.resolve().name}/models/{folder.name}"
        entries.append(
            {
                "name": folder.name,
                "spec": f"{kind}:{path}",
                "kind": kind,
                "what": what,
                "pipeline_seed": seed,
                "team_sizes": sizes,
                "stage": stage.get("stage"),
                "stage_key": stage.get("key"),
                "trained_on": _trained_on(folder, results, by_sha)
                if kind != "sac"
                else [{"environment": "pursuit_evasion_v0, train mode (2 pursuers vs 2 static evaders)"}],
                "table2_column": column,
                "cells": _cells(results, column, seed),
                "card": f"{path}/README.md",
            }
        )
    return entries


def _yaml_str(text: str) -> str:
    return json.dumps(text, ensure_ascii=False)  # a JSON string is a YAML double-quoted scalar


def flight_index(results: Path, models: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One entry per flight of :data:`FLIGHTS` and published model it wraps (see the module docstring)."""
    entries = []
    for column, (template, prefix, what) in FLIGHTS.items():
        for model in models:
            if model["name"].rsplit("-seed", 1)[0] != prefix:
                continue
            seed = model["pipeline_seed"]
            entries.append(
                {
                    "name": f"{column}-seed{seed}",
                    "spec": template.format(seed=seed),
                    "what": what,
                    "wraps": model["name"],
                    "wraps_spec": model["spec"],
                    "pipeline_seed": seed,
                    "table2_column": column,
                    "cells": _cells(results, column, seed),
                }
            )
    return entries


def _by_evader(cells: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list[dict[str, Any]]] = {}
    for c in cells:
        out.setdefault(c["evader"], []).append(c)
    return out


def _model_index_results(entry: dict[str, Any], flown_as: str | None = None) -> list[str]:
    """The ``model-index`` results (YAML lines) of ``entry``'s cells, one per evader."""
    lines = []
    task = "multi-UAV pursuit-evasion (Table 2 grid)"
    if flown_as is not None:
        task += f", flown as {flown_as}"
    for evader, cells in _by_evader(entry["cells"]).items():
        cmd = evaluate_command(entry["spec"], entry["pipeline_seed"], evader)
        lines += [
            "  - task:",
            "      type: reinforcement-learning",
            f"      name: {task}",
            "    dataset:",
            "      type: mmots-table2-protocol",
            "      name: " + _yaml_str(f"{evader} evader, {cells[0]['start']} starts, seeded episodes"),
            "      config: " + _yaml_str(f"protocol seed {entry['pipeline_seed']}"),
            "    metrics:",
        ]
        for c in cells:
            cell = f"{c['capture_distance_m']:g} m x {c['n_pursuers']} pursuers"
            lines += [
                "    - type: success_rate",
                "      name: " + _yaml_str(f"success rate (%), {cell}, {c['episodes']} episodes"),
                f"      value: {c['success_rate_pct']}",
                "      verified: false",
            ]
        lines += ["    source:", f"      name: {_yaml_str(cmd)}", "      url: results/cells.csv"]
    return lines


def _cells_table(entry: dict[str, Any]) -> list[str]:
    """The Markdown table of ``entry``'s cells and the commands that measured them."""
    lines = [
        "| evader | capture distance (m) | pursuers | success (%) [Wilson 95 %] | episodes losing a pursuer (%) |",
        "|---|---|---|---|---|",
    ]
    for c in entry["cells"]:
        lines.append(
            f"| {c['evader']} | {c['capture_distance_m']:g} | {c['n_pursuers']} | {c['success_rate_pct']:.1f} "
            f"[{c['wilson_low_pct']:.1f}, {c['wilson_high_pct']:.1f}] | {c['episodes_losing_a_pursuer_pct']:.1f} |"
        )
    lines += ["", "Measured by (each evader's row):", ""]
    lines += [
        f"    {evaluate_command(entry['spec'], entry['pipeline_seed'], e)}"
        for e in _by_evader(entry["cells"])
    ]
    return lines


def model_card(entry: dict[str, Any], flights: list[dict[str, Any]] | None = None) -> str:
    """The ``README.md`` of one model folder (Hugging Face Hub model-card form); ``flights``: the entries of
    :func:`flight_index` that wrap this model."""
    flights = flights or []
    prefix = entry["name"].rsplit("-seed", 1)[0]
    tags = [*COMMON_TAGS, *MODEL_KINDS[prefix][2]]
    datasets = [d["folder"] for d in entry["trained_on"] if d.get("folder")]
    lines = ["---", "library_name: mmots", "license: mit", "tags:"]
    lines += [f"- {t}" for t in tags]
    if datasets:
        lines += ["datasets:", *(f"- {_yaml_str(d)}" for d in datasets)]
    results = _model_index_results(entry)
    for f in flights:
        results += _model_index_results(f, flown_as=f["table2_column"])
    if results:
        lines += ["model-index:", f"- name: {entry['name']}", "  results:", *results]
    lines += [
        "---",
        "",
        CARD_MARK,
        "",
        f"# {entry['name']}",
        "",
        f"{entry['what'][0].upper()}{entry['what'][1:]}.",
    ]
    lines += [
        "",
        f"- fly it: `--policy {entry['spec']}` (`mmots.load_policy({entry['spec']!r})` in Python)",
        f"- pipeline seed {entry['pipeline_seed']}; team sizes of its models: "
        + ", ".join(str(n) for n in entry["team_sizes"]),
        f"- made by the `{entry['stage']}` stage of `mmots reproduce --profile full` (stage key "
        f"`{entry['stage_key']}`, `stage.json`)",
    ]
    for d in entry["trained_on"]:
        if "environment" in d:
            lines.append(f"- trained online in {d['environment']}")
        else:
            where = f"`{d['folder']}`" if d.get("folder") else "a dataset not published here"
            lines.append(f"- trained on {where} (content SHA-256 `{d['content_sha256'][:16]}…`)")
    if entry["cells"]:
        lines += [
            "",
            f"## Table 2 cells (column `{entry['table2_column']}` of `results/table2.csv`, this seed)",
            "",
            *_cells_table(entry),
        ]
    elif not flights:
        lines += ["", "No Table 2 column flies this model (`results/models/index.json`)."]
    for f in flights:
        lines += [
            "",
            f"## Flown as `{f['table2_column']}`: `--policy {f['spec']}`",
            "",
            f"{f['what'][0].upper()}{f['what'][1:]}, around this model (no weights of its own).",
        ]
        if f["cells"]:
            lines += [
                "",
                f"Its cells (column `{f['table2_column']}` of `results/table2.csv`, this seed):",
                "",
            ]
            lines += _cells_table(f)
        else:
            lines += ["", "No cells of it in `results/cells.csv` yet."]
    lines += [
        "",
        "Loading verifies every file this folder's manifest lists by SHA-256 and never unpickles; this card is "
        "no part of what is flown.",
        "",
    ]
    return "\n".join(lines)


def write_model_cards(results: Path) -> list[Path]:
    """Write ``results/models/index.json`` and every model folder's card; returns the files written. A
    ``README.md`` that this generator did not write stops it before anything is written."""
    entries = model_index(results)
    flights = flight_index(results, entries)
    cards = {
        results / "models" / e["name"] / "README.md": model_card(
            e, [f for f in flights if f["wraps"] == e["name"]]
        )
        for e in entries
    }
    foreign = [p for p in cards if p.is_file() and CARD_MARK not in p.read_text(encoding="utf-8")]
    if foreign:
        raise ValueError(f"out: {foreign[0]} was not written by this script (not replaced)")
    written = []
    for path, text in cards.items():
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")
        written.append(path)
    index = results / "models" / "index.json"
    text = json.dumps({"models": entries, "flights": flights}, indent=2, ensure_ascii=False) + "\n"
    if not index.is_file() or index.read_text(encoding="utf-8") != text:
        index.write_text(text, encoding="utf-8")
    written.append(index)
    return written


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, help="the reproduce output directory")
    ap.add_argument("--out", type=Path, help="the results folder to write")
    ap.add_argument(
        "--no-weights", action="store_true", help="leave out the model weights (*.zip, *.safetensors)"
    )
    ap.add_argument(
        "--cards", type=Path, metavar="RESULTS", help="only (re)write models/index.json and the model cards"
    )
    args = ap.parse_args(argv)
    if args.cards is not None:
        try:
            written = write_model_cards(args.cards)
        except ValueError as exc:
            print(f"publish_run: {exc}", file=sys.stderr)
            return 2
        print(f"publish_run: {len(written) - 1} model cards and {written[-1]}")
        return 0
    if args.run is None or args.out is None:
        ap.error("give --run RUN --out RESULTS (or --cards RESULTS)")
    try:
        files, folders = publish(args.run, args.out, not args.no_weights)
        files += write_model_cards(args.out)
    except ValueError as exc:
        print(f"publish_run: {exc}", file=sys.stderr)
        return 2
    for dest, stage in sorted(folders.items()):
        print(f"publish_run: {dest} <- stages/{stage}")
    size = sum(p.stat().st_size for p in files)
    print(f"publish_run: {len(files)} files, {size / 1e6:.1f} MB -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
