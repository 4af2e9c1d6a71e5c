"""How long ``mmots --help`` takes: the start-up cost every ``mmots`` command pays before it works.

Package ``__init__`` modules export their names lazily (``mmots._lazy``), so building the parser imports
neither torch, stable-baselines3 nor datasets. Prints one JSON line (wall-clock seconds of each run and
the median). Usage: ``python benchmarks/perf_cli.py [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="runs of `mmots --help` (default 5)")
    args = ap.parse_args()
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "mmots", "--help"], check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    print(
        json.dumps(
            {
                "command": "mmots --help",
                "wall_s": [round(t, 3) for t in times],
                "median_s": round(statistics.median(times), 3),
            }
        )
    )


if __name__ == "__main__":
    main()
