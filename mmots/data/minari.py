"""Export an offline dataset as Minari datasets (the Farama format of offline RL data).

Each row of an mmots table (one UAV's trajectory in one episode) becomes one Minari episode of the
per-agent Gymnasium view (:class:`~mmots.envs.single_agent.SingleAgentView`, ``mmots/PursuitEvasion-v0``):
its observation and action spaces, its :class:`gymnasium.envs.registration.EnvSpec` (the arena of the
collection run and the viewed agent, so ``MinariDataset.recover_environment()`` builds the same arena), the
rewards, and the episode's end as Gymnasium says it (``terminations`` from the table's ``terminals``;
``truncations`` true at the last step when the row ended without a terminal of its own: the step limit, or
the episode ended for a teammate). One Minari dataset is written per learner (``per="learner"``: the rows
of one agent id, e.g. each independent SAC learner of stage 1) or per table (``per="table"``: every
pursuer row of a team-size table pooled); ``"auto"`` is per learner for train-mode tables and per table for
game-mode ones.

The table holds ``s_0 .. s_{T-1}`` but not the observation after the last step, which Minari's episodes
carry (``T + 1`` observations): it is the last observation repeated (said in each data card; a final
step is a terminal or a truncation, so no value is bootstrapped from it in a terminal). Datasets are
written in Minari's ``arrow`` format under ``root`` (what ``MINARI_DATASETS_PATH`` names for
``minari.load_dataset``); Minari refuses a dataset id that exists, and so does this export, before it
writes anything. Needs the ``minari`` extra (``pip install 'mmots[minari]'``).
"""

from __future__ import annotations

import os
import re
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Literal

import numpy as np

from mmots.data.io import load_dataset, read_manifest

#: the Gymnasium id and entry point of the per-agent view every exported episode is an episode of
VIEW_ID = "mmots/PursuitEvasion-v0"
VIEW_ENTRY_POINT = "mmots.envs.single_agent:SingleAgentView"
Per = Literal["auto", "learner", "table"]


def _require_minari() -> Any:
    try:
        import minari
    except ImportError as e:  # the optional extra, as Gymnasium's DependencyNotInstalled says it
        raise ImportError(
            "export-minari needs the minari package: pip install 'mmots[minari]' (or pip install minari)"
        ) from e
    return minari


