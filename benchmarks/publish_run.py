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
"""

from __future__ import annotations

import argparse
import filecmp
import json
import shutil
import sys
from pathlib import Path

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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", required=True, type=Path, help="the reproduce output directory")
    ap.add_argument("--out", required=True, type=Path, help="the results folder to write")
    ap.add_argument(
        "--no-weights", action="store_true", help="leave out the model weights (*.zip, *.safetensors)"
    )
    args = ap.parse_args(argv)
    try:
        files, folders = publish(args.run, args.out, not args.no_weights)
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
