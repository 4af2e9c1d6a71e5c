"""The ``train-sac`` output directory, read through functions (other stages never parse its layout).

``train_sac(config, RUN)`` writes::

    RUN/config.json             the TrainSACConfig (its ``arena`` is the stage-1 arena)
    RUN/episodes.csv            one row per training episode (``episode``, ``total_reward``, per-agent returns)
    RUN/best/                   the policy set of the highest total episode reward (the paper's pi*)
    RUN/final/                  the policy set at the end of the run
    RUN/top/epNNNNNN/           with ``keep_top``: the policy sets of the best training episodes (0-based)
    RUN/checkpoints/epNNNNNN/   whole-team checkpoints (``NNNNNN`` = finished episodes), manifest last
    RUN/manifest.json           the run's manifest (written last)

A *policy set* (``best/``, ``final/``, a checkpoint) holds ``<agent_id>.zip`` per learner and
``manifest.json``; ``sac:DIR`` (:class:`mmots.marl.policy.SACExpertPolicy`) flies any of them.
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from mmots._fs import atomic_dir, tree_sha256

#: the manifest of a policy set (written last)
BEST_MANIFEST = "manifest.json"


def _read_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def best_policy_dir(run: str | os.PathLike) -> Path:
    """``RUN/best`` (or ``RUN`` itself when it is already a saved policy set); ``ValueError`` otherwise."""
    run = Path(run)
    best = run / "best"
    if best.is_dir():
        return best
    if (run / "manifest.json").is_file() and any(run.glob("*.zip")):
        return run
    raise ValueError(f"policies: {str(run)!r} has no best/ directory (expected a train-sac output)")


def policy_manifest(policy_dir: str | os.PathLike) -> dict[str, Any]:
    """The ``manifest.json`` of a saved policy set (``{}`` when it has none): ``episode``, ``total_reward``, ..."""
    return _read_json(Path(policy_dir) / "manifest.json")


def _episode_dirs(root: Path) -> list[tuple[int, Path]]:
    """The complete ``root/epNNNNNN/`` folders (a ``manifest.json``: written last), as ``(NNNNNN, dir)``."""
    if not root.is_dir():
        return []
    return [
        (int(p.name[2:]), p)
        for p in sorted(root.iterdir())
        if p.is_dir() and p.name.startswith("ep") and p.name[2:].isdigit() and (p / "manifest.json").is_file()
    ]


def policy_snapshots(run: str | os.PathLike) -> list[tuple[int, Path]]:
    """Complete snapshots ``(last finished episode (0-based), dir)`` of a run, oldest first.

    The whole-team checkpoints with a manifest and ``final/``; ``best/`` is not among them.
    """
    run = Path(run)
    out: list[tuple[int, Path]] = []
    for n, p in _episode_dirs(run / "checkpoints"):
        out.append((n - 1, p))  # a checkpoint's epNNNNNN counts finished episodes
    final = policy_manifest(run / "final")
    if final and "episode" in final:
        out.append((int(final["episode"]), run / "final"))
    return sorted(out, key=lambda x: (x[0], x[1].name))


def policy_candidates(run: str | os.PathLike) -> list[tuple[str, Path]]:
    """The saved policy sets π* may be chosen from, ``(name, dir)``: ``best``, then ``top/epNNNNNN`` by
    episode (without the one that is ``best/``'s episode: the same weights), then ``final`` (the end of the
    run; left out when it is ``best/``'s episode too). Raises ``ValueError`` when the run has no ``best/``."""
    run = Path(run)
    best = run / "best"
    if not (best / "manifest.json").is_file():
        raise ValueError(f"policies: {str(run)!r} has no best/ policy set (expected a train-sac output)")
    best_ep = policy_manifest(best).get("episode")
    out: list[tuple[str, Path]] = [("best", best)]
    for n, p in _episode_dirs(run / "top"):  # a top set's epNNNNNN is its (0-based) episode
        if n != best_ep:
            out.append((f"top/{p.name}", p))
    final = run / "final"
    if (final / "manifest.json").is_file() and policy_manifest(final).get("episode") != best_ep:
        out.append(("final", final))
    return out


def episode_totals(run: str | os.PathLike) -> dict[int, float]:
    """``{episode: total_reward}`` of the run's training episodes (empty without ``episodes.csv``)."""
    path = Path(run) / "episodes.csv"
    if not path.is_file():
        return {}
    with open(path, newline="") as f:
        return {int(r["episode"]): float(r["total_reward"]) for r in csv.DictReader(f)}


def run_complete(run: str | os.PathLike) -> bool:
    """Whether ``run`` is a finished ``train-sac`` output (its manifest says ``"status": "complete"``)."""
    return _read_json(Path(run) / "manifest.json").get("status") == "complete"


def episodes_csv(run: str | os.PathLike) -> Path | None:
    """The run's training log, one row per episode (``None`` when it has none)."""
    path = Path(run) / "episodes.csv"
    return path if path.is_file() else None


def run_arena(run: str | os.PathLike) -> dict[str, Any]:
    """The ``ArenaConfig`` fields the run trained in (its ``config.json``; ``{}`` when there is none)."""
    return dict(_read_json(Path(run) / "config.json").get("arena", {}) or {})


def save_models(manager: Any, directory: str | os.PathLike, info: Mapping[str, Any]) -> Path:
    """Save every learner of ``manager`` (a :class:`mmots.marl.manager.MultiAgentSAC`: its ``models`` and
    ``learner_ids``) as ``<model_id>.zip`` + ``normalization.json`` + ``manifest.json`` (last), atomically
    replacing ``directory`` (written to a temporary sibling, then swapped in)."""
    from mmots.marl.normalize import normalization_of, write_normalization

    directory = Path(directory)
    with atomic_dir(directory, manifest_name=BEST_MANIFEST) as staged:
        norms = {}
        for a, m in manager.models.items():
            m.save(staged.path / f"{a}.zip")
            norms[a] = normalization_of(m)
        first = next(iter(norms.values()))
        write_normalization(staged.path, first)
        staged.manifest = {
            "kind": "mmots.marl.policies",
            "learners": list(manager.models),
            "files": {a: f"{a}.zip" for a in manager.models},
            "normalization": "normalization.json",
            "same_normalization": all(n == first for n in norms.values()),
            "sha256": tree_sha256(staged.path),  # checked by SACExpertPolicy.load
            **dict(info),
        }
        if list(manager.learner_ids) != list(manager.models):  # one shared network (sharing="shared")
            staged.manifest["trained_on"] = list(manager.learner_ids)
    return directory
