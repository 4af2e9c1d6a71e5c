"""Reproduce the paper's Table 2 and figures: the same as ``mmots reproduce``.

    python benchmarks/run_all.py --profile smoke|quick|full --out DIR [--policies dt bc sac scripted]

Every stage is cached under ``DIR/stages``; run the same command again to resume an interrupted run.
"""

import sys

from mmots.cli import main

if __name__ == "__main__":  # the guard matters: evaluation workers are spawned processes
    sys.exit(main(["reproduce", *sys.argv[1:]]))
