"""Ablation (not in the paper): stage 1 with both pursuers chasing one shared evader.

    python results/ablation_shared_target/ablation_shared_target.py --base full --seeds 0,1 --out runs/shared_target [--workers 2]

The paper trains its two pursuers on two static evaders, one each ("pursue two EUAVs respectively"), and then
flies the policies as a team against one evader. This runs the same pipeline (``mmots reproduce`` with the
``--base`` profile) with one change: the stage-1 arena has one static evader that both pursuers chase
(``n_evaders=1``: each pursuer's target is the nearest evader; on a capture the evader respawns near the
pursuer that caught it). Collection inherits that arena from the stage-1 run; stage 2 and the evaluation
grid are the base profile's, so the cells are comparable one to one with a base run of the same pipeline
seeds (the protocol seed is the pipeline seed). MAIDT and the SAC experts are evaluated, against ``avoid``.
"""

from __future__ import annotations

import argparse
import sys

from mmots.pipeline import Profile, get_profile, reproduce


def shared_target_profile(base: str = "full", seeds: tuple[int, ...] = (0, 1)) -> Profile:
    """The ``base`` profile with one evader shared by the pursuers in stage 1."""
    prof = get_profile(base)
    sac = prof.sac.replace(arena={**prof.sac.arena, "n_evaders": 1})
    return prof.replace(
        name=f"{base}-shared-target", seeds=seeds, sac=sac, policies=("dt", "sac"), extra_evaders=()
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="full", help="profile the ablation starts from (smoke, quick, full)")
    ap.add_argument("--seeds", default="0,1", help="comma-separated pipeline seeds (default 0,1)")
    ap.add_argument("--out", required=True, help="output directory (rerun with the same one to resume)")
    ap.add_argument("--workers", type=int, default=None, help="worker processes (default: the profile's)")
    ap.add_argument("--quiet", action="store_true", help="no progress bars or stage log")
    args = ap.parse_args(argv)
    try:
        seeds = tuple(int(s) for s in args.seeds.split(","))
        prof = shared_target_profile(args.base, seeds)
        if args.workers is not None:
            prof = prof.replace(workers=args.workers)
    except ValueError as exc:
        print(f"ablation_shared_target: {exc}", file=sys.stderr)
        return 2
    reproduce(prof, args.out, progress=not args.quiet, log=None if args.quiet else print)
    return 0


if __name__ == "__main__":  # the guard matters: stage workers are spawned processes
    sys.exit(main())
