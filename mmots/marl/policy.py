"""The stage-1 experts behind the shared :class:`mmots.policy.Policy` interface.

:meth:`SACExpertPolicy.load` opens a policy set saved by the manager: a ``best/`` or ``final/`` folder
(``<agent_id>.zip`` per trained UAV + ``normalization.json`` + ``manifest.json``) or a whole
``train-sac`` output directory (whose ``best/`` it uses: the paper's pi*).

Slot routing: a slot whose agent id was trained uses that UAV's model. For teams larger than the trained
one, ``pursuer_i`` uses the model of trained pursuer ``i mod n_trained`` (pursuers sorted by index), and
likewise for evaders; so a two-pursuer expert flies teams of 3 and 4 with models 0, 1, 0, 1.

The observation normalisation is inside each model (its features extractor), so ``act`` takes physical
observations. Loading unpickles nothing: each zip's actor is rebuilt from its weights and JSON
(:func:`mmots.marl._sb3.load_actor`, actions equal to ``SAC.load``'s); a zip mmots did not write (another
architecture) is refused unless ``trust_pickle=True`` (``--trust-pickle`` on ``mmots evaluate``/``collect``,
or ``MMOTS_TRUST_PICKLE=1`` in the environment, which the flag sets for the worker processes), which runs ``SAC.load``
(cloudpickle: the file's code runs) and says so on stderr. Deterministic by default (the tanh of the Gaussian mean); with ``deterministic=False`` the
Gaussian noise is drawn from the generator given to :meth:`reset` and from nothing else.
"""

from __future__ import annotations

import os
import re
import sys
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.sac.policies import Actor

from mmots._fs import describe_dir
from mmots._manifest import check_listed_files, load_manifest
from mmots._util import TRUST_PICKLE_ENV, one_line, pickle_trusted
from mmots.policy import ACT_DIM, OBS_DIM, Policy

_AGENT = re.compile(r"^(pursuer|evader)_(\d+)$")


def resolve_policy_dir(path: str | os.PathLike) -> Path:
    """The folder holding the ``<agent_id>.zip`` files: ``path`` itself or ``path/best``."""
    p = Path(path)
    if not p.is_dir():
        raise ValueError(f"path: no such directory {str(p)!r}")
    if any(_AGENT.match(z.stem) for z in p.glob("*.zip")):
        return p
    if (p / "best").is_dir():
        return resolve_policy_dir(p / "best")
    raise ValueError(
        f"path: {str(p)!r} is {describe_dir(p)} with no <agent_id>.zip policies (nor a best/ folder); "
        "expected a stage-1 SAC run written by train-sac"
    )


#: the manifest ``kind`` of a whole-team checkpoint, whose ``files`` are ``{name: sha256}`` (a policy set's
#: ``files`` name each agent's zip and its hashes are under ``sha256``)
_CHECKPOINT_KIND = "mmots.marl.checkpoint"


def _listed_hashes(manifest: dict[str, Any]) -> Any:
    if manifest.get("kind") == _CHECKPOINT_KIND:
        return manifest.get("files")
    return manifest.get("sha256")


def _verified_manifest(d: Path, *, run: bool = False) -> dict[str, Any]:
    """The ``manifest.json`` of a policy set, a checkpoint or (``run``) a ``train-sac`` run, its hashes checked.

    ``ValueError`` naming the file when the manifest is unreadable, when a policy set's or checkpoint's
    hashes leave out one of its ``<agent_id>.zip``, or a hashed file is missing or differs. A policy set
    with no manifest or no hashes (a folder of zips mmots did not write) is read with a ``UserWarning``
    saying it is unverified; a run's manifest without hashes is read as it is (its ``best/`` is checked).
    Returns ``{}`` when there is no manifest.
    """
    man = d / "manifest.json"
    manifest = load_manifest(d, "policies")
    if manifest is None:
        if not run:
            _unverified(man, "is missing")
        return {}
    hashes = _listed_hashes(manifest)
    if hashes is None:
        if not run:
            _unverified(man, "lists no SHA-256")
        return manifest
    zips = [] if run else [z.name for z in sorted(d.glob("*.zip")) if _AGENT.match(z.stem)]
    key = "files" if manifest.get("kind") == _CHECKPOINT_KIND else "sha256"
    check_listed_files(d, "policies", hashes, zips, key=key)
    return manifest


def _unverified(man: Path, why: str) -> None:
    warnings.warn(
        f"policies: {str(man)!r} {why}, so the policies beside it are flown unverified "
        "(zips mmots did not write)",
        UserWarning,
        stacklevel=4,
    )


