"""The stage-2 levers, each a configuration switch of the pipeline, run through ``reproduce``.

Every lever is a change to the full profile (:data:`LEVERS`); ``run`` reproduces it for the given pipeline
seeds into ``OUT/<lever>/`` with one stage cache shared by all levers (``--cache``; pass the full run's
``stages/`` to reuse its stage 1, tables and models), so a lever computes only what it changes. Each lever
flies only its own policy, on the Table 2 episodes of each seed (protocol seed = pipeline seed, 100 episodes
per cell, ``avoid``; the ``flee`` rows where the lever is about the fleeing evader). ``sweep`` flies the
target-return sweep (:func:`mmots.eval.levers.target_return_sweep`) of a lever's models on the selection
seed 100, which no Table 2 episode uses. ``table`` gathers every finished lever into
``results/stage2_levers/levers.csv`` (one row per lever, seed and cell: success, teammate collisions, time to
capture) and ``levers.md`` (means over the seeds that finished, with the seeds named).

    python results/stage2_levers/stage2_levers.py run --lever flee-data --seeds 0 --cache runs/full/stages --out runs/levers
    python results/stage2_levers/stage2_levers.py sweep --lever team-data --seeds 0 1 2 --cache runs/full/stages --out runs/levers
    python results/stage2_levers/stage2_levers.py table --out runs/levers --results results/stage2_levers --full-cells results/cells.csv
    python results/stage2_levers/stage2_levers.py summary --levers clutter-default-experts clutter-experts
    python results/stage2_levers/stage2_levers.py selection --levers expert-eval expert-top5 --cache runs/full/stages

``selection`` writes ``expert_selection.csv``: how the levers that choose π* by evaluation chose it.

``summary`` prints (and with ``--out`` writes) the means over the capture distances of some levers per layout.

Runs that share a cache may run at once: a file lock per stage lets one compute it while the others wait for it
(:mod:`mmots.pipeline.cache`).
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mmots.dt.config import DTConfig
from mmots.pipeline.profiles import (
    CLUTTER_EPISODES,
    CLUTTER_LAYOUTS,
    Profile,
    TeamData,
    get_profile,
    train_on_clutter,
)

#: the selection seed of the target-return sweep (never a protocol seed of Table 2)
SELECTION_SEED = 100
SCALES = (0.25, 0.5, 0.75, 1.0, 1.25, 1.5)


@dataclass(frozen=True)
class Lever:
    title: str
    policy: str  #: the pipeline policy whose cells are the lever's row
    change: Callable[[Profile], Profile]
    flee: bool = False  #: also fly the flee rows


def _only(policy: str, flee: bool = False) -> Callable[[Profile], Profile]:
    def change(p: Profile) -> Profile:
        return p.replace(
            policies=(policy,),
            extra_evaders=("flee",) if flee else (),
            extra_policies=(policy,) if flee else (),
        )

    return change


def _clutter(policy: str, stage1: bool, games: bool) -> Callable[[Profile], Profile]:
    """Fly ``policy`` on Table 2 and on the cluttered rows; stage 1 and/or the team data on random layouts
    (:func:`mmots.pipeline.profiles.train_on_clutter`)."""

    def change(p: Profile) -> Profile:
        return train_on_clutter(p, stage1=stage1, games=games).replace(
            policies=(policy,),
            extra_evaders=(),
            extra_policies=(policy,),
            extra_layouts=CLUTTER_LAYOUTS,
            layout_episodes=CLUTTER_EPISODES,
        )

    return change


def _clutter_lever(title: str, policy: str, stage1: bool, games: bool) -> Lever:
    return Lever(title, policy, _clutter(policy, stage1=stage1, games=games))


LEVERS: dict[str, Lever] = {
    "paper-literal": Lever(
        "one MAIDT on stage 1's 2-vs-2 data (the paper read literally)", "dt", lambda p: _only("dt", True)(p)
    ),
    "team-data": Lever(
        "team data: one MAIDT per team size (avoid games, 100 per size)",
        "dt-team",
        lambda p: _only("dt-team", True)(p),
        flee=True,
    ),
    "bc-team": Lever("BC on the team data", "bc-team", lambda p: _only("bc-team", True)(p), flee=True),
    "bc10-team": Lever(
        "10 % BC on the team data (top 10 % of episodes by return)", "bc10-team", _only("bc10-team")
    ),
    "flee-data": Lever(
        "team data + flee games (100 avoid + 100 flee per size)",
        "dt-team",
        lambda p: _only("dt-team", True)(p.replace(team_data=TeamData(evaders=("avoid", "flee")))),
        flee=True,
    ),
    "episodes-300": Lever(
        "team data, 300 games per size",
        "dt-team",
        lambda p: _only("dt-team")(p.replace(team_data=TeamData(episodes=300))),
    ),
    "expert-eval": Lever(
        "team data flown by π* chosen by evaluation (best/ or final/, 20 selection games per size)",
        "dt-team",
        lambda p: _only("dt-team")(p.replace(team_data=TeamData(expert="evaluated"))),
    ),
    "expert-top5": Lever(
        "π* chosen by evaluation among stage 1's 5 best-return snapshots, best/ and final/",
        "dt-team",
        lambda p: _only("dt-team")(
            p.replace(sac=p.sac.replace(keep_top=5), team_data=TeamData(expert="evaluated"))
        ),
    ),
    "sac-150-episodes": Lever(
        "stage 1 at the paper's 150 episodes (instead of 100k joint steps, ~56 episodes)",
        "dt-team",
        lambda p: _only("dt-team")(p.replace(sac=p.sac.replace(timesteps=None, episodes=150))),
    ),
    "sac-150-experts": Lever(
        "the SAC experts (π*) of stage 1 at 150 episodes (the row above's teachers)",
        "sac",
        lambda p: _only("sac")(p.replace(sac=p.sac.replace(timesteps=None, episodes=150))),
    ),
    "shared-sac-experts": Lever(
        "stage 1 as ONE shared SAC for every pursuer (SuperSuit; `TrainSACConfig.sharing`): the learner itself",
        "sac",
        lambda p: _only("sac")(p.replace(sac=p.sac.replace(sharing="shared"))),
    ),
    "shared-sac-data": Lever(
        "team data flown by the shared SAC learner's π* (the row above), one MAIDT per team size",
        "dt-team",
        lambda p: _only("dt-team")(p.replace(sac=p.sac.replace(sharing="shared"))),
    ),
    "clutter-default-experts": _clutter_lever(
        "the default SAC experts (stage 1 on the fixed default layout), with the cluttered rows",
        "sac",
        stage1=False,
        games=False,
    ),
    "clutter-default-maidt": _clutter_lever(
        "the default MAIDT (team data on the default layout), with the cluttered rows",
        "dt-team",
        stage1=False,
        games=False,
    ),
    "clutter-experts": _clutter_lever(
        "stage 1 on randomised cluttered layouts (2 + 30 obstacles, new every episode, half the targets "
        "behind one): the experts",
        "sac",
        stage1=True,
        games=False,
    ),
    "clutter-data": _clutter_lever(
        "MAIDT on team data flown by the row above's π* on random cluttered layouts (2 + 30 obstacles)",
        "dt-team",
        stage1=True,
        games=True,
    ),
    "clutter-experts-shielded": _clutter_lever(
        "the clutter-trained experts (clutter-experts) behind the collision shield (`mmots.safety.Shielded`)",
        "sac-shielded",
        stage1=True,
        games=False,
    ),
    "clutter-data-shielded": _clutter_lever(
        "the clutter-trained MAIDT (clutter-data) behind the collision shield (`mmots.safety.Shielded`)",
        "dt-team-shielded",
        stage1=True,
        games=True,
    ),
    "paper-dt-size": Lever(
        "team data, the paper's DT size (K 20, hidden 128)",
        "dt-team",
        lambda p: _only("dt-team")(p.replace(dt=DTConfig.paper())),
    ),
}


def lever_profile(name: str, seeds: list[int]) -> Profile:
    lever = LEVERS[name]
    return lever.change(get_profile("full")).replace(name=f"lever-{name}", seeds=tuple(seeds))


def cmd_run(args: argparse.Namespace) -> None:
    from mmots.pipeline.run import reproduce

    prof = lever_profile(args.lever, args.seeds)
    out = Path(args.out) / args.lever
    reproduce(prof, out, cache_dir=args.cache, progress=False)
    (out / "lever.json").write_text(
        json.dumps({"lever": args.lever, "seeds": args.seeds, "command": " ".join(sys.argv)}, indent=1) + "\n"
    )


def resolve_stage(prof: Profile, stage: str, seed: int, cache: str | Path, what: str = "lever") -> Any:
    """The finished ``stage`` of pipeline seed ``seed`` of ``prof`` in the stage cache (its inputs resolved the
    same way), or a ``SystemExit`` naming what to run first."""
    from mmots.pipeline.scheduler import finished_stage
    from mmots.registry import PIPELINE_STAGES

    for name in PIPELINE_STAGES.get(stage).inputs:
        resolve_stage(prof, name, seed, cache, what)  # names the first input that has not finished
    run = finished_stage(cache, prof, stage, seed)
    if run is None:
        raise SystemExit(f"stage {stage} of seed {seed} is not in {cache}; run the {what} first")
    return run


def cmd_sweep(args: argparse.Namespace) -> None:
    from mmots.eval.levers import target_return_sweep
    from mmots.registry import PIPELINE_POLICIES

    prof = lever_profile(args.lever, args.seeds)
    lever = LEVERS[args.lever]
    entry = PIPELINE_POLICIES.get(lever.policy)
    rows: list[dict[str, Any]] = []
    for s in args.seeds:
        assert entry.stage is not None
        spec = entry.spec.format(artefact=resolve_stage(prof, entry.stage, s, args.cache).artefact)
        grid = prof.grid(SELECTION_SEED)
        for row in target_return_sweep(spec, grid, SCALES, name=lever.policy, pipeline_seed=s):
            rows.append({"lever": args.lever, **row})
        print(f"sweep: seed {s} done", flush=True)
    out = Path(args.out) / f"{args.lever}-target-sweep.csv"
    _write_csv(out, rows)
    png = plot_sweep(rows, out.with_suffix(".png"), LEVERS[args.lever].title)
    print(f"sweep: wrote {out} and {png}")


def _table_hashes(team_data: Path) -> dict[str, str]:
    """``{n2: content SHA-256, ...}`` of a team-data stage's tables (their manifests)."""
    return {
        d.name: json.loads((d / "manifest.json").read_text())["content_sha256"]
        for d in sorted(team_data.iterdir())
        if (d / "manifest.json").is_file()
    }


