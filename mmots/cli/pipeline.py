"""``mmots reproduce`` and ``mmots sweep``: the whole pipeline, and the pipeline over a cross product of
profile settings (:mod:`mmots.pipeline.sweep`), from the command line.

mmots reproduce --profile smoke|quick|full|paper-literal|clutter --out DIR [--cache DIR] [--policies dt-team sac ...]
                [--seeds 0 1 2]
                [--device cpu|cuda|auto] [--dt.max-steps 500 ...] [--backend local|ray] [--address auto|ray://HOST:10001]
mmots sweep --profile smoke|quick|full --set FIELD=V1,V2 [--set FIELD=V1,V2 ...] [--seeds 0,1,2] --out DIR
            [--backend local|ray] [--address auto|ray://HOST:10001] [--quiet]

``reproduce``'s options are the fields of the chosen :class:`~mmots.pipeline.Profile`, whose values are
their defaults, with each stage's config nested under its name (``--sac.timesteps``, ``--data.episodes``,
``--dt.hidden-size``, ``--bc.max-steps``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Annotated, Literal

import tyro

from mmots._util import DEVICE_ENV, resolve_device
from mmots.cli.options import Device, parse, pre_parse, quiet_libraries, use_device, use_trust_pickle
from mmots.pipeline import Profile


@dataclass(frozen=True)
class ReproduceArgs:
    """Run stage 1 -> dataset -> stage 2 (+BC) -> evaluation for every pipeline seed, caching and resuming
    every stage under OUT/stages, and write OUT/table2.md, table2.csv, the figures and run.json. Same as
    benchmarks/run_all.py. The options below the first block default to the chosen profile's values."""

    out: str
    """output directory (rerun with the same one to resume)"""
    overwrite: bool = False
    """start over: delete only what mmots wrote in --out (OUT/stages included)"""
    profile: str = "quick"
    """smoke (every stage, tiny), quick (one seed, small), full (the paper's protocol, 3 seeds),
    paper-literal, clutter (``mmots.pipeline.PROFILES``): the defaults of the options below"""
    cache: Annotated[str | None, tyro.conf.arg(metavar="DIR")] = None
    """the stage cache (default OUT/stages): runs of several profiles sharing one compute each common stage
    once"""
    quiet: bool = False
    """no progress bars or stage log"""
    device: Device | None = None
    """torch device of every stage: cpu, cuda, or auto (cuda when torch sees a GPU); default: each stage's own
    (stage 1 and the flights on cpu, DT/BC training auto). Not part of any cache key"""
    trust_pickle: bool = False
    """let stages load SB3 zips mmots did not write with SAC.load, which unpickles (runs code); as
    MMOTS_TRUST_PICKLE=1"""
    backend: Literal["local", "ray"] = "local"
    """where the stages run: local processes, or Ray tasks (the ray extra: pip install -e '.[ray]')"""
    address: str | None = None
    """the Ray cluster to join (auto, or ray://HOST:10001); none: start Ray on this machine"""
    run: Annotated[Profile, tyro.conf.arg(name="")] = None  # type: ignore[assignment]  # set by main
    """the profile"""


@dataclass(frozen=True)
class SweepArgs:
    """Run the pipeline of a profile for every combination of the --set values (stages the variants share
    run once, through OUT/stages) and write OUT/sweep.md and OUT/sweep.csv: a row per variant, the success
    rate of each policy over the grid, mean ± std over the seeds. Field names are checked before any stage."""

    out: str
    """output directory (rerun with the same one to resume)"""
    overwrite: bool = False
    """delete the earlier sweep in --out (only what mmots wrote there, its stage cache included) and start over"""
    set: Annotated[tuple[str, ...], tyro.conf.UseAppendAction] = ()
    """FIELD=V1,V2,...: a Profile field (episodes) or a stage config's (dt.hidden_size, data.episodes,
    sac.timesteps); values are JSON or words, lists in brackets ([2],[2,4]); repeat --set for a cross product"""
    profile: str = "quick"
    """the profile every variant starts from (smoke, quick, full, paper-literal)"""
    seeds: str | None = None
    """pipeline seeds of every variant, comma-separated (0,1,2); default: the profile's"""
    backend: Literal["local", "ray"] = "local"
    """where the stages run: local processes, or Ray tasks (the ray extra: pip install -e '.[ray]')"""
    address: str | None = None
    """the Ray cluster to join (auto, or ray://HOST:10001); none: start Ray on this machine"""
    cache: str | None = None
    """the stage cache of every variant: another run's stages/ folder (e.g. a full run's OUT/stages) to reuse
    the stages it finished; default: OUT/stages"""
    quiet: bool = False
    """no progress bars or stage log"""
    trust_pickle: bool = False
    """let every stage load an SB3 zip mmots did not write (a sac: policy of another architecture) with
    SAC.load, which unpickles it and so runs whatever code a tampered file holds (as MMOTS_TRUST_PICKLE=1)"""