@contextmanager
def _datasets_path(root: Path) -> Iterator[None]:
    """``MINARI_DATASETS_PATH=root`` while Minari writes (it reads the variable on every call)."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        yield
    finally:
        if old is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def default_name(path: str | Path) -> str:
    """The dataset part of the Minari ids of a table: its folder below ``datasets/`` joined by ``-``
    (``results/datasets/team-seed0/n2`` -> ``team-seed0-n2``), else its folder name."""
    parts = Path(path).resolve().parts
    if "datasets" in parts[:-1]:
        parts = parts[len(parts) - parts[::-1].index("datasets") :]
    else:
        parts = parts[-1:]
    return re.sub(r"[^\w.-]+", "-", "-".join(parts))


def view_spec(env_config: dict[str, Any], agent: str) -> Any:
    """The ``EnvSpec`` of the per-agent view of ``agent`` in the arena ``env_config`` (an ``ArenaConfig`` dict)."""
    from gymnasium.envs.registration import EnvSpec

    return EnvSpec(
        id=VIEW_ID,
        entry_point=VIEW_ENTRY_POINT,
        kwargs={"config": dict(env_config), "agent": agent},
        disable_env_checker=True,
    )


def episode_buffer(row: dict[str, Any], episode: int) -> Any:
    """One table row as a Minari ``EpisodeBuffer`` (see the module docstring for the final observation)."""
    from minari.data_collector import EpisodeBuffer

    obs = np.asarray(row["observations"], dtype=np.float32)
    terminals = np.asarray(row["terminals"], dtype=bool)
    truncations = np.zeros(len(terminals), dtype=bool)
    if len(terminals) and not terminals[-1]:
        truncations[-1] = True
    return EpisodeBuffer(
        id=episode,
        seed=int(row["seed"]),
        observations=np.concatenate([obs, obs[-1:]]),
        actions=np.asarray(row["actions"], dtype=np.float32),
        rewards=list(np.asarray(row["rewards"], dtype=np.float32)),
        terminations=list(terminals),
        truncations=list(truncations),
    )


def _card(manifest: dict[str, Any], source: str, dataset_id: str, rows: int, what: str) -> str:
    cfg = manifest.get("config", {})
    env = cfg.get("env", {})
    pols = ", ".join(f"`{t}`: `{p.get('spec')}`" for t, p in manifest.get("policies", {}).items())
    return "\n".join(
        [
            f"# {dataset_id}",
            "",
            f"Multi-UAV pursuit-evasion (mmots, a reproduction of MMOTS): {what}, exported from the mmots "
            f"dataset `{source}` (content SHA-256 `{manifest.get('content_sha256')}`).",
            "",
            f"- episodes: {rows}, one per (episode, UAV) row of the table: the UAV's own trajectory in the "
            f"per-agent Gymnasium view `{VIEW_ID}` (observation: 28 float32 in physical units: 24 lidar "
            "distances (m), distance to target (m), min lidar (m), heading and bearing (rad); action: 2 "
            "float32 in [-1, 1], fractions of the acceleration and yaw-acceleration limits; dt 0.5 s)",
            f"- collected in `{cfg.get('mode')}` mode with {env.get('n_pursuers')} pursuers and "
            f"{env.get('n_evaders')} evader(s) (`{env.get('evader')}`), capture distance "
            f"{env.get('capture_distance')} m, base seed {cfg.get('seed')}; policies: {pols}",
            "- rewards: eq. (22) of the paper (collision -500, capture +80, +-2 for closing or opening the "
            "distance); each episode's `seed` is the env reset seed of its mmots episode",
            "- terminations: the table's terminals (collision, or capture in game mode); truncations: true at "
            "the last step of an episode that ended without a terminal of its own (step limit, or the game "
            "ended for a teammate)",
            "- the observation after the last step is not recorded by mmots: the last observation is repeated",
            "- the env spec builds the same arena for the viewed UAV; its teammates fly the scripted pursuer "
            "there (the recorded teammates flew the policies above)",
            "",
        ]
    )


def export_minari(
    dataset: str | Path,
    root: str | Path,
    *,
    namespace: str = "mmots",
    name: str | None = None,
    per: Per = "auto",
    role: str = "pursuer",
) -> list[str]:
    """Write the rows of ``role`` of the mmots dataset at ``dataset`` as Minari datasets under ``root``;
    returns their ids (``NAMESPACE/pursuit-evasion/NAME[-AGENT]-v0``; ``name`` default
    :func:`default_name`). ``ValueError`` naming the field for a bad ``per``/``role``/``name`` or an id that
    exists already (nothing is written then)."""
    if per not in ("auto", "learner", "table"):
        raise ValueError(f"per: expected auto, learner or table, got {per!r}")
    if role not in ("pursuer", "evader"):
        raise ValueError(f"role: expected pursuer or evader, got {role!r}")
    name = name if name is not None else default_name(dataset)
    if not re.fullmatch(r"[\w.-]+", name) or not re.fullmatch(r"[\w.-]+", namespace):
        raise ValueError(f"name: letters, digits, '_', '.', '-' only, got {namespace!r}/{name!r}")
    minari = _require_minari()
    manifest = read_manifest(dataset)
    table = load_dataset(dataset)
    mode = manifest.get("config", {}).get("mode")
    if per == "auto":
        per = "learner" if mode == "train" else "table"
    roles = np.asarray(table["role"])
    agents = np.asarray(table["agent_id"])
    picked = np.flatnonzero(roles == role)
    if not len(picked):
        raise ValueError(f"role: the dataset {str(dataset)!r} has no {role} rows")
    groups: dict[str, np.ndarray] = (
        {str(a): picked[agents[picked] == a] for a in sorted(set(agents[picked].tolist()))}
        if per == "learner"
        else {"": picked}
    )
    ids = {key: f"{namespace}/pursuit-evasion/{name}{'-' + key if key else ''}-v0" for key in groups}
    root = Path(root)
    taken = [i for i in ids.values() if (root / i).exists()]
    if taken:
        raise ValueError(f"out: the Minari dataset {taken[0]!r} exists under {str(root)!r} (not replaced)")
    env_cfg = manifest["config"]["env"]
    algorithm = "; ".join(f"{t}: {p.get('name')}" for t, p in manifest.get("policies", {}).items())
    written = []
    with _datasets_path(root):
        for key, idx in groups.items():
            agent = key or next(a for a in sorted(set(agents[idx].tolist())))
            rows = [table[int(i)] for i in idx]
            what = (
                f"the {role} rows of {key}"
                if key
                else f"every {role} row (team of {env_cfg.get('n_pursuers')})"
            )
            spec = view_spec(env_cfg, str(agent))
            with warnings.catch_warnings():  # Minari's advice to give a code permalink and an e-mail
                warnings.filterwarnings("ignore", message=r"`(code_permalink|author_email)` is set to None")
                minari.create_dataset_from_buffers(
                    dataset_id=ids[key],
                    buffer=[episode_buffer(r, e) for e, r in enumerate(rows)],
                    env=spec,  # its spaces are the view's
                    eval_env=spec,
                    algorithm_name=algorithm or None,
                    author="mmots",
                    description=_card(manifest, str(dataset), ids[key], len(rows), what),
                    data_format="arrow",
                    requirements=["mmots"],
                )
            written.append(ids[key])
    return written