def selection_rows(levers: list[str], seeds: list[int], cache: str | Path) -> list[dict[str, Any]]:
    """How π* was chosen by each lever of ``levers`` (``TeamData.expert = "evaluated"``): every candidate's
    selection games per team size (the team-data stage's ``expert.csv``), its ``dir`` as ``dir_in_cache``
    (relative to the stage cache), and whether the tables it then collected are the default team data's
    (content SHA-256 of every team size's table equal)."""
    rows: list[dict[str, Any]] = []
    full = get_profile("full")
    root = Path(cache).resolve()
    for name in levers:
        prof = lever_profile(name, seeds)
        for s in seeds:
            mine = resolve_stage(prof, "team_data", s, cache).artefact
            default = resolve_stage(full, "team_data", s, cache, what="full profile").artefact
            identical = _table_hashes(Path(mine)) == _table_hashes(Path(default))
            with (Path(mine) / "expert.csv").open(newline="") as f:
                for r in csv.DictReader(f):
                    where = Path(r.pop("dir")).resolve()
                    rows.append(
                        {
                            "lever": name,
                            "pipeline_seed": s,
                            **{k: r[k] for k in ("candidate", "episode", "n_pursuers")},
                            "dir_in_cache": str(where.relative_to(root))
                            if where.is_relative_to(root)
                            else str(where),
                            **{k: r[k] for k in ("success_rate", "uav_collision_rate", "chosen")},
                            "tables_identical_to_team_data": identical,
                        }
                    )
    return rows


