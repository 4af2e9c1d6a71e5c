"""stable-baselines3's off-policy loop, one step at a time, through SB3's public API only.

Why it exists: ``OffPolicyAlgorithm.learn`` owns its (vectorised) environment, while the lock-step manager
(:class:`mmots.marl.manager.MultiAgentSAC`) steps one joint PettingZoo environment for several learners. So
each learner is a :class:`Learner`: one ``SAC`` that the manager feeds, step by step, what SB3's
``collect_rollouts`` and ``learn`` would do for a vector environment of ``n_envs`` rows (one row per UAV the
network flies: 1 for an independent learner, every pursuer for the shared one). It uses only SB3's
documented members: ``predict``, ``action_space.sample()``, ``policy.scale_action`` /
``unscale_action``, ``replay_buffer.add``, ``train(gradient_steps, batch_size)``, ``logger``,
``num_timesteps``, ``ep_info_buffer``, the callback classes and their hooks. The counters SB3 keeps in
private members (episodes, gradient steps, the progress of the learning-rate schedule, the start of a
``learn`` call) are the learner's own, and a checkpoint stores them.

==================================  ======================================================================
method                              mirrors (``OffPolicyAlgorithm``, SB3 2.x)
==================================  ======================================================================
:meth:`Learner.begin_learn`         ``learn``'s ``_setup_learn``: memory-efficient buffer truncation, vectorised action
                                    noise, counters, ``ep_info_buffer``, action-noise reset, the callback
                                    (a list becomes a ``CallbackList``, a function a ``ConvertCallback``)
:meth:`Learner.begin_rollout`       ``collect_rollouts`` on entry: ``policy.set_training_mode(False)``, gSDE
                                    ``reset_noise``, ``callback.on_rollout_start()``
:meth:`Learner.sample`              the loop head: gSDE resampling every ``sde_sample_freq`` steps, then
                                    ``_sample_action``: uniform actions before ``learning_starts``, else
                                    ``predict(deterministic=False)``, rescaled to [-1, 1], action noise
:meth:`Learner.record`              the loop body after ``env.step``: ``num_timesteps += n_envs``, the callback's
                                    ``update_locals`` / ``on_step``, ``_update_info_buffer``, ``_store_transition``
                                    (``replay_buffer.add``), the schedule's progress, and per finished row the
                                    episode count, ``action_noise.reset`` and ``dump_logs``
:meth:`Learner.rollout_complete`    the loop condition, ``should_collect_more_steps``
:meth:`Learner.end_rollout`         ``on_rollout_end()`` and ``learn``'s tail: ``train(gradient_steps, batch_size)``
                                    once past ``learning_starts`` (``gradient_steps=-1``: one per row and step)
:meth:`Learner.dump_logs`           ``dump_logs``: the same keys, the same TensorBoard exclusions
==================================  ======================================================================

What it leaves out: ``_on_step`` (a no-op in SAC; DQN and TD3 override it, and only SAC is driven here) and
VecNormalize (the placeholder env is never normalised; observations are scaled inside the policy by
:class:`~mmots.marl.normalize.ObsNormalizer`).

Deliberate differences from ``learn``, all the caller's choice: the budget is a total counted from the
start of the run (SB3 adds ``num_timesteps`` to it on a resumed ``learn``), so a resumed run schedules its
learning rate like a straight one; the environment never resets itself, so ``new_obs`` at the end of an
episode is the last observation of that episode (SB3 reads it from ``info["terminal_observation"]``) and
the next episode starts with :meth:`Learner.begin_episode`; and the caller decides when to stop (``learn``
checks its budget only between ``train_freq`` chunks, the manager after every joint step).

Learning-rate schedules. ``SAC.train`` reads the schedule at SB3's own progress counter, which only
``learn`` advances. A constant learning rate (the project's, ``3e-4``) does not depend on it. A callable
``learning_rate`` is wrapped in :class:`ProgressSchedule`, which ignores SB3's argument and answers at the
learner's progress, ``1 - num_timesteps / total`` after every stored step, as ``learn`` would.

Reading a saved SAC without unpickling (:func:`read_zip`, :func:`load_actor`, :func:`restore_sac`):
``SAC.load`` runs ``cloudpickle.loads`` on half the entries of the zip's ``data`` JSON (spaces, schedules,
``policy_kwargs``, the episode-info deque), so a planted entry runs code. mmots never calls it on a file
it did not get an explicit ``trust_pickle`` for. It reads the zip's ``*.pth`` files with SB3's own
``load_from_zip_file(load_data=False)`` (``torch.load(weights_only=True)``), the ``data`` JSON keeping
only its plain JSON entries (a pickled entry is kept as its base64 text and never decoded), and builds
the networks from mmots's own known architecture: to fly, SB3's ``Actor`` with an
:class:`~mmots.marl.normalize.ObsNormalizer` and ReLU layers sized from the weights; to resume, a fresh
``SAC`` built from the run's configuration, whose parameters (``set_parameters``), entropy coefficient and
step count are then put back. A zip this cannot model (another features extractor, gSDE, extra
``policy_kwargs``) is refused with a ``ValueError`` that names the file.
"""

