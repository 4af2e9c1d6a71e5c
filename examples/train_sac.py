"""Stage 1 from Python: train one SAC per pursuer (MAISAC), then fly the best policy set.

    python examples/train_sac.py [--out runs/example_sac] [--timesteps 3000] [--seed 0]

The same as ``mmots train-sac --out DIR --timesteps N --seed S``, plus a check flight of ``DIR/best``.
A few thousand steps only show the machinery; the committed experts trained 100,000 joint steps per seed
(``timesteps`` in ``results/models/sac-experts-seed0/config.json``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/example_sac")
    p.add_argument("--timesteps", type=int, default=3000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--resume", action="store_true")
    args = p.parse_args()
    # imported after the arguments are read: --help answers without loading torch
    from mmots._util import set_torch_threads
    from mmots.marl import SACExpertPolicy, TrainSACConfig, train_sac
    from mmots.marl.report import check_flight

    set_torch_threads(1)

    # the paper's stage-1 setting (2 pursuers, 2 static evaders, train mode) with Table 1's SAC
    # hyper-parameters; only the budget and the warm-up are changed for a short demo
    config = TrainSACConfig(seed=args.seed, timesteps=args.timesteps, sac={"learning_starts": 500})
    manifest = train_sac(config, args.out, resume=args.resume)
    print("trained:", json.dumps(manifest["best"]), f"in {manifest['wall_s']:.0f} s")
    print(f"wrote {Path(args.out).resolve()} (best/, final/, checkpoints/, episodes.csv, manifest.json)")

    # the best policy set behind the shared Policy interface (also: load_policy("sac:DIR"))
    policy = SACExpertPolicy.load(args.out)
    print("best/ holds", sorted(policy.models), "from episode", policy.manifest["episode"])
    for flight in check_flight(args.out, seeds=[10_000]):
        print("check flight:", json.dumps(flight))


if __name__ == "__main__":
    main()
