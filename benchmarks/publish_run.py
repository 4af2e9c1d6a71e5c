"""Copy a finished ``mmots reproduce`` run into a results folder that fits in git.

    python benchmarks/publish_run.py --run runs/full --out results [--stages-out results/full_run]

It copies the report (``table2.md``, ``table2.csv``, ``cells.csv``, ``run.json``, the figures) and, for every
stage under ``RUN/stages``, its ``stage.json`` plus the small artefacts a reader needs to check or reuse the
run: the stage-1 experts (``best/`` and ``final/`` SAC zips, ``episodes.csv``, ``config.json``), the dataset's
manifest and card (the Arrow data itself is regenerated bit-identically from them: its content hash is in the
manifest), the stage-2 models (weights, ``config.json``, ``log_history.json``, loss curve) and every
evaluation grid's ``cells.json``, ``cells.csv`` and ``outcomes.jsonl``. Left out: replay buffers,
checkpoints, TensorBoard logs, the Arrow files and pickled sample episodes.
Copied stage folders keep their names, so ``sac:OUT/stages/sac-…/run``, ``dt:OUT/stages/dt-…/model`` and
``bc:…`` load directly.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

REPORT = ("table2.md", "table2.csv", "cells.csv", "run.json")
#: per stage kind, the paths (relative to the stage folder) worth committing
KEEP = {
    "sac": ("run/best", "run/final", "run/episodes.csv", "run/config.json", "run/manifest.json"),
    "data": ("dataset/manifest.json", "dataset/README.md", "dataset/dataset_info.json"),
    "dt": (
        "model/config.json",
        "model/model.safetensors",
        "model/manifest.json",
        "model/train_config.json",
        "model/log_history.json",
        "model/loss_curve.png",
    ),
    "eval": ("cells.json", "cells.csv", "outcomes.jsonl"),
}
KEEP["bc"] = KEEP["dt"]


def publish(run: Path, out: Path, stages_out: Path | None = None) -> list[Path]:
    """Copy the report of ``run`` into ``out`` and its small stage artefacts into ``stages_out``
    (default ``out/stages``); returns the files written."""
    stages_out = out / "stages" if stages_out is None else stages_out
    if not (run / "run.json").is_file():
        raise ValueError(f"run: {run} has no run.json (is the reproduce run finished?)")
    written: list[Path] = []

    def copy(src: Path, dst: Path) -> None:
        dst.parent.mkdir(parents=True, exist_ok=True)
        if src.is_dir():
            shutil.copytree(src, dst, dirs_exist_ok=True)
            written.extend(p for p in dst.rglob("*") if p.is_file())
        else:
            shutil.copy2(src, dst)
            written.append(dst)

    for name in REPORT:
        if (run / name).is_file():
            copy(run / name, out / name)
    for fig in sorted(run.glob("fig*.png")):
        copy(fig, out / fig.name)
    for stage in sorted((run / "stages").iterdir()):
        kind = stage.name.split("-", 1)[0]
        if not stage.is_dir() or stage.name.endswith(".partial") or kind not in KEEP:
            continue
        copy(stage / "stage.json", stages_out / stage.name / "stage.json")
        for rel in KEEP[kind]:
            if (stage / rel).exists():
                copy(stage / rel, stages_out / stage.name / rel)
    return written


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", required=True, type=Path, help="the reproduce output directory")
    ap.add_argument("--out", required=True, type=Path, help="the results folder to write")
    ap.add_argument("--stages-out", type=Path, default=None, help="where the stage artefacts go (OUT/stages)")
    args = ap.parse_args(argv)
    try:
        files = publish(args.run, args.out, args.stages_out)
    except ValueError as exc:
        print(f"publish_run: {exc}", file=sys.stderr)
        return 2
    size = sum(p.stat().st_size for p in files)
    print(f"publish_run: {len(files)} files, {size / 1e6:.1f} MB -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
