"""Speed of mmots against its peers, section by section; prints a table and writes JSON.

    python benchmarks/perf.py [--quick] [--sections env,arena,grid,marl,dt,cli,shared] [--out results/perf.json]
                              [--merge] [--add SECTION=FILE.json]

Each section lives in its own module (``perf_env.py``, ``perf_arena.py``, ``perf_grid.py``, ``perf_marl.py``,
``perf_dt.py``, ``perf_cli.py``, ``perf_shared.py``, ``perf_eval_stage.py``) with a ``run(quick) -> dict``
function, and compares
against a peer measured in the same run (pymunk segment queries, VMAS, the commit before the batched arena
and the transformers forward, a lone SB3 SAC, a plain DecisionTransformerModel loop). Timings are medians
over repeats; the machine is shared, so compare the ratios, not the absolute numbers, across runs. The JSON
holds the results, the targets, and the facts of the run: the command, the commit, the machine, the
library versions and the load before and after; ``meta.sections`` has the command, commit, time and load of
the run each section's numbers come from. ``--merge`` keeps the other sections of an existing ``--out``
file (their numbers and their ``meta.sections`` entries) and replaces only the sections run.

``eval_stage`` (one seed's whole evaluation stage of the full profile, this tree against the commit before
the batched arena: about an hour of two cores) is not in the default list; name it in ``--sections``, or run
``perf_eval_stage.py --out FILE`` alone and merge its JSON with ``--add eval_stage=FILE`` (implies
``--merge``; the section's entry in ``meta.sections`` then names that script's command, commit and load).
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

SECTIONS = ("env", "arena", "grid", "marl", "dt", "cli", "shared")
#: sections run only when named (long)
EXTRA_SECTIONS = ("eval_stage",)
TARGETS = {  # the performance budgets of the project (README speed table), as (key, minimum)
    "env_steps_per_s_5uav_game": 5000.0,
    "lidar_speedup": 3.0,
    "manager_overhead_ratio": 0.95,
    "dt_train_speed_ratio": 1.0,
    # the batched arena (5 UAVs, 24 beams); at least VMAS's rate at every N <= 256
    "batched_steps_per_s_5uav_n1": 7500.0,
    "batched_steps_per_s_5uav_n64": 15000.0,
    "batched_steps_per_s_5uav_n256": 15000.0,
    "batched_vs_vmas_n1": 1.0,
    "batched_vs_vmas_n16": 1.0,
    "batched_vs_vmas_n64": 1.0,
    "batched_vs_vmas_n256": 1.0,
    # the evaluation grid at least twice as fast as before the batched arena (section grid)
    "grid_scripted_speedup_cpu": 2.0,
    "grid_dt_speedup_cpu": 2.0,
    # the full profile's evaluation stage (one seed, all 16 grids) at least twice as fast
    "eval_stage_speedup_cpu": 2.0,
}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer repeats (a smoke check, not a measurement)")
    p.add_argument("--sections", default=",".join(SECTIONS), help="comma-separated: " + ",".join(SECTIONS))
    p.add_argument("--out", default="results/perf.json", help="JSON output path")
    p.add_argument("--merge", action="store_true", help="keep the other sections of an existing --out file")
    p.add_argument(
        "--add",
        action="append",
        default=[],
        metavar="SECTION=FILE",
        help="merge a section measured by its own script (its --out JSON) instead of running it",
    )
    args = p.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from mmots.util import atomic_write_text, library_versions, set_torch_threads

    set_torch_threads(1)
    load_before = os.getloadavg()
    started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    results: dict[str, Any] = {}  # numbers, and a few notes and nested tables (the dt section's)
    timing: dict[str, float] = {}
    names = [name.strip() for name in args.sections.split(",")] if not args.add else []
    for name in names:
        if name not in SECTIONS + EXTRA_SECTIONS:
            raise SystemExit(f"--sections: unknown section {name!r}; expected {SECTIONS + EXTRA_SECTIONS}")
    added = [_added(spec) for spec in args.add]
    command = " ".join(["python", "benchmarks/perf.py", *sys.argv[1:]])
    commit = _commit()
    sections: dict[str, Any] = {}
    for name in names:
        mod = importlib.import_module(f"perf_{name}")
        section_load = os.getloadavg()
        t0 = time.perf_counter()
        results.update(mod.run(quick=args.quick))
        timing[name] = time.perf_counter() - t0
        sections[name] = {
            "command": command,
            "commit": commit,
            "started_utc": started,
            "seconds": timing[name],
            "load_average_before": section_load,
            "load_average_after": os.getloadavg(),
        }
    for name, numbers, entry in added:
        results.update(numbers)
        sections[name] = entry
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if (args.merge or added) and out.is_file():
        results, sections = _merged(json.loads(out.read_text(encoding="utf-8")), results, sections)
    meta = {
        "command": command,
        "commit": commit,
        "started_utc": started,
        "machine": platform.platform(),
        "processor": _cpu_model(),
        "cpus": os.cpu_count(),
        "libraries": {**library_versions(), "vmas": _version("vmas")},
        "quick": args.quick,
        "section_seconds": timing,
        "load_average_before": load_before,
        "load_average_after": os.getloadavg(),
        "clock": "rates: medians of process CPU time over repeats; grid: medians over rounds, wall and CPU",
        "sections": sections,
    }
    # insertion order kept (the sections in the order they ran), so not _fs.dumps_json's sorted keys
    atomic_write_text(out, json.dumps({"results": results, "targets": TARGETS, "meta": meta}, indent=2))
    # the table after the file: a section that returns something unexpected must not lose the run
    print(f"{'metric':45s} {'value':>14s}  target")
    for k, v in results.items():
        if not isinstance(v, (int, float)):
            print(f"{k:45s} {json.dumps(v)[:60]}")
            continue
        target = TARGETS.get(k)
        mark = "" if target is None else (f">= {target:g} " + ("ok" if v >= target else "SHORT"))
        print(f"{k:45s} {v:14.4g}  {mark}")
    print(f"wrote {out}")
    return 0


def _added(spec: str) -> tuple[str, dict[str, Any], dict[str, Any]]:
    """``SECTION=FILE``: the JSON a section's own script wrote, and its ``meta.sections`` entry."""
    name, sep, path = spec.partition("=")
    if not sep or name not in EXTRA_SECTIONS:
        raise SystemExit(f"--add: expected SECTION=FILE with SECTION one of {EXTRA_SECTIONS}, got {spec!r}")
    try:
        numbers = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise SystemExit(f"--add: cannot read {path!r}: {e}") from None
    if not isinstance(numbers, dict) or not any(k.startswith(f"{name}_") for k in numbers):
        raise SystemExit(f"--add: {path!r} holds no {name}_* numbers")
    entry = {
        "command": numbers.get(
            f"{name}_command", f"python benchmarks/perf_{name}.py --seed {numbers.get(f'{name}_seed', 0)}"
        ),
        "commit": numbers.get(f"{name}_commit"),
        "started_utc": numbers.get(f"{name}_started"),
        "seconds": numbers.get(f"{name}_seconds"),
        "load_average_before": numbers.get(f"{name}_load_start"),
        "load_average_after": numbers.get(f"{name}_load_end"),
        "merged_from": str(path),
    }
    return name, numbers, entry