from __future__ import annotations

import inspect
import json
import os
import sys
import time
import warnings
import zipfile
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback
from stable_baselines3.common.noise import VectorizedActionNoise
from stable_baselines3.common.type_aliases import MaybeCallback, TrainFreq
from stable_baselines3.common.utils import safe_mean, should_collect_more_steps
from stable_baselines3.sac.policies import Actor

from mmots._util import one_line
from mmots.marl.normalize import ObsNormalizer
from mmots.policy import ACT_DIM, OBS_DIM

#: the stable-baselines3 releases the stage-1 tests pass on (the pin in ``setup.cfg``)
SB3_VERSIONS = ">=2.5,<2.10"


def sac_arguments() -> frozenset[str]:
    """The public keyword arguments of ``SAC.__init__`` (``policy``, ``env``, ``learning_rate``, ...)."""
    params = inspect.signature(SAC.__init__).parameters
    return frozenset(p for p in params if p != "self" and not p.startswith("_"))


class ProgressSchedule:
    """A learning-rate schedule ``schedule(progress_remaining)`` read at the learner's progress.

    SB3 calls it with its own progress counter, which only ``SAC.learn`` advances; this one answers at
    :attr:`progress_remaining` (1 at the start of a run, 0 at its budget), which :class:`Learner` sets
    after every stored step as ``learn`` does for its own.
    """

    def __init__(self, schedule: Callable[[float], float]):
        if not callable(schedule):
            raise ValueError(f"learning_rate: expected a number or a callable schedule, got {schedule!r}")
        self.schedule = schedule
        self.progress_remaining = 1.0

    def __call__(self, _sb3_progress: float) -> float:
        return float(self.schedule(self.progress_remaining))


def _as_callback(callback: MaybeCallback) -> BaseCallback:
    """SB3's conversion of ``learn``'s ``callback`` argument: a list, a function, ``None`` or a callback."""
    if isinstance(callback, list):
        callback = CallbackList(callback)
    if not isinstance(callback, BaseCallback):
        callback = ConvertCallback(callback)
    return callback


