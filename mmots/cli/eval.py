"""``mmots evaluate``: the Table 2 grid from the command line.

mmots evaluate --policy KIND:PATH [--capture-distance 6 7 8] [--pursuers 2 3 4] [--episodes 100]
               [--seed 0] [--evader avoid|flee|static] [--start fig6|random] [--out DIR]
               [--device cpu|cuda|auto] ...

``evaluate``'s protocol options are the fields of :class:`~mmots.eval.protocol.Protocol` (``--jitter`` is
accepted for ``--start-jitter-m``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import tyro

from mmots._fs import releases_locks
from mmots.cli.options import Device, option_given, parse, quiet_libraries, use_device, use_trust_pickle
from mmots.eval.protocol import Protocol


@dataclass(frozen=True)
class EvaluateArgs:
    """Evaluate a policy on the seeded Table 2 episodes (the same for every policy) and print the success
    rate per cell with its Wilson 95 % interval."""

    policy: str = "default"
    """KIND[:PATH]: default[:SEED] (the shipped flight: the committed team MAIDT behind the radar safety
    filter), scripted, hover, random, sac:DIR, dt:DIR, bc:DIR, team:DIR, shielded:SPEC, radar:SPEC
    (mmots.registry.POLICY_KINDS)"""
    capture_distance: tuple[float, ...] = (6.0, 7.0, 8.0)
    """capture distances of the grid (m)"""
    pursuers: tuple[int, ...] = (2, 3, 4)
    """team sizes of the grid"""
    pipeline_seed: int | None = None
    """label of the training pipeline seed the policy came from, for mean ± std over seeds (default: --seed)"""
    workers: int = 1
    """worker processes over cells"""
    name: str | None = None
    """column name in the table (default: the policy kind)"""
    out: str | None = None
    """directory for cells.csv, outcomes.jsonl, table2.md/.csv and the figures of the paper's example cell
    (fig6_trajectory.png/.gif, fig7_per_uav_returns.png) and of the grid (fig8_success_rate.png); checked
    before the episodes run: a file or a non-empty directory that is not an evaluate output is refused. Each
    finished cell is saved in DIR/cells/ as it finishes; an interrupted evaluate rerun with the same --out
    and arguments runs only the cells it had not finished"""
    overwrite: bool = False
    """replace the finished evaluate output in --out (deletes only what evaluate wrote; refused if it holds
    other files)"""
    quiet: bool = False
    """no progress bars"""
    shield: bool = False
    """fly the policy behind the decentralised collision shield (mmots.safety; as --policy shielded:SPEC)"""
    trust_pickle: bool = False
    """let sac:DIR load an SB3 zip mmots did not write (another architecture) with SAC.load, which unpickles it
    and so runs whatever code a tampered file holds: only for files you trust (as MMOTS_TRUST_PICKLE=1)"""
    device: Device = "cpu"
    """torch device of the flown policy (dt:, bc:, sac:): cpu, cuda, or auto (cuda when torch sees a GPU).
    cpu by default: one batched forward pass per step of small models"""
    backend: str = "pymunk"
    """the arena's physics: pymunk (the 2-D arena) or mujoco (6-DoF quadrotors in a 3-D extrusion of it; the
    mujoco extra), with settings as mujoco:FIELD=VALUE,... (mmots.envs.mujoco.MujocoConfig, e.g.
    mujoco:wind_speed=3,wind_gust=1); the same protocol, seeds and starts"""
    protocol: Annotated[Protocol, tyro.conf.arg(name="")] = Protocol()
    """the seeded episodes of every cell"""


def main(command: str, argv: list[str]) -> int:
    args = parse(EvaluateArgs, command, argv)
    return _evaluate(args, device_given=option_given(argv, "--device"))


#: the kind of an ``evaluate --out`` directory and the names it writes (``--overwrite`` deletes only these)
EVALUATE_KIND = "mmots.evaluate"
EVALUATE_OWNED = (
    "cells.json",
    "cells.csv",
    "outcomes.jsonl",
    "sample_episodes.json",
    "table2.md",
    "table2.csv",
    "fig8_success_rate.png",
    "fig6_trajectory.png",
    "fig6_trajectory.gif",
    "fig7_per_uav_returns.png",
    "cells",  # the per-cell checkpoints docs/CONTRACTS.md promises
)


def _interrupted_evaluate_dir(path: Path) -> bool:
    """An evaluate output that never finished (killed before it wrote ``cells.json``): it is resumed."""
    from mmots._fs import output_kind

    return path.is_dir() and output_kind(path) == EVALUATE_KIND and not (path / "cells.json").exists()


@releases_locks
def _evaluate(args: EvaluateArgs, *, device_given: bool = True) -> int:
    from mmots.eval.grid import FIGURE_CELL, Grid, evaluate_grid, policy_files_key

    grid = Grid(args.capture_distance, args.pursuers, args.protocol)  # its bounds, before --out is claimed
    from mmots.envs.backends import check_backend

    check_backend(args.backend)  # an unknown backend or a missing extra: one line, before any work
    if args.out:  # before any episode runs
        from mmots._fs import claim_output_dir, remove_dead_temporaries

        out = Path(args.out)
        claim_output_dir(
            out,
            EVALUATE_KIND,
            EVALUATE_OWNED,
            resume=not args.overwrite and _interrupted_evaluate_dir(out),
            overwrite=args.overwrite,
            flags=("--overwrite",),
        )
        remove_dead_temporaries(out / "cells")  # cell files a killed run was writing
    use_trust_pickle(args.trust_pickle)  # the workers read $MMOTS_TRUST_PICKLE
    use_device("evaluate", args.device, given=device_given)  # the workers load the policy from $MMOTS_DEVICE
    if args.quiet:
        quiet_libraries()
    from mmots.eval.tables import table2_markdown, write_table2

    # the cell of Figs. 6 and 7: the paper's example (8 m, 4 pursuers) when the grid has it, else its last
    cells = [(float(cd), int(n)) for cd in args.capture_distance for n in args.pursuers]
    figure_cell = FIGURE_CELL if FIGURE_CELL in cells else cells[-1]
    name = args.name or args.policy.split(":", 1)[0]
    spec = args.policy
    if args.shield:  # the collision shield of mmots.safety around the policy (a spec: workers load it)
        spec, name = f"shielded:{spec}", args.name or f"{name}+shield"
    result = evaluate_grid(
        spec,
        grid,
        name=name,
        pipeline_seed=args.protocol.seed if args.pipeline_seed is None else args.pipeline_seed,
        workers=args.workers,
        progress=not args.quiet,
        sample_cells=(figure_cell,),
        # per-cell checkpoints (docs/CONTRACTS.md), keyed by the arguments and what the policy's files hold
        checkpoint_dir=Path(args.out) / "cells" if args.out else None,
        checkpoint_key={"policy_files": policy_files_key(spec)} if args.out else None,
        backend=None if args.backend == "pymunk" else args.backend,
    )
    rows = result.rows()
    print(table2_markdown(rows, title=f"success rate (%) of {spec}"))
    print(table2_markdown(rows, title=f"clean-capture rate (%) and pursuers lost of {spec}", clean=True))
    if args.out:
        out = Path(args.out)
        write_table2(rows, out)
        from mmots.eval import figures

        written = ["table2.md", "table2.csv"]
        written.append(
            figures.fig8_success_bars(rows, out / "fig8_success_rate.png", evader=args.protocol.evader).name
        )
        cell = result.cell(*figure_cell)
        label = f"{name}, {cell.capture_distance_m:g} m, {cell.n_pursuers} pursuers, evader {args.protocol.evader}"
        if cell.sample is not None:
            arena = args.protocol.arena_config(cell.capture_distance_m, cell.n_pursuers)
            title = f"Fig. 6 — one evaluation episode ({label})"
            written.append(
                figures.fig6_trajectory(cell.sample, arena, out / "fig6_trajectory.png", title=title).name
            )
            written.append(
                figures.trajectory_gif(cell.sample, arena, out / "fig6_trajectory.gif", title=label).name
            )
        written.append(
            figures.fig7_per_uav_returns(
                [o.returns for o in cell.outcomes],
                out / "fig7_per_uav_returns.png",
                title=f"Fig. 7 — return of each UAV over the evaluation episodes ({label})",
            ).name
        )
        result.save(out)  # cells.json last: its presence marks a finished output (else it is resumed)
        written[2:2] = ["cells.csv", "outcomes.jsonl", "cells.json"]
        print(f"wrote {', '.join(written)} to {out}")
    return 0
