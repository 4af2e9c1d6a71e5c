"""One stage-2 model per team size, flown as one policy: the ``team:DIR`` policy kind.

The paper's Fig. 5 shows "the training loss curves of the MAIDT model when the target distance is 8 m and the
number of PUAVs is 4": a model belongs to a team size. A *team directory* holds one saved model per team size
and a ``team.json`` that lists them::

    DIR/team.json   {"kind": "mmots.team", "policy": "dt", "team_sizes": [2, 3, 4], "models": {"2": "n2", ...}}
    DIR/n2/         a dt:/bc: model directory trained on the games of 2 pursuers
    DIR/n3/ ...
    DIR/manifest.json  {"kind": "mmots.team", "files": {"team.json": SHA-256, "n2/model.safetensors": ...}}

The manifest is written last and covers ``team.json`` and every file of every member (their own manifests
included); :class:`TeamPolicy` checks it before flying (:func:`verify_team_dir`: a one-line ``ValueError``
naming the file that differs), so that a swapped or edited member is never flown silently. A team directory
without one (unfinished, or not written by :func:`write_team`) is refused.

:class:`TeamPolicy` picks, at every :meth:`~TeamPolicy.reset`, the model of the number of pursuers it is
asked to fly (the distinct ``pursuer_*`` ids of its slots: a batched evaluation of one cell has one team
size), so the evaluation grid flies each cell with the model of its team size and nothing else changes.
A team size without a model is refused with the sizes there are. The ``team_data`` pipeline stage collects
the tables and :func:`train_team` trains the models (``mmots.pipeline.stages.team``).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mmots._fs import MANIFEST, atomic_write_json, tree_sha256
from mmots._manifest import check_listed_files, load_manifest
from mmots.policy import Policy

TEAM_KIND = "mmots.team"
TEAM_FILE = "team.json"


def team_member_dir(root: str | Path, n_pursuers: int) -> Path:
    """Where the model (or table) of team size ``n_pursuers`` lives under a team directory."""
    return Path(root) / f"n{int(n_pursuers)}"


def read_team(path: str | Path) -> dict[str, Any]:
    """The ``team.json`` of a team directory, checked; a one-line ``ValueError`` when it is not one."""
    root = Path(path)
    f = root / TEAM_FILE
    if not f.is_file():
        raise ValueError(f"team: {str(root)!r} is not a team directory (no {TEAM_FILE})")
    try:
        meta = json.loads(f.read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"team: cannot read {f}: {e}") from e
    from mmots.registry import POLICY_KINDS

    # the members' kind: any registered policy kind (dt and bc are the ones train_team writes)
    policy = meta.get("policy") if isinstance(meta, dict) else None
    if not isinstance(meta, dict) or meta.get("kind") != TEAM_KIND or not isinstance(policy, str):
        raise ValueError(f"team: {f} is not a {TEAM_KIND} file naming the policy kind of its models")
    if policy not in POLICY_KINDS:
        known = ", ".join(POLICY_KINDS.names())
        raise ValueError(f"team: {f}: policy {policy!r} is not a policy kind; known: {known}")
    models = meta.get("models")
    if not isinstance(models, dict) or not models:
        raise ValueError(f"team: {f} lists no models")
    for n, rel in models.items():
        if (
            not str(n).isdigit()
            or not isinstance(rel, str)
            or Path(rel).is_absolute()
            or ".." in Path(rel).parts
        ):
            raise ValueError(f"team: {f}: bad entry {n!r}: {rel!r}")
    return meta


def is_team_dir(path: str | Path) -> bool:
    try:
        read_team(path)
    except ValueError:
        return False
    return True


def write_team(root: str | Path, policy: str, team_sizes: Sequence[int]) -> Path:
    """Write ``team.json`` for the models ``root/n<N>``, then the team's ``manifest.json`` (last: it marks a
    complete team and covers every file, :func:`team_file_hashes`)."""
    sizes = sorted(int(n) for n in team_sizes)
    root = Path(root)
    atomic_write_json(
        root / TEAM_FILE,
        {
            "kind": TEAM_KIND,
            "policy": policy,
            "team_sizes": sizes,
            "models": {str(n): team_member_dir(".", n).name for n in sizes},
        },
    )
    write_team_manifest(root)
    return root / TEAM_FILE


def team_file_hashes(root: str | Path) -> dict[str, str]:
    """``{relative path: sha256}`` of ``team.json`` and every member's files, their manifests included: the
    ``files`` of a team manifest (the pipeline's ``stage.json`` is left out, as in a model's)."""
    from mmots.dt.model import UNHASHED

    return {k: v for k, v in tree_sha256(root, exclude=set(UNHASHED) - {MANIFEST}).items() if k != MANIFEST}


def write_team_manifest(root: str | Path) -> Path:
    """Write (atomically) the ``manifest.json`` of a finished team directory."""
    return atomic_write_json(Path(root) / MANIFEST, {"kind": TEAM_KIND, "files": team_file_hashes(root)})


def verify_team_dir(path: str | Path) -> dict[str, Any]:
    """Check a team directory against its ``manifest.json``; return the manifest.

    ``ValueError`` (one line, naming the file) when the manifest is unreadable, does not cover ``team.json``
    and every listed member's ``config.json`` and ``model.safetensors``, or a listed file is missing or
    differs, and when there is no manifest.
    """
    from mmots.dt.model import MODEL_FILES

    root = Path(path)
    manifest = load_manifest(root, "team")
    if manifest is None:
        raise ValueError(
            f"team: {str(root / MANIFEST)!r} is missing (a team directory is finished by its manifest, last)"
        )
    needed = [TEAM_FILE] + [
        f"{rel}/{name}" for rel in read_team(root)["models"].values() for name in MODEL_FILES
    ]
    check_listed_files(root, "team", manifest.get("files"), needed)
    return manifest


def train_team(
    tables: Mapping[int, str | Path],
    out: str | Path,
    train: Callable[..., Any],
    config: Any,
    *,
    policy: str,
    progress: bool = False,
) -> Path:
    """Train one model per team size: ``train(tables[n], out/n<N>, config)`` (``train_dt`` or ``train_bc``),
    skipping those already finished, then write ``team.json``; returns ``out``."""
    from mmots.dt.model import is_model_dir

    root = Path(out)
    for n, table in sorted(tables.items()):
        member = team_member_dir(root, n)
        if not is_model_dir(member):  # a model is committed atomically: a finished one is reused
            train(str(table), member, config, progress=progress)
    write_team(root, policy, list(tables))
    return root


class TeamPolicy(Policy):
    """Fly the model of each team size (``team:DIR``; see the module docstring).

    ``kwargs`` (``target_return``, ``target_scale``, ``device``) go to every member's ``from_spec``; the
    members are loaded when first needed.
    """

    name = "team"
    needs_path = True

    def __init__(self, path: str | Path, **kwargs: Any) -> None:
        self.path = Path(path)
        self.meta = read_team(self.path)
        self.manifest = verify_team_dir(self.path)
        self.kwargs = dict(kwargs)
        self._members: dict[int, Policy] = {}
        self.active: Policy | None = None
        self.n_pursuers: int | None = None

    @classmethod
    def from_spec(cls, path: str, **kwargs: Any) -> Policy:
        return cls(path, **kwargs)

    @property
    def team_sizes(self) -> list[int]:
        return sorted(int(n) for n in self.meta["models"])

    def member(self, n_pursuers: int) -> Policy:
        """The policy flying teams of ``n_pursuers`` (loaded on first use)."""
        if n_pursuers not in self._members:
            rel = self.meta["models"].get(str(n_pursuers))
            if rel is None:
                raise ValueError(
                    f"team: {str(self.path)!r} has no model for {n_pursuers} pursuers; it has "
                    f"{', '.join(map(str, self.team_sizes))}"
                )
            from mmots.registry import load_policy

            self._members[n_pursuers] = load_policy(f"{self.meta['policy']}:{self.path / rel}", **self.kwargs)
        return self._members[n_pursuers]

    def reset(self, agent_ids: Sequence[str], rng: np.random.Generator | None = None) -> None:
        super().reset(agent_ids, rng)
        team = {a for a in self.agent_ids if str(a).startswith("pursuer")} or set(self.agent_ids)
        self.n_pursuers = len(team)
        self.active = self.member(self.n_pursuers)
        self.active.reset(agent_ids, rng)

    def _require(self) -> Policy:
        if self.active is None:
            raise ValueError("team: reset() must be called before act()")
        return self.active

    def act(self, obs: np.ndarray, infos: Sequence[Mapping[str, Any]] | None = None) -> np.ndarray:
        return self._require().act(obs, infos)

    def observe(self, rewards: np.ndarray, dones: np.ndarray) -> None:
        self._require().observe(rewards, dones)