class Learner:
    """One SB3 ``SAC`` trained on rows of observations the caller steps (see the module docstring).

    Args:
        model: the SAC, built on a placeholder env of ``n_envs`` sub-environments (its replay buffer has
            ``n_envs`` columns).
        stats_window_size: the ``SAC`` argument of the same name (episodes in ``rollout/ep_rew_mean``).

    State the caller checkpoints (:meth:`state`): :attr:`episodes` (finished rows since the counters were
    last reset, SB3's ``time/episodes``), :attr:`updates` (gradient steps over the learner's life, SB3's
    ``train/n_updates``) and the ``train_freq`` chunk in progress (:attr:`chunk`: steps and episodes
    collected in it, and whether it is yet to begin).
    """

    def __init__(self, model: SAC, stats_window_size: int = 100):
        if model.get_vec_normalize_env() is not None:
            raise ValueError(
                "model: a VecNormalize env is not supported (observations are scaled in the policy)"
            )
        lr = model.learning_rate
        if callable(lr) and not isinstance(lr, ProgressSchedule):
            raise ValueError(
                f"model.learning_rate: a schedule must be a mmots.marl._sb3.ProgressSchedule, got {lr!r}"
            )
        self.model = model
        self.n_envs = int(model.n_envs)
        self.window = int(stats_window_size)
        self.schedule: ProgressSchedule | None = lr if isinstance(lr, ProgressSchedule) else None
        self.episodes = 0
        self.updates = 0
        self.total_timesteps = 1
        self.timesteps_at_start = 0
        self.start_ns = 0
        self.last_obs: np.ndarray | None = None
        self.callback: BaseCallback = _as_callback(None)
        self.chunk: list[int] = [0, 0, 1]  # steps, episodes collected in the chunk; 1: yet to begin

    # -- run boundaries ---------------------------------------------------------------------------------
    def begin_learn(self, total_timesteps: int, callback: MaybeCallback, *, fresh: bool) -> BaseCallback:
        """``_setup_learn`` for a run of ``total_timesteps`` of this learner's steps (rows, from the run's
        start); ``fresh`` resets the counters. Returns the callback, whose ``on_training_start`` the caller
        calls as ``learn`` does."""
        m = self.model
        rb = m.replay_buffer
        if m.optimize_memory_usage and fresh and rb is not None and (rb.full or rb.pos > 0):
            warnings.warn(
                "The last trajectory in the replay buffer will be truncated "
                "(optimize_memory_usage with a reset of the counters)",
                stacklevel=2,
            )
            rb.dones[(rb.pos - 1) % rb.buffer_size] = True
        if (
            m.action_noise is not None
            and self.n_envs > 1
            and not isinstance(m.action_noise, VectorizedActionNoise)
        ):
            m.action_noise = VectorizedActionNoise(m.action_noise, self.n_envs)
        self.start_ns = time.time_ns()
        if m.ep_info_buffer is None or fresh:
            m.ep_info_buffer = deque(maxlen=self.window)
            m.ep_success_buffer = deque(maxlen=self.window)
        if m.action_noise is not None:
            m.action_noise.reset()
        if fresh:
            m.num_timesteps = 0
            self.episodes = 0
            self.chunk = [0, 0, 1]
        self.total_timesteps = int(total_timesteps)
        self.timesteps_at_start = m.num_timesteps
        if self.schedule is not None:  # a resumed run goes on at its progress (1.0 when fresh)
            self.schedule.progress_remaining = 1.0 - float(m.num_timesteps) / float(self.total_timesteps)
        self.callback = _as_callback(callback)
        self.callback.init_callback(m)
        return self.callback

    def begin_episode(self, obs: np.ndarray) -> None:
        """Start an episode at observations ``obs`` (``[n_envs, obs_dim]``, kept as float32)."""
        self.last_obs = np.asarray(obs, dtype=np.float32)

    def end_episode(self) -> None:
        """Forget the last observation: the next action needs a :meth:`begin_episode` first."""
        self.last_obs = None

    # -- one step -----------------------------------------------------------------------------------------
    def begin_rollout(self) -> None:
        """What ``collect_rollouts`` does on entry, before the first step of a ``train_freq`` chunk."""
        m = self.model
        m.policy.set_training_mode(False)
        if m.use_sde:
            m.actor.reset_noise(self.n_envs)
        self.callback.on_rollout_start()
        self.chunk[2] = 0

    def sample(self) -> tuple[np.ndarray, np.ndarray]:
        """``(action, buffer_action)``, each ``[n_envs, act_dim]``: the action for the env (in the action
        space's bounds) and the one the replay buffer keeps (scaled to [-1, 1])."""
        m = self.model
        if m.use_sde and m.sde_sample_freq > 0 and self.chunk[0] % m.sde_sample_freq == 0:
            m.actor.reset_noise(self.n_envs)  # a new gSDE noise matrix
        if m.num_timesteps < m.learning_starts and not (m.use_sde and m.use_sde_at_warmup):
            unscaled = np.array([m.action_space.sample() for _ in range(self.n_envs)])
        else:
            if self.last_obs is None:
                raise ValueError("learner: no episode in progress (begin_episode was not called)")
            unscaled, _ = m.predict(self.last_obs, deterministic=False)
        if isinstance(m.action_space, spaces.Box):
            scaled = m.policy.scale_action(unscaled)
            if m.action_noise is not None:
                scaled = np.clip(scaled + m.action_noise(), -1, 1)
            return m.policy.unscale_action(scaled), scaled
        return unscaled, unscaled

    def record(
        self,
        *,
        action: np.ndarray,
        buffer_action: np.ndarray,
        new_obs: np.ndarray,
        rewards: np.ndarray,
        dones: np.ndarray,
        infos: Sequence[Mapping[str, Any]],
        log_interval: int | None,
    ) -> bool:
        """Count one step of every row and store its transitions, as ``collect_rollouts`` does.

        ``new_obs`` (float32 ``[n_envs, obs_dim]``) are the observations after the step (the episode's last
        ones where ``dones``); ``infos[i]`` should carry ``TimeLimit.truncated`` (the replay buffer's timeout
        flag) and, where done, ``episode`` (``{"r", "l", "t"}``, for ``rollout/ep_rew_mean``). Returns False
        when the callback's ``on_step`` stops training: the transitions are then not stored, as in SB3.
        """
        m = self.model
        infos = [dict(i) for i in infos]
        m.num_timesteps += self.n_envs
        self.chunk[0] += 1
        self.callback.update_locals(
            {
                "self": m,
                "new_obs": new_obs,
                "rewards": rewards,
                "dones": dones,
                "infos": infos,
                "actions": action,
                "buffer_actions": buffer_action,
            }
        )
        if not self.callback.on_step():
            return False
        assert m.ep_info_buffer is not None and m.ep_success_buffer is not None  # set by begin_learn
        for idx, info in enumerate(infos):  # _update_info_buffer
            if info.get("episode") is not None:
                m.ep_info_buffer.extend([info["episode"]])
            if info.get("is_success") is not None and dones[idx]:
                m.ep_success_buffer.append(info["is_success"])
        assert m.replay_buffer is not None  # SAC builds its buffer in _setup_model
        m.replay_buffer.add(self.last_obs, new_obs, buffer_action, rewards, dones, infos)  # type: ignore[arg-type]
        self.last_obs = new_obs
        if self.schedule is not None:
            self.schedule.progress_remaining = 1.0 - float(m.num_timesteps) / float(self.total_timesteps)
        for idx, done in enumerate(dones):
            if done:
                self.chunk[1] += 1
                self.episodes += 1
                if m.action_noise is not None:
                    kwargs = {"indices": [idx]} if self.n_envs > 1 else {}
                    m.action_noise.reset(**kwargs)
                if log_interval is not None and self.episodes % log_interval == 0:
                    self.dump_logs()
        return True

    def rollout_complete(self) -> bool:
        """True when the ``train_freq`` chunk in progress is complete."""
        assert isinstance(self.model.train_freq, TrainFreq)  # SB3 converts it in _setup_model
        return not should_collect_more_steps(self.model.train_freq, self.chunk[0], self.chunk[1])

    def end_rollout(self) -> None:
        """Close a complete ``train_freq`` chunk: ``on_rollout_end``, then the gradient steps ``learn`` takes
        after ``collect_rollouts`` (none before ``learning_starts``)."""
        m = self.model
        self.callback.on_rollout_end()
        if m.num_timesteps > 0 and m.num_timesteps > m.learning_starts:
            gradient_steps = m.gradient_steps if m.gradient_steps >= 0 else self.chunk[0] * self.n_envs
            if gradient_steps > 0:
                m.train(batch_size=m.batch_size, gradient_steps=gradient_steps)
                self.updates += gradient_steps
        self.chunk = [0, 0, 1]

    def dump_logs(self) -> None:
        """Write the logger's record, as ``OffPolicyAlgorithm.dump_logs`` (same keys and exclusions)."""
        m = self.model
        lg = m.logger
        assert m.ep_info_buffer is not None and m.ep_success_buffer is not None  # set by begin_learn
        time_elapsed = max((time.time_ns() - self.start_ns) / 1e9, sys.float_info.epsilon)
        fps = int((m.num_timesteps - self.timesteps_at_start) / time_elapsed)
        lg.record("time/episodes", self.episodes, exclude="tensorboard")
        if len(m.ep_info_buffer) > 0 and len(m.ep_info_buffer[0]) > 0:
            lg.record("rollout/ep_rew_mean", safe_mean([ep["r"] for ep in m.ep_info_buffer]))
            lg.record("rollout/ep_len_mean", safe_mean([ep["l"] for ep in m.ep_info_buffer]))
        lg.record("time/fps", fps)
        lg.record("time/time_elapsed", int(time_elapsed), exclude="tensorboard")
        lg.record("time/total_timesteps", m.num_timesteps, exclude="tensorboard")
        if m.use_sde:
            lg.record("train/std", m.actor.get_std().mean().item())
        if len(m.ep_success_buffer) > 0:
            lg.record("rollout/success_rate", safe_mean(list(m.ep_success_buffer)))
        lg.dump(step=m.num_timesteps)

    # -- checkpoints --------------------------------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        """The learner's own counters as JSON (what SB3 keeps in private members)."""
        return {"episodes": self.episodes, "updates": self.updates}

    def load_state(self, state: Mapping[str, Any], chunk: Sequence[int]) -> None:
        """Restore :meth:`state` and the chunk in progress (the model is restored separately)."""
        self.episodes = int(state["episodes"])
        self.updates = int(state["updates"])
        self.chunk = [int(v) for v in chunk]


