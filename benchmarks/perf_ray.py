"""The overhead of the Ray backend against the local process pool: one profile run both ways, in one script.

    python benchmarks/perf_ray.py --out runs/perf_ray [--profile quick] [--order local,ray]

Each backend runs ``python -m mmots reproduce --profile P --out OUT/<backend> --quiet --backend B`` in a fresh
process (into its own new directory: nothing is cached), one after the other; the wall-clock of each process
is measured around it (interpreter start and, for ``ray``, starting a local Ray instance included: that is what
a user waits for). Prints and writes ``OUT/perf_ray.json``: the two wall times, their ratio (ray / local), the
load average before and after each (on a shared machine the neighbours' load is part of any wall-clock), and
whether the two ``table2.csv`` are byte-identical. Exit status 1 when they differ.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path


def run(profile: str, backend: str, out: Path) -> dict:
    cmd = [sys.executable, "-m", "mmots", "reproduce", "--profile", profile, "--out", str(out), "--quiet"]
    cmd += ["--backend", backend]
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    with (out.parent / f"{backend}.log").open("wb") as log:
        rc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT).returncode
    wall = time.perf_counter() - t0
    sha = hashlib.sha256((out / "table2.csv").read_bytes()).hexdigest() if rc == 0 else None
    return {
        "rc": rc,
        "wall_s": wall,
        "load_before": load0,
        "load_after": os.getloadavg(),
        "table2_sha256": sha,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, help="a new directory")
    ap.add_argument("--profile", default="quick")
    ap.add_argument("--order", default="local,ray", help="the backends, in the order they run")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=False)
    report: dict = {"profile": args.profile, "cpu_count": os.cpu_count(), "runs": {}}
    for backend in args.order.split(","):
        report["runs"][backend] = r = run(args.profile, backend, out / backend)
        print(
            f"perf_ray: {backend}: {r['wall_s']:.1f} s (exit {r['rc']}, load {r['load_before'][0]:.1f})",
            flush=True,
        )
    runs = report["runs"]
    report["ratio_ray_over_local"] = runs["ray"]["wall_s"] / runs["local"]["wall_s"]
    shas = {r["table2_sha256"] for r in runs.values()}
    report["table2_identical"] = len(shas) == 1 and None not in shas
    (out / "perf_ray.json").write_text(json.dumps(report, indent=2) + "\n")
    print(
        f"perf_ray: ray / local = {report['ratio_ray_over_local']:.2f}; table2 identical: {report['table2_identical']}"
    )
    return 0 if report["table2_identical"] else 1


if __name__ == "__main__":
    sys.exit(main())