def _seeds(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(s) for s in text.replace(" ", ",").split(",") if s)
    except ValueError:
        raise ValueError(f"seeds: expected comma-separated integers (0,1,2), got {text!r}") from None


def _check_settings(items: list[str]) -> dict[str, list[object]]:
    """The ``--set`` settings, their field names checked against the profile's dataclasses (a typo fails here)."""
    from mmots.pipeline.sweep import check_field, parse_settings

    settings = parse_settings(items)
    if not settings:
        raise ValueError("set: give at least one --set FIELD=V1,V2 (e.g. --set dt.hidden_size=64,128)")
    for field in settings:
        check_field(field)
    return settings


def main(command: str, argv: list[str]) -> int:
    if command == "reproduce":
        return _reproduce(argv)
    return _sweep(argv)


def _reproduce(argv: list[str]) -> int:
    from mmots.pipeline import get_profile, reproduce

    base = get_profile(pre_parse(argv, "--profile").profile or "quick")
    default = ReproduceArgs(out=tyro.MISSING, profile=base.name, run=base)  # type: ignore[arg-type]
    args = parse(ReproduceArgs, "reproduce", argv, default=default)
    from mmots.pipeline.backends import check_backend

    check_backend(args.backend, args.address)  # before any work: Ray missing is one line, not a traceback
    use_trust_pickle(args.trust_pickle)  # every stage (and worker process) reads $MMOTS_TRUST_PICKLE
    if args.device is not None or os.environ.get(DEVICE_ENV):
        use_device("reproduce", args.device)  # every stage (and worker process) reads $MMOTS_DEVICE
    else:
        training = resolve_device("auto")
        print(
            f"mmots reproduce: device cpu for stage 1 and the flights, {training} for DT/BC training (default)",
            flush=True,
        )
    if args.quiet:
        quiet_libraries()
    profile = args.run
    if profile.policies != base.policies and profile.extra_policies == base.extra_policies:
        # --policies alone: the extra evader rows fly only the chosen policies
        profile = profile.replace(
            extra_policies=tuple(p for p in base.extra_policies if p in profile.policies)
        )
    result = reproduce(
        profile,
        args.out,
        cache_dir=args.cache,
        progress=not args.quiet,
        log=None if args.quiet else print,
        backend=args.backend,
        address=args.address,
        overwrite=args.overwrite,
    )
    print((result.out_dir / "table2.md").read_text())
    return 0


def _sweep(argv: list[str]) -> int:
    command = "sweep"
    if not {"-h", "--help"} & set(argv):
        # The --set names first, read by plain argparse: a typo fails before tyro parses (importing typeguard
        # to check defaults) and before any stage's libraries are imported; mmots.pipeline keeps torch,
        # transformers, datasets, stable-baselines3 and the arena's numba/pymunk out of its imports
        # (tests/test_sweep_fast_fail.py checks sys.modules, benchmarks/perf_cli.py the time)
        import argparse

        pre = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
        pre.add_argument("--set", action="append", nargs="*", default=[])
        sets = [item for group in pre.parse_known_args(argv)[0].set for item in group]
        if sets:
            _check_settings(sets)
    args = parse(SweepArgs, command, argv)
    settings = _check_settings(list(args.set))
    seeds = _seeds(args.seeds) if args.seeds is not None else None
    use_trust_pickle(args.trust_pickle)  # every stage (and worker process) reads $MMOTS_TRUST_PICKLE
    if args.quiet:
        quiet_libraries()
    from mmots.pipeline.sweep import sweep

    result = sweep(
        args.profile,
        settings,
        args.out,
        seeds=seeds,
        backend=args.backend,
        address=args.address,
        progress=not args.quiet,
        log=None if args.quiet else print,
        cache_dir=args.cache,
        overwrite=args.overwrite,
    )
    print((result.out_dir / "sweep.md").read_text())
    return 0