# ------------------------------------------------------------------------------------------------ safe reading
#: the ``policy_kwargs`` keys of a zip mmots wrote (``data["policy_kwargs"]``'s plain repr); anything else
#: is a configuration the safe loaders do not model
_POLICY_KWARGS = frozenset({"net_arch", "features_extractor_class", "features_extractor_kwargs", "use_sde"})
_NORMALIZER = f"<class '{ObsNormalizer.__module__}.{ObsNormalizer.__qualname__}'>"
#: plain ``data`` entries that come from the configuration: a fresh model must agree with the zip on them
_CONFIG_ENTRIES = (
    "buffer_size",
    "batch_size",
    "learning_starts",
    "tau",
    "gamma",
    "gradient_steps",
    "target_entropy",
    "ent_coef",
    "target_update_interval",
    "learning_rate",
    "use_sde",
)


def _pickled(value: Any) -> bool:
    return isinstance(value, dict) and ":serialized:" in value


def read_zip(path: str | os.PathLike) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """``(data, params, variables)`` of an SB3 zip, nothing unpickled.

    ``data``: the plain JSON entries of its ``data`` file (a pickled entry, a dict with ``:serialized:``,
    keeps only its plain keys, e.g. ``policy_kwargs``' repr'd items); ``params``: ``{"policy": state_dict,
    "actor.optimizer": ..., ...}`` and ``variables`` (``log_ent_coef``), read with
    ``torch.load(weights_only=True)``. A file that is not such a zip is a ``ValueError`` naming it.
    """
    from stable_baselines3.common.save_util import load_from_zip_file

    where = f"model {os.fspath(path)!r}"
    try:
        with zipfile.ZipFile(path) as z:
            raw = json.loads(z.read("data"))
        _, params, variables = load_from_zip_file(Path(path), load_data=False, device="cpu")
    except (OSError, zipfile.BadZipFile, KeyError, ValueError, RuntimeError, EOFError) as e:
        raise ValueError(f"{where}: not a readable stable-baselines3 zip ({type(e).__name__}: {e})") from e
    except Exception as e:  # torch.load(weights_only=True) refusing a pickled object: UnpicklingError
        # torch's message advises weights_only=False, the one thing not to do here: one_line leaves it out
        raise ValueError(
            f"{where}: refused, it holds more than tensors ({type(e).__name__}: {one_line(e)})"
        ) from e
    if not isinstance(raw, dict):
        raise ValueError(f"{where}: its data entry is not a JSON object")
    data = {
        k: ({kk: vv for kk, vv in v.items() if not kk.startswith(":")} if _pickled(v) else v)
        for k, v in raw.items()
    }
    return data, dict(params), dict(variables or {})


