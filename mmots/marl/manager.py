"""The lock-step multi-agent manager: real stable-baselines3 ``SAC`` learners, one per UAV or one shared.

:class:`MultiAgentSAC` steps a PettingZoo ``ParallelEnv`` and gives every learner exactly the
transitions of its own UAVs. It does not re-implement SAC: each step replays, per learner, what
``OffPolicyAlgorithm.collect_rollouts`` / ``learn`` do for a vector environment, through
:class:`mmots.marl._sb3.Learner` (SB3's public API only) — sample an action -> (joint ``env.step``) ->
count the step, per-learner ``callback.on_step``, store the transition (``replay_buffer.add``) -> episode
bookkeeping / logs, and at the end of every ``train_freq`` chunk ``on_rollout_end`` +
``train(gradient_steps, batch_size)``. Each learner keeps its own networks, replay buffer, entropy
coefficient, logger and SB3 callbacks; ``SAC.load`` opens its saved zip.

Two ways to share (``sharing``), one loop:

- ``"independent"`` (the paper's MAISAC): one SAC per learning UAV, fed that UAV's transitions.
- ``"shared"`` (the parameter-sharing baseline most PettingZoo users train first): ONE SAC for every
  pursuer, fed all of them as the rows of one step (``n_envs`` = pursuers; its replay buffer has a column
  per pursuer), as SB3 trains on a vector env of one sub-environment per pursuer. Kept on equal terms with
  MAISAC: the same arena (train mode, where every pursuer ends the episode together; other modes are a
  ``ValueError``) and budget in *joint* steps and episodes; the same update-to-data ratio (one gradient
  step per transition: ``gradient_steps`` and ``learning_starts`` are multiplied by the number of pursuers,
  :func:`shared_sac_kwargs`; ``buffer_size`` and ``batch_size`` are used as given); seeded with
  ``learner_seed(seed, 0)`` as MAISAC's first learner. The network is saved as ``pursuer_0.zip``
  (:data:`SHARED_ID`): ``sac:DIR`` routes ``pursuer_i`` to trained pursuer ``i mod 1 = 0``, so every
  pursuer of a team of any size flies it; ``manifest.json`` of a policy set lists ``trained_on``. Its
  actions reach the env in the action space's dtype (float32), as a vector env hands each sub-environment
  its row.

Each SAC is built on a placeholder Gymnasium env that only carries the agent's spaces (the manager, not
SB3, steps the real environment). Observations reach the networks normalised by
:class:`mmots.marl.normalize.ObsNormalizer` (the features extractor), so replay buffers hold the physical
observations the environment produced.

Randomness: the run ``seed`` seeds every learner (``seed + 1000 * i``), then the global python/numpy/torch
generators SB3 draws from (action sampling and replay sampling), and every episode resets the
environment with its own seed drawn from ``numpy.random.SeedSequence([seed, episode])``, so an episode
boundary needs no environment state to resume. Fixed (non-learning) policies get
``numpy.random.default_rng([seed, episode, slot])``.
"""

from __future__ import annotations

import copy
import json
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any, TypedDict, cast

import gymnasium as gym
import numpy as np
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import HumanOutputFormat, Logger, configure
from stable_baselines3.common.type_aliases import MaybeCallback
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import DummyVecEnv

from mmots.marl._sb3 import Learner, ProgressSchedule, sac_arguments
from mmots.marl.normalize import normalizer_policy_kwargs, scaling_from_space
from mmots.policy import Policy, as_policy

#: SAC keyword arguments of the paper's Table 1 plus our measured choices (see ``mmots.marl``).
DEFAULT_SAC_KWARGS: dict[str, Any] = {
    "learning_rate": 3e-4,
    "gamma": 0.99,
    "tau": 0.01,
    "ent_coef": "auto_0.2",
    "buffer_size": 500_000,
    "batch_size": 256,
    "learning_starts": 1000,
    "train_freq": 1,
    "gradient_steps": 1,
    "policy_kwargs": {"net_arch": [64, 64]},
}

#: the keyword arguments of SAC.__init__ that a config may set
SAC_PARAMS = sac_arguments() - {"env"}
_FORBIDDEN = {"env", "device", "tensorboard_log"}
#: how the learners share networks (see the module docstring)
SHARING = ("independent", "shared")
#: the model name of the shared network in ``best/``, ``final/`` and checkpoints (what ``sac:DIR`` routes to)
SHARED_ID = "pursuer_0"