def cmd_selection(args: argparse.Namespace) -> None:
    rows = selection_rows(args.levers, args.seeds, args.cache)
    out = Path(args.results) / "expert_selection.csv"
    _write_csv(out, rows)
    for name in args.levers:
        for s in args.seeds:
            mine = [r for r in rows if r["lever"] == name and r["pipeline_seed"] == s]
            chosen = sorted({r["candidate"] for r in mine if r["chosen"] == "True"})
            print(
                f"{name} seed {s}: chose {', '.join(chosen)} of {len({r['candidate'] for r in mine})}; "
                f"tables identical to the team data: {mine[0]['tables_identical_to_team_data']}"
            )
    print(f"selection: wrote {out}")


def plot_sweep(rows: list[dict[str, Any]], path: Path, title: str) -> Path:
    """Success and teammate-collision rate against the target-return factor, one line per team size
    (mean over seeds and capture distances)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for n in sorted({int(r["n_pursuers"]) for r in rows}):
        scales = sorted({float(r["target_scale"]) for r in rows})
        for ax, key in zip(axes, ("success_rate", "uav_collision_rate")):
            y = [
                100
                * np.mean([float(r[key]) for r in rows if r["n_pursuers"] == n and r["target_scale"] == sc])
                for sc in scales
            ]
            ax.plot(scales, y, marker="o", label=f"{n} pursuers")
    seeds = sorted({int(r["pipeline_seed"]) for r in rows})
    for ax, label in zip(axes, ("success rate (%)", "episodes with a teammate collision (%)")):
        ax.set_xlabel("target return / highest return of the model's table")
        ax.set_ylabel(label)
        ax.axvline(1.0, color="grey", lw=0.8, ls="--")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle(
        f"Target-return sweep — {title}; selection seed {SELECTION_SEED}, models of seeds {seeds}, "
        "mean over 6/7/8 m"
    )
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)


FIELDS = ("success_rate", "uav_collision_rate", "mean_time_to_capture_s")
COLUMNS = (
    "lever",
    "policy",
    "evader",
    "pipeline_seed",
    "capture_distance_m",
    "n_pursuers",
    "episodes",
    *FIELDS,
)
#: rows taken from the full run's ``cells.csv`` (its policies are levers too): lever -> (policy, command)
FULL_RUN_ROWS = {
    "paper-literal": ("dt", "mmots reproduce --profile full (cached from --profile paper-literal)"),
    "team-data": ("dt-team", "mmots reproduce --profile full --out runs/full"),
    "bc-team": ("bc-team", "mmots reproduce --profile full --out runs/full"),
    "sac-experts": ("sac", "mmots reproduce --profile full --out runs/full"),
}
TITLES = {
    **{k: v.title for k, v in LEVERS.items()},
    "sac-experts": "the SAC experts (π*) the models learned from",
}


def _cell_rows(path: Path, lever: str, policy: str, command: str) -> list[dict[str, Any]]:
    """The lever's cells of ``path`` (a run's ``cells.csv``, or its ``layouts.csv``: the cluttered rows, each
    naming its ``layout``; Table 2's own rows are layout ``default``)."""
    out = []
    with path.open(newline="") as f:
        for r in csv.DictReader(f):
            if r["policy"] != policy or r["evader"] not in ("avoid", "flee"):
                continue
            out.append(
                {
                    "lever": lever,
                    "policy": policy,
                    "evader": r["evader"],
                    "pipeline_seed": int(r["pipeline_seed"]),
                    "capture_distance_m": float(r["capture_distance_m"]),
                    "n_pursuers": int(r["n_pursuers"]),
                    "episodes": int(r["episodes"]),
                    **{k: float(r[k]) for k in FIELDS},
                    "command": command,
                    "layout": r.get("layout") or "default",
                    "obstacle_collision_rate": float(r.get("obstacle_collision_rate") or "nan"),
                }
            )
    return out