def _check_mmots_zip(path: str | os.PathLike, data: Mapping[str, Any]) -> None:
    """``ValueError`` unless the zip's settings are the ones mmots's SAC learners are built with."""
    where = f"model {os.fspath(path)!r}"
    pk = data.get("policy_kwargs")
    if not isinstance(pk, dict) or pk.get("features_extractor_class") != _NORMALIZER:
        raise ValueError(
            f"{where}: not an mmots SAC (its features extractor is not ObsNormalizer); loading a foreign "
            "SB3 zip runs its pickled code: pass --trust-pickle (trust_pickle=True, MMOTS_TRUST_PICKLE=1) only for "
            "a file you trust"
        )
    extra = sorted(set(pk) - _POLICY_KWARGS - {":type:"})
    if extra or pk.get("use_sde") or data.get("use_sde"):
        raise ValueError(
            f"{where}: built with settings the safe loader does not model "
            f"(policy_kwargs {extra or 'use_sde'}); pass --trust-pickle (trust_pickle=True, MMOTS_TRUST_PICKLE=1) "
            "for a trusted file"
        )


def _actor_state(path: str | os.PathLike, policy: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    state = {k[len("actor.") :]: v for k, v in policy.items() if k.startswith("actor.")}
    if not state:
        raise ValueError(f"model {os.fspath(path)!r}: its policy has no actor weights")
    return state


def load_actor(path: str | os.PathLike) -> Actor:
    """The actor of an mmots SAC zip as SB3's ``Actor`` (eval mode), from its weights and JSON only.

    The architecture is mmots's: ``ObsNormalizer`` (its ``offset``/``scale`` from the weights), ReLU
    layers of the widths the weights have, a ``mu`` and a ``log_std`` head of :data:`ACT_DIM`; the
    weights must fit it exactly (``ValueError`` naming the file otherwise). Actions equal ``SAC.load``'s.
    """
    data, params, _ = read_zip(path)
    _check_mmots_zip(path, data)
    where = f"model {os.fspath(path)!r}"
    state = _actor_state(path, params.get("policy", {}))
    try:
        widths = []
        i = 0
        while f"latent_pi.{i}.weight" in state:
            widths.append(int(state[f"latent_pi.{i}.weight"].shape[0]))
            i += 2  # Linear, ReLU, Linear, ReLU, ...
        box = spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
        fe = ObsNormalizer(
            box, state["features_extractor.offset"].tolist(), state["features_extractor.scale"].tolist()
        )
        actor = Actor(
            box,
            spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32),
            net_arch=widths,
            features_extractor=fe,
            features_dim=OBS_DIM,
        )
        actor.load_state_dict(state, strict=True)
    except (KeyError, RuntimeError, ValueError, TypeError, AttributeError) as e:
        raise ValueError(f"{where}: its actor weights do not fit mmots's SAC actor ({e})") from e
    return actor.eval()