def learner_seed(seed: int, index: int) -> int:
    """The SB3 seed of learner ``index`` in a run seeded with ``seed``."""
    return int(seed) + 1000 * int(index)


def episode_seed(seed: int, episode: int) -> int:
    """The environment reset seed of episode ``episode`` (0-based) in a run seeded with ``seed``."""
    return int(np.random.SeedSequence([int(seed), int(episode)]).generate_state(1, dtype=np.uint32)[0])


def merge_sac_kwargs(*layers: Mapping[str, Any] | None) -> dict[str, Any]:
    """Merge SAC keyword layers (later wins; ``policy_kwargs`` merged key by key), validating the names."""
    out: dict[str, Any] = {}
    for layer in layers:
        if layer is None:
            continue
        if not isinstance(layer, Mapping):
            raise ValueError(f"sac_kwargs: expected a mapping, got {layer!r}")
        for key, value in layer.items():
            if key in _FORBIDDEN:
                raise ValueError(f"sac_kwargs.{key}: set by the manager, not allowed here (got {value!r})")
            if key not in SAC_PARAMS:
                raise ValueError(f"sac_kwargs.{key}: not a stable_baselines3.SAC argument (got {value!r})")
            if key == "policy_kwargs":
                if value is not None and not isinstance(value, Mapping):
                    raise ValueError(f"sac_kwargs.policy_kwargs: expected a mapping, got {value!r}")
                out["policy_kwargs"] = {**out.get("policy_kwargs", {}), **dict(value or {})}
            else:
                out[key] = value
    _check_sac_values(out)
    return out


def _check_sac_values(kw: Mapping[str, Any]) -> None:
    def num(name: str, lo: float, hi: float | None = None, integer: bool = False) -> None:
        if name not in kw:
            return
        v = kw[name]
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)
        ok = ok and v >= lo and (hi is None or v <= hi) and (not integer or float(v).is_integer())
        if not ok:
            rng = f"[{lo}, {hi}]" if hi is not None else f">= {lo}"
            raise ValueError(
                f"sac_kwargs.{name}: expected a {'integer' if integer else 'number'} {rng}, got {v!r}"
            )

    if not callable(kw.get("learning_rate")):
        num("learning_rate", 1e-12)
    num("gamma", 0.0, 1.0)
    num("tau", 0.0, 1.0)
    num("buffer_size", 1, integer=True)
    num("batch_size", 1, integer=True)
    num("learning_starts", 0, integer=True)
    num("gradient_steps", -1, integer=True)
    tf = kw.get("train_freq", 1)
    unit_ok = True
    if isinstance(tf, (list, tuple)):
        unit_ok = len(tf) == 2 and tf[1] in ("step", "episode")
        tf = tf[0] if len(tf) else None
    if not unit_ok or not isinstance(tf, int) or isinstance(tf, bool) or tf < 1:
        raise ValueError(
            f"sac_kwargs.train_freq: expected an int >= 1 or (int, 'step'|'episode'), got {kw.get('train_freq')!r}"
        )
    ec = kw.get("ent_coef", "auto")
    if isinstance(ec, str):
        if not (ec == "auto" or (ec.startswith("auto_") and _is_pos_float(ec[5:]))):
            raise ValueError(
                f"sac_kwargs.ent_coef: expected 'auto', 'auto_<float>' or a number > 0, got {ec!r}"
            )
    elif not (isinstance(ec, (int, float)) and ec > 0):
        raise ValueError(f"sac_kwargs.ent_coef: expected 'auto', 'auto_<float>' or a number > 0, got {ec!r}")
    arch = kw.get("policy_kwargs", {}).get("net_arch")
    if arch is not None and not (
        isinstance(arch, (list, dict))
        and all(isinstance(w, int) and w > 0 for w in (arch if isinstance(arch, list) else []))
    ):
        raise ValueError(f"sac_kwargs.policy_kwargs.net_arch: expected a list of positive ints, got {arch!r}")


