"""``mmots evaluate`` and ``mmots reproduce``: the Table 2 grid and the whole pipeline from the command line.

mmots evaluate --policy KIND:PATH [--capture-distance 6,7,8] [--pursuers 2,3,4] [--episodes 100]
               [--seed 0] [--evader avoid|flee|static] [--start fig6|random] [--out DIR] ...
mmots reproduce --profile smoke|quick|full --out DIR [--policies dt,bc,sac,scripted] [--seeds 0,1,2]
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path


def _floats(text: str, option: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ValueError(f"{option}: expected comma-separated numbers, got {text!r}") from None


def _ints(text: str, option: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ValueError(f"{option}: expected comma-separated integers, got {text!r}") from None


def _quiet_libraries() -> None:
    # --quiet also silences the progress bars of datasets and transformers (set in the environment, so that
    # the spawned worker processes inherit it; read when those libraries are first imported).
    os.environ["HF_DATASETS_DISABLE_PROGRESS_BARS"] = "1"
    os.environ["HF_HUB_DISABLE_PROGRESS_BARS"] = "1"
    import datasets  # already imported by the other subcommands' parsers in this process
    from huggingface_hub.utils import disable_progress_bars

    datasets.disable_progress_bars()
    disable_progress_bars()


def _evaluate(args: argparse.Namespace) -> int:
    if args.quiet:
        _quiet_libraries()
    from mmots.eval.grid import Grid, evaluate_grid
    from mmots.eval.protocol import Protocol
    from mmots.eval.tables import table2_markdown, write_table2

    protocol = Protocol(
        episodes=args.episodes,
        seed=args.seed,
        start=args.start,
        start_jitter_m=args.jitter,
        evader=args.evader,
        max_steps=args.max_steps,
    )
    grid = Grid(
        _floats(args.capture_distance, "--capture-distance"), _ints(args.pursuers, "--pursuers"), protocol
    )
    name = args.name or args.policy.split(":", 1)[0]
    spec = args.policy
    if args.shield:  # the collision shield of mmots.safety around the policy (a spec: workers load it)
        spec, name = f"shielded:{spec}", args.name or f"{name}+shield"
    result = evaluate_grid(
        spec,
        grid,
        name=name,
        pipeline_seed=args.seed if args.pipeline_seed is None else args.pipeline_seed,
        workers=args.workers,
        progress=not args.quiet,
    )
    rows = result.rows()
    print(table2_markdown(rows, title=f"success rate (%) of {spec}"))
    if args.out:
        out = Path(args.out)
        result.save(out)
        write_table2(rows, out)
        from mmots.eval.figures import fig8_success_bars

        fig8_success_bars(rows, out / "fig8_success_rate.png", evader=args.evader)
        print(f"wrote cells.csv, outcomes.jsonl, table2.md, table2.csv, fig8_success_rate.png to {out}")
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    if args.quiet:
        _quiet_libraries()
    from mmots.eval.pipeline import get_profile, reproduce

    profile = get_profile(args.profile)
    changes: dict = {}
    if args.policies:
        changes["policies"] = tuple(p.strip() for p in args.policies.split(",") if p.strip())
        changes["extra_policies"] = tuple(p for p in profile.extra_policies if p in changes["policies"])
    if args.seeds:
        changes["seeds"] = _ints(args.seeds, "--seeds")
    if args.workers is not None:
        changes["workers"] = args.workers
    if changes:
        profile = profile.replace(**changes)
    result = reproduce(profile, args.out, progress=not args.quiet, log=None if args.quiet else print)
    print((result.out_dir / "table2.md").read_text())
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``evaluate`` and ``reproduce`` to the ``mmots`` command line."""
    ev = subparsers.add_parser(
        "evaluate",
        help="fly a policy over the Table 2 grid (capture distance x pursuers)",
        description="Evaluate a policy on the seeded Table 2 episodes (the same for every policy) and print "
        "the success rate per cell with its Wilson 95 % interval.",
    )
    ev.add_argument(
        "--policy", required=True, help="KIND[:PATH]: scripted, hover, random, sac:DIR, dt:DIR, bc:DIR"
    )
    ev.add_argument("--capture-distance", default="6,7,8", help="capture distances in m (default 6,7,8)")
    ev.add_argument("--pursuers", default="2,3,4", help="team sizes (default 2,3,4)")
    ev.add_argument("--episodes", type=int, default=100, help="episodes per cell (default 100)")
    ev.add_argument("--seed", type=int, default=0, help="protocol seed: fixes the episodes (default 0)")
    ev.add_argument(
        "--pipeline-seed",
        type=int,
        default=None,
        help="label of the training pipeline seed the policy came from, for mean ± std over seeds (default: --seed)",
    )
    ev.add_argument("--evader", default="avoid", help="evader behaviour: avoid (default), flee, static")
    ev.add_argument(
        "--start", default="fig6", help="fig6 (the paper's starts with jitter, default) or random"
    )
    ev.add_argument(
        "--jitter", type=float, default=5.0, help="fig6 start jitter per coordinate, m (default 5)"
    )
    ev.add_argument("--max-steps", type=int, default=3000, help="step limit of an episode (default 3000)")
    ev.add_argument("--workers", type=int, default=1, help="worker processes over cells (default 1)")
    ev.add_argument("--name", default=None, help="column name in the table (default: the policy kind)")
    ev.add_argument("--out", default=None, help="directory for cells.csv, outcomes.jsonl, table2.md/.csv")
    ev.add_argument("--quiet", action="store_true", help="no progress bars")
    ev.add_argument(
        "--shield",
        action="store_true",
        help="fly the policy behind the decentralised collision shield (mmots.safety; as --policy shielded:SPEC)",
    )
    ev.set_defaults(func=_evaluate)

    rp = subparsers.add_parser(
        "reproduce",
        help="the whole pipeline (stage 1, dataset, stage 2, grid) -> Table 2 and figures",
        description="Run stage 1 -> dataset -> stage 2 (+BC) -> evaluation for every pipeline seed, caching "
        "and resuming every stage under OUT/stages, and write OUT/table2.md, table2.csv, the "
        "figures and run.json. Same as benchmarks/run_all.py.",
    )
    rp.add_argument(
        "--profile", default="quick", help="smoke (<= 2 min), quick (<= 10 min, default), full (<= 3 h)"
    )
    rp.add_argument("--out", required=True, help="output directory (rerun with the same one to resume)")
    rp.add_argument("--policies", default=None, help="comma-separated subset of dt,bc,sac,scripted")
    rp.add_argument("--seeds", default=None, help="comma-separated pipeline seeds (default: the profile's)")
    rp.add_argument("--workers", type=int, default=None, help="evaluation worker processes")
    rp.add_argument("--quiet", action="store_true", help="no progress bars or stage log")
    rp.set_defaults(func=_reproduce)