def saved_sac_kwargs(path: str | os.PathLike) -> dict[str, Any]:
    """The ``SAC`` keyword arguments an mmots zip was built with, from its plain JSON (no unpickling):
    ``policy_kwargs.net_arch`` and the :data:`_CONFIG_ENTRIES` but ``use_sde``/``target_entropy``."""
    data, _, _ = read_zip(path)
    _check_mmots_zip(path, data)
    kw = {k: data[k] for k in _CONFIG_ENTRIES if k in data and k not in ("use_sde", "target_entropy")}
    kw = {k: v for k, v in kw.items() if not _pickled(v)}
    if "net_arch" in data["policy_kwargs"]:
        kw["policy_kwargs"] = {"net_arch": data["policy_kwargs"]["net_arch"]}
    return kw


def sb3_episode_state(model: SAC) -> dict[str, Any]:
    """The pickled-in-the-zip state of ``model`` a resume needs, as JSON: the episode-info buffers."""
    return {
        "ep_info_buffer": [dict(e) for e in (model.ep_info_buffer or [])],
        "ep_success_buffer": list(model.ep_success_buffer or []),
    }


def restore_sac(
    model: SAC, path: str | os.PathLike, episode_state: Mapping[str, Any], stats_window_size: int = 100
) -> dict[str, Any]:
    """Put the saved SAC ``path`` back into ``model``, a fresh ``SAC`` built from the same configuration.

    What ``SAC.load`` does after unpickling, through public members: every parameter (policy, optimisers;
    ``set_parameters``), ``log_ent_coef``, ``num_timesteps``, and ``episode_state``
    (:func:`sb3_episode_state`'s JSON, in deques of ``stats_window_size``). The zip's plain configuration
    entries must equal ``model``'s (``ValueError`` naming the entry). Returns the zip's plain ``data``
    entries (:func:`read_zip`), where a caller finds what else the zip recorded.
    """
    data, params, variables = read_zip(path)
    _check_mmots_zip(path, data)
    where = f"model {os.fspath(path)!r}"
    for key in _CONFIG_ENTRIES:
        if key in data and not _pickled(data[key]) and data[key] != getattr(model, key, data[key]):
            raise ValueError(
                f"{where}: {key}={data[key]!r} but the configuration builds {getattr(model, key)!r}"
            )
    try:
        model.set_parameters(params, exact_match=True, device="cpu")
        for name, value in variables.items():
            getattr(model, name).data = value.data
        model.num_timesteps = int(data["num_timesteps"])
    except (KeyError, RuntimeError, ValueError, TypeError, AttributeError) as e:
        raise ValueError(f"{where}: does not fit the configured SAC ({type(e).__name__}: {e})") from e
    model.ep_info_buffer = deque(episode_state.get("ep_info_buffer", []), maxlen=int(stats_window_size))
    model.ep_success_buffer = deque(episode_state.get("ep_success_buffer", []), maxlen=int(stats_window_size))
    return data
