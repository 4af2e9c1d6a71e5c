"""``mmots collect``: roll policies out into an offline dataset directory; ``mmots dataset-info``: check one
(or name the command that rebuilds a committed one's table); ``mmots export-minari``: write it as Minari datasets.

``collect``'s options after ``--out``, ``--overwrite`` and ``--no-progress`` are the fields of
:class:`~mmots.data.config.CollectConfig` (``--tier`` is accepted for ``--tiers``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, Literal

import tyro

from mmots.cli.options import Device, option_given, parse, use_device, use_trust_pickle
from mmots.data.config import CollectConfig


@dataclass(frozen=True)
class CollectArgs:
    """Roll the stage-1 policies (or scripted/random ones) out over seeded episodes and save one row per
    (episode, UAV) with returns-to-go, a manifest and a dataset card."""

    out: str
    """dataset directory to write"""
    overwrite: bool = False
    """replace an existing dataset at --out"""
    no_progress: bool = False
    """no progress bar (also --quiet)"""
    trust_pickle: bool = False
    """let a sac: policy load an SB3 zip mmots did not write (another architecture) with SAC.load, which
    unpickles it and so runs whatever code a tampered file holds: only for files you trust (as
    MMOTS_TRUST_PICKLE=1)"""
    device: Device = "cpu"
    """torch device of the flown policies (dt:, bc:, sac:): cpu, cuda, or auto (cuda when torch sees a GPU)"""
    collection: Annotated[CollectConfig, tyro.conf.OmitArgPrefixes] = CollectConfig()
    """what to collect: tiers are expert (POLICIES/best), medium (an earlier snapshot), random, or
    TIER=POLICY_SPEC (e.g. expert=scripted); several give one mixed table"""


@dataclass(frozen=True)
class DatasetInfoArgs:
    """Verify a dataset directory and print its manifest summary."""

    path: Annotated[tyro.conf.Positional[str], tyro.conf.arg(metavar="DS")]
    """dataset directory (written by mmots collect)"""
    fast: bool = False
    """skip the full checks (file sizes only)"""


@dataclass(frozen=True)
class ExportMinariArgs:
    """Write mmots datasets as Minari datasets (one per learner or per team-size table: per-agent episodes of
    the mmots/PursuitEvasion-v0 view, its spaces and env spec, a data card), for minari.load_dataset."""

    paths: Annotated[tyro.conf.Positional[tuple[str, ...]], tyro.conf.arg(metavar="DS")]
    """dataset directories (written by mmots collect; a team folder's n2/, n3/, ... each)"""
    root: str | None = None
    """Minari datasets folder to write into (default: $MINARI_DATASETS_PATH, else ~/.minari/datasets)"""
    namespace: str = "mmots"
    """first part of the dataset ids NAMESPACE/pursuit-evasion/NAME-v0"""
    per: Literal["auto", "learner", "table"] = "auto"
    """one Minari dataset per learner (agent id) or per table; auto: learner for train-mode tables (stage 1),
    table for game-mode ones (a team size)"""
    role: Literal["pursuer", "evader"] = "pursuer"
    """whose rows become episodes"""


def main(command: str, argv: list[str]) -> int:
    if command == "dataset-info":
        return run_info(parse(DatasetInfoArgs, command, argv))
    if command == "export-minari":
        return run_export_minari(parse(ExportMinariArgs, command, argv))
    args = parse(CollectArgs, command, argv, aliases={"--tier": "--tiers", "--quiet": "--no-progress"})
    return run_collect(args, device_given=option_given(argv, "--device"))


def command_line(args: CollectArgs) -> str:
    """The canonical ``mmots collect ...`` command that reproduces ``args`` (stored in the manifest)."""
    from mmots.data.io import collect_command

    return collect_command(args.collection.to_dict(), args.out)


def run_collect(args: CollectArgs, *, device_given: bool = True) -> int:
    from mmots.data.collect import collect_to_disk

    use_trust_pickle(args.trust_pickle)  # the policies are loaded reading $MMOTS_TRUST_PICKLE
    use_device("collect", args.device, given=device_given)  # the policies are loaded from $MMOTS_DEVICE
    m = collect_to_disk(
        args.collection,
        args.out,
        overwrite=args.overwrite,
        command=command_line(args),
        progress=not args.no_progress,
    )
    print(_summary(m, args.out))
    return 0


def run_info(args: DatasetInfoArgs) -> int:
    from mmots.data.io import load_dataset, read_manifest, rebuild_command, table_files_present

    manifest = read_manifest(args.path)
    if not table_files_present(args.path, manifest):  # a committed dataset: manifest and card only
        print(_summary(manifest, args.path))
        print(
            "  table: not in this folder (manifest and card only); this command rebuilds it to the same "
            "content sha256 (where numpy and torch run the float kernels of the machine that made it):\n"
            f"    {rebuild_command(args.path, manifest)}"
        )
        return 0
    load_dataset(args.path, verify=not args.fast)
    print(_summary(manifest, args.path))
    return 0


def run_export_minari(args: ExportMinariArgs) -> int:
    import os
    from pathlib import Path

    from mmots.data.minari import export_minari

    if not args.paths:
        raise ValueError("paths: give at least one dataset directory")
    root = args.root or os.environ.get("MINARI_DATASETS_PATH") or str(Path.home() / ".minari" / "datasets")
    for path in args.paths:
        for dataset_id in export_minari(path, root, namespace=args.namespace, per=args.per, role=args.role):
            print(f"{path} -> {dataset_id} (under {root})")
    print(f'load them with: MINARI_DATASETS_PATH={root} python -c "import minari; minari.load_dataset(ID)"')
    return 0


def _summary(m: dict[str, Any], path: str) -> str:
    c = m.get("collection", {})
    lines = [
        f"{path}: {m['episodes']} episodes, {m['rows']} rows, {m['steps']} steps ({m['joint_steps']} joint), "
        f"{m['bytes']} bytes",
        f"  content sha256 {m['content_sha256']}",
        f"  max pursuer return {m['max_return']}",
    ]
    if c.get("joint_steps_per_s"):
        lines.append(
            f"  collected at {c['joint_steps_per_s']} joint steps/s ({c.get('rollout_s')} s of rollouts)"
        )
    for role, g in m.get("statistics", {}).get("by_role", {}).items():
        r = g["return"]
        lines.append(
            f"  {role}: return {r['mean']:.1f} ± {r['std']:.1f}, captures/row {g['captures_per_row']:.2f}, "
            f"collision rate {100 * g['collision_rate']:.1f} %"
        )
    return "\n".join(lines)