def shared_sac_kwargs(sac_kwargs: Mapping[str, Any] | None, n_pursuers: int) -> dict[str, Any]:
    """The SB3 ``SAC`` keyword arguments of the shared learner: ``learning_starts`` and ``gradient_steps``
    (when > 0) times ``n_pursuers`` (see the module docstring); ``train_freq`` must count steps."""
    kw = merge_sac_kwargs(DEFAULT_SAC_KWARGS, sac_kwargs)
    tf = kw.get("train_freq", 1)
    if isinstance(tf, (list, tuple)) and tf[1] != "step":
        raise ValueError(f"sac_kwargs.train_freq: a vector env needs steps, not {tf!r}")
    kw["learning_starts"] = int(kw.get("learning_starts", 100)) * n_pursuers
    gs = int(kw.get("gradient_steps", 1))
    kw["gradient_steps"] = gs * n_pursuers if gs > 0 else gs
    return kw


def _is_pos_float(s: str) -> bool:
    try:
        return float(s) > 0
    except ValueError:
        return False


class _SpacesOnlyEnv(gym.Env):
    """Placeholder env carrying one agent's spaces; the manager, not SB3, steps the real environment."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, observation_space: gym.Space, action_space: gym.Space):
        self.observation_space = observation_space
        self.action_space = action_space

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        shape = cast("tuple[int, ...]", self.observation_space.shape)  # the agents' spaces are Boxes
        return np.zeros(shape, dtype=self.observation_space.dtype), {}

    def step(self, action):
        raise RuntimeError("this placeholder env is stepped by MultiAgentSAC, not by SB3")


def placeholder_env(env: Any, agent: str) -> _SpacesOnlyEnv:
    """A spaces-only Gymnasium env for ``agent`` of a ParallelEnv (own copies of the spaces and RNGs)."""
    return _SpacesOnlyEnv(copy.deepcopy(env.observation_space(agent)), copy.deepcopy(env.action_space(agent)))


class _EpisodeTally(TypedDict):
    """The running totals of the joint episode in progress (``MultiAgentSAC._ep``)."""

    seed: int
    length: int
    returns: dict[str, float]
    captures: dict[str, int]
    collisions: dict[str, int]
    lengths: dict[str, int]
    t0: float
    terminated: bool
    truncated: bool


@dataclass
class EpisodeRecord:
    """One finished joint episode (returns in reward units, length in env steps)."""

    episode: int
    length: int
    total_reward: float
    """sum of the learners' returns (the paper's 'total reward')"""
    returns: dict[str, float]
    captures: dict[str, int]
    collisions: dict[str, int]
    num_timesteps: int
    """joint env steps at the end of the episode"""
    seed: int
    terminated: bool
    truncated: bool
    wall_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)


class TeamCallback:
    """A callback on the joint episode; subclasses override the ``on_*`` hooks they need.

    ``on_step`` (after every joint step) and ``on_episode_end`` return ``False`` to stop training.
    ``state_dict``/``load_state_dict`` let checkpoints carry the callback's state (e.g. the best return).
    """

    manager: MultiAgentSAC

    def init_callback(self, manager: MultiAgentSAC) -> None:
        self.manager = manager

    def on_training_start(self) -> None:  # noqa: B027 - optional hook
        pass

    def on_step(self) -> bool:
        return True

    def on_episode_end(self, record: EpisodeRecord) -> bool:
        return True

    def on_training_end(self) -> None:  # noqa: B027 - optional hook
        pass

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:  # noqa: B027 - optional hook
        pass


def check_budget(total_timesteps: int | None, episodes: int | None) -> None:
    """A stage-1 budget is exactly one of ``total_timesteps`` (joint env steps) and ``episodes``, an integer >= 1."""
    if (total_timesteps is None) == (episodes is None):
        raise ValueError(
            f"total_timesteps: give exactly one of total_timesteps and episodes "
            f"(got total_timesteps={total_timesteps!r}, episodes={episodes!r})"
        )
    for name, v in (("total_timesteps", total_timesteps), ("episodes", episodes)):
        if v is not None and (not isinstance(v, int) or isinstance(v, bool) or v < 1):
            raise ValueError(f"{name}: expected an integer >= 1, got {v!r}")


class MultiAgentSAC:
    """SB3 ``SAC`` learners trained in lock-step on ``env``: one per agent in ``learners``
    (``sharing="independent"``) or one for every pursuer (``sharing="shared"``).

    Args:
        env: a PettingZoo ``ParallelEnv`` (e.g. ``pursuit_evasion_v0.parallel_env(mode="train", ...)``).
        learners: agent ids that learn; default all ``pursuer_*`` agents (with ``shared``: those, no other).
        sac_kwargs: SAC keyword arguments shared by all learners, over :data:`DEFAULT_SAC_KWARGS`
            (with ``shared``: scaled by :func:`shared_sac_kwargs`).
        agent_sac_kwargs: per-agent overrides ``{agent_id: {...}}`` (independent learners only).
        fixed_policies: ``{agent_id: Policy | callable | "KIND:PATH"}`` for agents driven by fixed policies;
            agents that are neither learners nor fixed are left out of ``step`` (the environment flies them,
            e.g. the static evaders of stage 1). Independent learners only.
        seed: the run seed (see the module docstring).
        tensorboard_log: directory for per-learner TensorBoard logs (``<dir>/<agent_id>/``; the shared
            learner's ``<dir>/shared/``), or None.
        arena: the ``ArenaConfig`` (only used for physical bounds where the observation space is unbounded).
        models: already built/loaded ``{model_id: SAC}`` (model ids: the learners, or :data:`SHARED_ID`);
            skips construction. A model's ``stats_window_size`` must be the configured one (default 100).
        device: the torch device of the learners built here (``cpu``, ``cuda``; ``mmots._util.resolve_device``).
        sharing: ``"independent"`` or ``"shared"`` (:data:`SHARING`, the module docstring).

    ``models`` maps model ids to the SACs, ``groups`` model ids to the agents each one flies and learns for.
    """

    def __init__(
        self,
        env: Any,
        learners: Sequence[str] | None = None,
        sac_kwargs: Mapping[str, Any] | None = None,
        agent_sac_kwargs: Mapping[str, Mapping[str, Any]] | None = None,
        fixed_policies: Mapping[str, Any] | None = None,
        seed: int = 0,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        arena: Any | None = None,
        models: Mapping[str, SAC] | None = None,
        device: str = "cpu",
        sharing: str = "independent",
    ):
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise ValueError(f"seed: expected an integer >= 0, got {seed!r}")
        if sharing not in SHARING:
            raise ValueError(f"sharing: expected one of {SHARING}, got {sharing!r}")
        self.env = env
        self.seed = seed
        self.device = device
        self.verbose = verbose
        self.tensorboard_log = tensorboard_log
        self.sharing = sharing
        possible = list(env.possible_agents)
        pursuers = [a for a in possible if a.startswith("pursuer")]
        if sharing == "shared":
            self._check_shared(env, learners, fixed_policies, agent_sac_kwargs, pursuers)
        if learners is None:
            learners = pursuers
        learners = list(learners)
        if not learners:
            raise ValueError(f"learners: at least one learning agent is needed, got {learners!r}")
        for a in learners:
            if a not in possible:
                raise ValueError(f"learners: unknown agent {a!r}; the env has {possible}")
        if len(set(learners)) != len(learners):
            raise ValueError(f"learners: duplicate agent ids in {learners!r}")
        self.learner_ids: list[str] = learners
        self.fixed_policies: dict[str, Policy] = {}
        self.fixed_specs: dict[str, str] = {}
        for a, pol in dict(fixed_policies or {}).items():
            if a not in possible:
                raise ValueError(f"fixed_policies: unknown agent {a!r}; the env has {possible}")
            if a in learners:
                raise ValueError(f"fixed_policies: agent {a!r} is also a learner")
            if isinstance(pol, str):
                from mmots.registry import load_policy

                self.fixed_specs[a] = pol
                pol = load_policy(pol)
            else:
                self.fixed_specs[a] = getattr(pol, "name", type(pol).__name__)
            self.fixed_policies[a] = as_policy(pol)
        for a in pursuers:
            if a not in learners and a not in self.fixed_policies:
                raise ValueError(
                    f"fixed_policies: pursuer {a!r} is neither a learner nor given a fixed policy "
                    "(the environment needs an action for every pursuer)"
                )
        agent_sac_kwargs = dict(agent_sac_kwargs or {})
        for a in agent_sac_kwargs:
            if a not in learners:
                raise ValueError(f"agent_sac_kwargs: {a!r} is not a learner ({learners})")
        #: model id -> the agents it flies (their rows, in this order)
        self.groups: dict[str, list[str]]
        if sharing == "shared":
            self.groups = {SHARED_ID: list(learners)}
            self.sac_kwargs = shared_sac_kwargs(sac_kwargs, len(learners))
            self.agent_sac_kwargs = {SHARED_ID: self.sac_kwargs}
        else:
            self.groups = {a: [a] for a in learners}
            self.sac_kwargs = merge_sac_kwargs(DEFAULT_SAC_KWARGS, sac_kwargs)
            self.agent_sac_kwargs = {
                a: merge_sac_kwargs(self.sac_kwargs, agent_sac_kwargs.get(a)) for a in learners
            }
        self.arena = arena
        if models is not None:
            missing = [m for m in self.groups if m not in models]
            if missing:
                raise ValueError(f"models: no model for {missing}")
            self.models: dict[str, SAC] = {m: models[m] for m in self.groups}
        else:
            self.models = {m: self._build(m, i) for i, m in enumerate(self.groups)}
        for mid, m in self.models.items():
            if tensorboard_log is not None:
                m.set_logger(self._make_logger(mid))
            else:
                try:
                    m.logger  # noqa: B018 - a logger the caller set is kept
                except AttributeError:  # SB3's learn would set up this one (no files, stdout if verbose)
                    m.set_logger(Logger(None, [HumanOutputFormat(sys.stdout)] if verbose else []))
        self.learners: dict[str, Learner] = {
            mid: Learner(m, int(self.agent_sac_kwargs[mid].get("stats_window_size", 100)))
            for mid, m in self.models.items()
        }
        for mid, lr in self.learners.items():
            if lr.n_envs != len(self.groups[mid]):
                raise ValueError(
                    f"models.{mid}: built on {lr.n_envs} sub-environments, it learns for {self.groups[mid]}"
                )
        # counters: joint env steps and finished joint episodes
        self.num_timesteps = 0
        self.num_episodes = 0
        self._in_episode = False
        self._started = False
        self.team_callbacks: list[TeamCallback] = []
        self._wall_offset = 0.0  # training wall-clock (s) of earlier processes of a resumed run
        self._learn_t0: float | None = None

    @staticmethod
    def _check_shared(
        env: Any,
        learners: Sequence[str] | None,
        fixed_policies: Mapping[str, Any] | None,
        agent_sac_kwargs: Mapping[str, Any] | None,
        pursuers: list[str],
    ) -> None:
        if learners is not None and list(learners) != pursuers:
            raise ValueError(
                f"learners: a shared network learns for every pursuer {pursuers}, got {learners!r}"
            )
        if fixed_policies:
            raise ValueError(
                f"fixed_policies: not supported with sharing='shared', got {dict(fixed_policies)!r}"
            )
        if agent_sac_kwargs:
            raise ValueError(
                f"agent_sac_kwargs: not supported with sharing='shared', got {agent_sac_kwargs!r}"
            )
        mode = getattr(getattr(env, "config", None), "mode", None)
        if mode != "train":
            raise ValueError(
                f"arena.mode: parameter sharing needs 'train' (every pursuer ends the episode together), "
                f"got {mode!r}"
            )

    @property
    def in_episode(self) -> bool:
        """Whether a joint episode is under way (checkpoints are taken only between episodes)."""
        return self._in_episode

    @property
    def wall_offset_s(self) -> float:
        """Training wall-clock (s) of the earlier processes of a resumed run."""
        return self._wall_offset

    @property
    def wall_s(self) -> float:
        """Training wall-clock of the run so far (s), across resumed processes."""
        now = 0.0 if self._learn_t0 is None else time.perf_counter() - self._learn_t0
        return self._wall_offset + now

    @classmethod
    def from_arena(cls, arena: Any | None = None, **kwargs: Any) -> MultiAgentSAC:
        """Build on ``pursuit_evasion_v0.parallel_env(config=arena)`` (an ``ArenaConfig``, a dict or None)."""
        from mmots.envs import pursuit_evasion_v0
        from mmots.envs.config import make_config

        cfg = make_config(arena)
        return cls(pursuit_evasion_v0.parallel_env(config=cfg), arena=cfg, **kwargs)

    def save(self, directory: str | Any, info: Mapping[str, Any] | None = None) -> Any:
        """Save every learner as ``<model_id>.zip`` + ``normalization.json`` + ``manifest.json`` (atomic)."""
        from mmots.marl.outputs import save_models

        return save_models(
            self, directory, {"num_timesteps": self.num_timesteps, "seed": self.seed, **(info or {})}
        )

    @classmethod
    def load(cls, directory: str | Any, env: Any, device: str = "cpu", **kwargs: Any) -> MultiAgentSAC:
        """Rebuild a manager of independent learners on ``env`` from a folder written by :meth:`save`
        (models only: empty replay buffers and fresh counters; use :func:`mmots.marl.load_checkpoint` to
        continue a run exactly).

        Nothing is unpickled: each learner is built with the settings its zip records as plain JSON
        (``net_arch``, learning rate, buffer and batch sizes, ...; SB3 pickles ``train_freq``, so it is the
        default or ``kwargs``' ``sac_kwargs``) and its weights are put back (:mod:`mmots.marl._sb3`)."""
        from pathlib import Path

        from mmots.marl._sb3 import restore_sac, saved_sac_kwargs

        d = Path(directory)
        learners = json.loads((d / "manifest.json").read_text())["learners"]
        # built from each zip's plain JSON settings and weights: nothing is unpickled (mmots.marl._sb3)
        agent_kw = {a: saved_sac_kwargs(d / f"{a}.zip") for a in learners}
        team = cls(env, learners=learners, agent_sac_kwargs=agent_kw, device=device, **kwargs)
        for a in learners:
            restore_sac(team.models[a], d / f"{a}.zip", {}, team.learners[a].window)
        return team

    # -- construction ---------------------------------------------------------------------------------
    def _build(self, mid: str, index: int) -> SAC:
        kw = dict(self.agent_sac_kwargs[mid])
        pk = dict(kw.pop("policy_kwargs", {}) or {})
        policy = kw.pop("policy", "MlpPolicy")
        agents = self.groups[mid]
        penv: gym.Env | DummyVecEnv
        if self.sharing == "shared":  # one sub-environment per pursuer: a replay-buffer column each
            penv = DummyVecEnv([partial(placeholder_env, self.env, a) for a in agents])
        else:
            penv = placeholder_env(self.env, agents[0])
        if "features_extractor_class" not in pk:
            offset, scale = scaling_from_space(penv.observation_space, self.arena)
            pk.update(normalizer_policy_kwargs(offset, scale))
        if callable(kw.get("learning_rate")):  # read at the learner's progress (mmots.marl._sb3)
            kw["learning_rate"] = ProgressSchedule(kw["learning_rate"])
        kw.setdefault("seed", learner_seed(self.seed, index))
        return SAC(policy, penv, policy_kwargs=pk, device=self.device, verbose=self.verbose, **kw)

    def _make_logger(self, mid: str) -> Logger:
        fmts = ["tensorboard"] + (["stdout"] if self.verbose else [])
        name = "shared" if self.sharing == "shared" else mid
        return configure(f"{self.tensorboard_log}/{name}", fmts)

    # -- the lock-step loop ---------------------------------------------------------------------------
    def learn(
        self,
        total_timesteps: int | None = None,
        episodes: int | None = None,
        callbacks: Sequence[TeamCallback] | None = None,
        agent_callbacks: Mapping[str, MaybeCallback] | None = None,
        log_interval: int = 1,
        reset_num_timesteps: bool | None = None,
    ) -> MultiAgentSAC:
        """Train until ``total_timesteps`` joint steps or ``episodes`` finished episodes in all (totals,
        counted from the start of the run, so a resumed run continues to the same budget).

        ``agent_callbacks[model_id]`` are ordinary SB3 callbacks (a ``BaseCallback``, a list, or a
        ``CallbackList``) for that learner; ``callbacks`` are :class:`TeamCallback` objects.
        """
        check_budget(total_timesteps, episodes)
        if not isinstance(log_interval, int) or log_interval < 1:
            raise ValueError(f"log_interval: expected an integer >= 1, got {log_interval!r}")
        agent_callbacks = dict(agent_callbacks or {})
        for a in agent_callbacks:
            if a not in self.models:
                raise ValueError(f"agent_callbacks: {a!r} is not a learner ({list(self.models)})")
        fresh = (not self._started) if reset_num_timesteps is None else bool(reset_num_timesteps)
        if fresh:
            self._wall_offset = 0.0
            self.num_timesteps = 0
            self.num_episodes = 0
            self._in_episode = False
            # one seeding point for the global generators SB3 draws from (actions, replay sampling)
            set_random_seed(self.seed)
        self._started = True
        max_steps = int(getattr(getattr(self.env, "config", None), "max_steps", 3000))
        if total_timesteps is not None:
            budget = total_timesteps
        else:
            assert episodes is not None  # exactly one of the two is given (checked above)
            budget = episodes * max_steps
        team = list(callbacks or [])
        self.team_callbacks = team
        self._learn_t0 = time.perf_counter()
        sb3_cbs: dict[str, BaseCallback] = {}
        for mid, lr in self.learners.items():
            # the run's budget in the learner's steps (one per row), the same for straight and resumed runs
            sb3_cbs[mid] = lr.begin_learn(budget * lr.n_envs, agent_callbacks.get(mid), fresh=fresh)
        for mid, cb in sb3_cbs.items():
            cb.on_training_start(
                {"self": self.models[mid], "total_timesteps": budget * self.learners[mid].n_envs}, globals()
            )
        for tc in team:
            tc.init_callback(self)
            tc.on_training_start()

        def budget_left() -> bool:
            if total_timesteps is not None:
                return self.num_timesteps < total_timesteps
            assert episodes is not None
            return self.num_episodes < episodes

        go = True
        while go and budget_left():
            if not self._in_episode:
                self._reset_episode()
            go = self._joint_step(log_interval)
            for tc in team:
                go = tc.on_step() is not False and go
            if not self._in_episode:  # the joint episode just ended
                record = self._last_record
                for tc in team:
                    go = tc.on_episode_end(record) is not False and go
        for cb in sb3_cbs.values():
            cb.on_training_end()
        for tc in team:
            tc.on_training_end()
        return self

    def _reset_episode(self) -> None:
        ep_seed = episode_seed(self.seed, self.num_episodes)
        obs, infos = self.env.reset(seed=ep_seed)
        self._obs = obs
        self._infos = infos
        for mid, lr in self.learners.items():
            lr.begin_episode(np.stack([np.asarray(obs[a], dtype=np.float32) for a in self.groups[mid]]))
        for k, (a, pol) in enumerate(self.fixed_policies.items()):
            pol.reset([a], rng=np.random.default_rng([self.seed, self.num_episodes, k]))
        self._active = set(self.learner_ids)
        agents = list(self.env.possible_agents)
        self._ep: _EpisodeTally = {
            "seed": ep_seed,
            "length": 0,
            "returns": dict.fromkeys(agents, 0.0),
            "captures": dict.fromkeys(agents, 0),
            "collisions": dict.fromkeys(agents, 0),
            "lengths": dict.fromkeys(self.learner_ids, 0),
            "t0": time.perf_counter(),
            "terminated": False,
            "truncated": False,
        }
        self._in_episode = True

    def _joint_step(self, log_interval: int) -> bool:
        """One joint env step, fed to every active learner as SB3's collect_rollouts would; False = stop."""
        actions: dict[str, np.ndarray] = {}
        sampled: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for mid, agents in self.groups.items():
            if not any(a in self._active for a in agents):
                continue
            lr = self.learners[mid]
            if lr.chunk[2]:  # start of a train_freq chunk: what collect_rollouts does on entry
                lr.begin_rollout()
            act, buf = lr.sample()
            sampled[mid] = (act, buf)
            if self.sharing == "shared":
                # as a vector env hands each sub-environment its row: in the action space's dtype
                act = np.asarray(act, dtype=self.env.action_space(agents[0]).dtype)
            for i, a in enumerate(agents):
                actions[a] = act[i]
        for a, pol in self.fixed_policies.items():
            if a in self.env.agents:
                o = np.asarray(self._obs[a], dtype=np.float32)[None]
                actions[a] = np.asarray(pol.act(o, [self._infos.get(a, {})]), dtype=np.float32).reshape(-1)
        obs, rewards, terms, truncs, infos = self.env.step(actions)
        self.num_timesteps += 1
        ep = self._ep
        ep["length"] += 1
        for a, r in rewards.items():
            ep["returns"][a] += float(r)
            info = infos.get(a, {})
            ep["captures"][a] += int(bool(info.get("captured", False)))
            ep["collisions"][a] += int(bool(info.get("collided", False)))
        go = True
        for mid, (act, buf) in sampled.items():
            agents = self.groups[mid]
            lr = self.learners[mid]
            assert lr.last_obs is not None  # set by _reset_episode
            rows, rews, dones, row_infos = [], [], [], []
            for i, a in enumerate(agents):
                term, trunc = bool(terms.get(a, False)), bool(truncs.get(a, False))
                done = term or trunc or a not in obs
                info = dict(infos.get(a, {}))
                info["TimeLimit.truncated"] = trunc and not term
                ep["lengths"][a] += 1
                ep["terminated"] |= term
                ep["truncated"] |= trunc
                if done:
                    info["episode"] = {"r": ep["returns"][a], "l": ep["lengths"][a], "t": 0.0}
                # an agent that left the env (it crashed) ends its episode where it was
                rows.append(np.asarray(obs[a], dtype=np.float32) if a in obs else lr.last_obs[i])
                rews.append(rewards.get(a, 0.0))
                dones.append(done)
                row_infos.append(info)
            if any(dones) and not all(dones):
                raise RuntimeError(
                    f"pursuers ended unevenly ({dict(zip(agents, dones, strict=True))}): a shared network "
                    "needs every pursuer to end the episode together (train mode guarantees it)"
                )
            stored = lr.record(
                action=act,
                buffer_action=buf,
                new_obs=np.stack(rows),
                rewards=np.array(rews, dtype=np.float32),
                dones=np.array(dones),
                infos=row_infos,
                log_interval=log_interval,
            )
            if not stored:
                go = False  # as in collect_rollouts: stop before storing this transition
                continue
            if dones[0]:
                self._active.difference_update(agents)
            if lr.rollout_complete():
                lr.end_rollout()
        self._obs, self._infos = obs, infos
        if not self._active or not self.env.agents:
            self._finish_episode()
        return go

    def _finish_episode(self) -> None:
        ep = self._ep
        record = EpisodeRecord(
            episode=self.num_episodes,
            length=ep["length"],
            total_reward=float(sum(ep["returns"][a] for a in self.learner_ids)),
            returns=dict(ep["returns"]),
            captures=dict(ep["captures"]),
            collisions=dict(ep["collisions"]),
            num_timesteps=self.num_timesteps,
            seed=ep["seed"],
            terminated=ep["terminated"],
            truncated=ep["truncated"] and not ep["terminated"],
            wall_s=time.perf_counter() - ep["t0"],
        )
        self._last_record = record
        self.num_episodes += 1
        self._in_episode = False
        for lr in self.learners.values():
            lr.end_episode()

    # -- inference ------------------------------------------------------------------------------------
    def predict(self, obs: Mapping[str, np.ndarray], deterministic: bool = True) -> dict[str, np.ndarray]:
        """Actions ``{agent_id: float32 [2]}`` of the learners for physical observations ``{agent_id: [28]}``."""
        group_of = {a: mid for mid, agents in self.groups.items() for a in agents}
        return {
            a: np.asarray(
                self.models[group_of[a]].predict(
                    np.asarray(obs[a], dtype=np.float32), deterministic=deterministic
                )[0],
                dtype=np.float32,
            )
            for a in self.learner_ids
            if a in obs
        }

    def state(self) -> dict[str, Any]:
        """The manager's counters and settings as JSON-able data (for checkpoints and manifests)."""
        return {
            "sharing": self.sharing,
            "seed": self.seed,
            "learners": list(self.learner_ids),
            "models": list(self.models),
            "fixed_policies": dict(self.fixed_specs),
            "num_timesteps": self.num_timesteps,
            "num_episodes": self.num_episodes,
            "chunk": {mid: list(lr.chunk) for mid, lr in self.learners.items()},
            "counters": {mid: lr.state() for mid, lr in self.learners.items()},
            "wall_s": round(self.wall_s, 3),
        }

    def load_state(
        self, state: Mapping[str, Any], counters: Mapping[str, Mapping[str, Any]] | None = None
    ) -> None:
        """Restore counters written by :meth:`state` (the models are restored separately).

        ``counters`` stands in for a learner's missing ``state["counters"]`` entry (older checkpoints)."""
        if list(state["learners"]) != self.learner_ids:
            raise ValueError(f"learners: checkpoint has {state['learners']}, this manager {self.learner_ids}")
        if state.get("sharing", "independent") != self.sharing:
            raise ValueError(
                f"sharing: checkpoint has {state.get('sharing')!r}, this manager {self.sharing!r}"
            )
        self.num_timesteps = int(state["num_timesteps"])
        self.num_episodes = int(state["num_episodes"])
        saved = dict(state.get("counters", {}))
        for mid, lr in self.learners.items():
            own = saved.get(mid) or dict((counters or {}).get(mid, {}))
            lr.load_state(
                {"episodes": own.get("episodes", 0), "updates": own.get("updates", 0)},
                state.get("chunk", {}).get(mid, [0, 0, 1]),
            )
        self._wall_offset = float(state.get("wall_s", 0.0))
        self._in_episode = False
        self._started = True