def _kept_rows(path: Path) -> dict[str, list[dict[str, Any]]]:
    """The rows of an existing ``levers.csv`` per lever, typed as :func:`_cell_rows` types them."""
    if not path.is_file():
        return {}
    ints = ("pipeline_seed", "n_pursuers", "episodes")
    floats = ("capture_distance_m", *FIELDS, "obstacle_collision_rate")
    kept: dict[str, list[dict[str, Any]]] = {}
    with path.open(newline="") as f:
        for r in csv.DictReader(f):
            row = {k: int(v) if k in ints else float(v or "nan") if k in floats else v for k, v in r.items()}
            kept.setdefault(r["lever"], []).append(row)
    return kept


def cmd_table(args: argparse.Namespace) -> None:
    """``levers.csv`` (every row per seed and cell, with its command) and ``levers.md`` (means over seeds):
    the full run's policies from ``--full-cells``, then every lever run found under ``--out``. A lever with no
    run under ``--out`` keeps its rows of the ``levers.csv`` already in ``--results`` (a fresh machine has
    none of the runs the committed table was made from; its rows name their commands), so regenerating the
    table never drops a measured row."""
    rows: list[dict[str, Any]] = []
    for name, (policy, command) in FULL_RUN_ROWS.items():
        rows += _cell_rows(Path(args.full_cells), name, policy, command)
    kept = _kept_rows(Path(args.results) / "levers.csv")
    for name, lever in LEVERS.items():
        cells = Path(args.out) / name / "cells.csv"
        if name in FULL_RUN_ROWS:
            continue
        if not cells.is_file():
            if name in kept:
                print(
                    f"table: {name}: no run under {args.out}; kept its {len(kept[name])} rows of levers.csv"
                )
                rows += kept[name]
            continue
        meta = json.loads((Path(args.out) / name / "lever.json").read_text())
        # the command as a reader runs it: the script from the repo, the run folders under runs/
        # (a lever run before the script moved beside its results names benchmarks/stage2_levers.py)
        script = "results/stage2_levers/stage2_levers.py"
        command = re.sub(r"\S*(?:benchmarks|results/stage2_levers)/stage2_levers\.py", script, meta["command"])
        command = command.replace(str(Path(args.out).resolve().parent) + "/", "runs/")
        command = command if command.startswith("python ") else f"python {command}"
        rows += _cell_rows(cells, name, lever.policy, command)
        if (cells.parent / "layouts.csv").is_file():
            rows += _cell_rows(cells.parent / "layouts.csv", name, lever.policy, command)
    res = Path(args.results)
    _write_csv(res / "levers.csv", rows)
    lines = [
        "Success % (teammate collisions: % of episodes; time to capture: s), mean over the seeds named. On the "
        "cluttered rows (evader `avoid, <layout>`) the parenthesis starts with the episodes ending in an obstacle "
        "collision (%).",
        "",
        "| lever | policy | evader | seeds | "
        + " | ".join(f"{d:g} m / {n}" for n in (2, 3, 4) for d in (6, 7, 8))
        + " |",
        "|---|---|---|---|" + "---|" * 9,
    ]
    layouts = list(dict.fromkeys(["default", *(r["layout"] for r in rows)]))
    for name in dict.fromkeys([r["lever"] for r in rows]):
        for evader, layout in [(e, lay) for lay in layouts for e in ("avoid", "flee")]:
            mine = [r for r in rows if r["lever"] == name and r["evader"] == evader and r["layout"] == layout]
            if not mine:
                continue
            seeds = sorted({r["pipeline_seed"] for r in mine})
            cells = []
            for n in (2, 3, 4):
                for d in (6.0, 7.0, 8.0):
                    c = [r for r in mine if r["n_pursuers"] == n and r["capture_distance_m"] == d]
                    if not c:
                        cells.append("—")
                        continue
                    succ = 100 * np.mean([r["success_rate"] for r in c])
                    coll = 100 * np.mean([r["uav_collision_rate"] for r in c])
                    tcap = np.nanmean([r["mean_time_to_capture_s"] for r in c])
                    cause = "—" if np.isnan(coll) else f"{coll:.0f} %"  # causes not recorded by that run
                    if layout != "default":
                        cause = f"{100 * np.mean([r['obstacle_collision_rate'] for r in c]):.0f} % obstacle, {cause}"
                    cells.append(f"{succ:.1f} ({cause}, {tcap:.0f} s)")
            shown = evader if layout == "default" else f"{evader}, {layout}"
            lines.append(
                f"| {name}: {TITLES[name]} | `{mine[0]['policy']}` | {shown} | {','.join(map(str, seeds))} | "
                + " | ".join(cells)
                + " |"
            )
    (res / "levers.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def summary_markdown(levers_csv: Path, names: list[str]) -> str:
    """Per lever of ``names`` and layout: success % (and, on a cluttered layout, the episodes that lost a pursuer
    to an obstacle %) per team size, the mean over the three capture distances and the seeds that finished
    (``levers.csv`` of ``table``): the short table of ``results/clutter/README.md``."""
    with levers_csv.open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["lever"] in names and r["evader"] == "avoid"]
    missing = [n for n in names if not any(r["lever"] == n for r in rows)]
    if missing:
        raise SystemExit(f"summary: no avoid rows of {', '.join(missing)} in {levers_csv}")
    lines = [
        "| lever | policy | layout | seeds | 2 pursuers | 3 pursuers | 4 pursuers |",
        "|---|---|---|---|---|---|---|",
    ]
    for layout in dict.fromkeys(r.get("layout") or "default" for r in rows):
        for name in names:
            mine = [r for r in rows if r["lever"] == name and (r.get("layout") or "default") == layout]
            if not mine:
                continue
            cells = []
            for n in (2, 3, 4):
                c = [r for r in mine if int(r["n_pursuers"]) == n]
                text = f"{100 * np.mean([float(r['success_rate']) for r in c]):.1f}"
                if layout != "default":
                    text += f" / {100 * np.mean([float(r['obstacle_collision_rate']) for r in c]):.0f}"
                cells.append(text)
            seeds = ",".join(sorted({r["pipeline_seed"] for r in mine}, key=int))
            shown = "Table 2's own" if layout == "default" else f"`{layout}`"
            lines.append(
                f"| {name} | `{mine[0]['policy']}` | {shown} | {seeds} | " + " | ".join(cells) + " |"
            )
    return "\n".join(lines) + "\n"