def _merged(
    previous: dict[str, Any], results: dict[str, Any], sections: dict[str, Any]
) -> tuple[dict[str, Any], dict[str, Any]]:
    """``previous`` (an earlier ``--out`` file) with this run's ``results`` and ``sections`` laid over it. A
    file from before ``meta.sections`` existed gets entries from its own ``meta`` for the sections its
    command ran."""
    old_meta = previous.get("meta", {})
    old_sections = dict(old_meta.get("sections") or {})
    if not old_sections and old_meta.get("command"):
        words = str(old_meta["command"]).split()
        ran = words[words.index("--sections") + 1].split(",") if "--sections" in words else list(SECTIONS)
        for name in ran:
            old_sections[name] = {
                k: old_meta.get(k)
                for k in ("command", "commit", "started_utc", "load_average_before", "load_average_after")
            }
            old_sections[name]["seconds"] = old_meta.get("section_seconds", {}).get(name)
    return {**previous.get("results", {}), **results}, {**old_sections, **sections}


def _commit() -> str:
    """``git describe``-style: the commit, ``-dirty`` when tracked files differ from it."""
    root = Path(__file__).resolve().parents[1]
    try:
        sha = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "diff", "--quiet", "HEAD"], check=False).returncode
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return sha + ("-dirty" if dirty else "")


def _version(name: str) -> str:
    from importlib import metadata

    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "not installed"


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


if __name__ == "__main__":
    sys.exit(main())