class SACExpertPolicy(Policy):
    """Trained SB3 ``SAC`` models, one per UAV, flown slot by slot (see the module docstring).

    The stage-1 experts as an mmots :class:`~mmots.policy.Policy` (the ``sac`` policy kind); not to be
    confused with SB3's ``SACPolicy``, the actor-critic network module inside each ``SAC``.
    """

    name = "sac"
    #: set by :meth:`load`: the folder's ``manifest.json`` (``{}`` when it has none) and the folder itself
    manifest: dict[str, Any]
    path: Path
    needs_path = True

    @classmethod
    def from_spec(cls, path: str, **kwargs: Any) -> Policy:
        """The ``sac:DIR`` policy kind: :meth:`load` ``DIR``."""
        return cls.load(path, **kwargs)

    def __init__(self, models: Mapping[str, SAC | Actor], deterministic: bool = True):
        if not models:
            raise ValueError("models: at least one trained model is needed")
        for a in models:
            if not _AGENT.match(a):
                raise ValueError(f"models: agent id {a!r} is not of the form pursuer_<i> / evader_<i>")
        self.models = dict(models)
        #: the actor network flown for each trained agent id
        self.actors: dict[str, Actor] = {
            a: (m.actor if isinstance(m, SAC) else m) for a, m in self.models.items()
        }
        self.deterministic = bool(deterministic)
        by_role: dict[str, list[str]] = {}
        for a in sorted(self.models, key=lambda s: (s.split("_")[0], int(s.split("_")[1]))):
            by_role.setdefault(a.split("_")[0], []).append(a)
        self._by_role = by_role
        self.agent_ids: list[str] = []
        self.rng = None
        self._slot_model: list[str] = []

    @classmethod
    def load(
        cls,
        path: str | os.PathLike,
        deterministic: bool = True,
        device: str | None = None,
        trust_pickle: bool = False,
    ) -> SACExpertPolicy:
        """Load every ``<agent_id>.zip`` of a ``best/``/``final/`` folder or of ``<train-sac dir>/best``.

        ``device``: ``cpu``, ``cuda`` or ``auto``; default ``$MMOTS_DEVICE``, else ``cpu``. Only weights and
        JSON are read (see the module docstring); ``trust_pickle`` falls back to ``SAC.load`` for a zip the
        safe reader refuses (running the pickled code in it); so does ``MMOTS_TRUST_PICKLE=1``.
        """
        from mmots._util import resolve_device
        from mmots.marl._sb3 import load_actor

        device = resolve_device(device, default="cpu")
        d = resolve_policy_dir(path)
        if d != Path(path):  # a train-sac run: its own manifest covers its config and episode log
            _verified_manifest(Path(path), run=True)
        manifest = _verified_manifest(d)
        models: dict[str, SAC | Actor] = {}
        for z in sorted(d.glob("*.zip")):
            if not _AGENT.match(z.stem):
                continue
            try:
                models[z.stem] = load_actor(z).to(device)
            except ValueError as e:
                if not pickle_trusted(trust_pickle):
                    raise
                print(
                    f"mmots: warning: {e}; trusted (--trust-pickle or ${TRUST_PICKLE_ENV}=1), so it is "
                    "unpickled, which runs any code it holds",
                    file=sys.stderr,
                )
                try:
                    models[z.stem] = SAC.load(z, device=device)
                except Exception as trusted_error:  # torch's own refusal (UnpicklingError), a broken zip
                    raise ValueError(  # one line, without torch's advice to turn its check off (one_line)
                        f"model {str(z)!r}: SAC.load failed too ({type(trusted_error).__name__}: "
                        f"{one_line(trusted_error)})"
                    ) from trusted_error
        policy = cls(models, deterministic=deterministic)
        policy.manifest = manifest
        policy.path = d
        return policy

    def model_for(self, agent_id: str) -> str:
        """The trained agent id whose model flies ``agent_id`` (own model, else index mod n_trained)."""
        if agent_id in self.models:
            return agent_id
        m = _AGENT.match(agent_id)
        if not m:
            raise ValueError(f"agent_ids: {agent_id!r} is not of the form pursuer_<i> / evader_<i>")
        role, idx = m.group(1), int(m.group(2))
        trained = self._by_role.get(role)
        if not trained:
            raise ValueError(
                f"agent_ids: no trained {role} model for {agent_id!r} (have {sorted(self.models)})"
            )
        return trained[idx % len(trained)]

    def reset(self, agent_ids: Sequence[str], rng: np.random.Generator | None = None) -> None:
        self.agent_ids = list(agent_ids)
        self.rng = rng
        self._slot_model = [self.model_for(a) for a in self.agent_ids]

    @torch.no_grad()
    def act(self, obs: np.ndarray, infos: Sequence[Mapping[str, Any]] | None = None) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        if obs.ndim != 2 or obs.shape[1] != OBS_DIM:
            raise ValueError(f"obs: expected float32 [n_slots, {OBS_DIM}], got shape {obs.shape}")
        if len(obs) != len(self._slot_model):
            raise ValueError(f"obs: {len(obs)} rows for {len(self._slot_model)} slots (call reset first)")
        out = np.zeros((len(obs), ACT_DIM), dtype=np.float32)
        slots = np.asarray(self._slot_model)
        for key in dict.fromkeys(self._slot_model):
            rows = np.flatnonzero(slots == key)
            out[rows] = self._act_model(self.actors[key], obs[rows])
        return out

    def _act_model(self, actor: Actor, obs: np.ndarray) -> np.ndarray:
        x = torch.as_tensor(obs)
        mean, log_std, _ = actor.get_action_dist_params(x)
        if self.deterministic:
            a = torch.tanh(mean)
        else:
            rng = self.rng if self.rng is not None else np.random.default_rng()
            eps = torch.as_tensor(rng.standard_normal(mean.shape).astype(np.float32))
            a = torch.tanh(mean + log_std.exp() * eps)
        # the action space is [-1, 1]^2, so SB3's unscale_action is the identity here
        return np.clip(a.numpy(), -1.0, 1.0)