def cmd_summary(args: argparse.Namespace) -> None:
    text = summary_markdown(Path(args.results) / "levers.csv", args.levers)
    if args.out:
        Path(args.out).write_text(text)
    print(text, end="")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("run", "sweep"):
        p = sub.add_parser(name)
        p.add_argument("--lever", choices=list(LEVERS), required=True)
        p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
        p.add_argument("--cache", required=True, help="the shared stage cache (e.g. a full run's stages/)")
        p.add_argument("--out", required=True)
    p = sub.add_parser("selection", help="how the levers that choose pi* by evaluation chose it")
    p.add_argument("--levers", nargs="+", choices=list(LEVERS), default=["expert-eval", "expert-top5"])
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--cache", required=True, help="the shared stage cache (e.g. a full run's stages/)")
    p.add_argument("--results", default="results/stage2_levers")
    p = sub.add_parser("table")
    p.add_argument("--out", required=True)
    p.add_argument("--results", default="results/stage2_levers")
    p.add_argument("--full-cells", default="results/cells.csv", help="the full run's cells.csv")
    p = sub.add_parser("summary", help="means over the capture distances of some levers (avoid), per layout")
    p.add_argument("--results", default="results/stage2_levers")
    p.add_argument("--levers", nargs="+", choices=[*FULL_RUN_ROWS, *LEVERS], required=True)
    p.add_argument("--out", help="also write the Markdown table here")
    args = ap.parse_args()
    {
        "run": cmd_run,
        "sweep": cmd_sweep,
        "selection": cmd_selection,
        "table": cmd_table,
        "summary": cmd_summary,
    }[args.cmd](args)


if __name__ == "__main__":
    main()
