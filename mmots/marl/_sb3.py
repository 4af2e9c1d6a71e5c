"""The one module of mmots that reaches inside stable-baselines3: SB3's off-policy loop, one step at a time.

Written against **stable-baselines3 2.9** (``>=2.9,<2.10``, the range ``setup.cfg`` pins): the range
on which ``tests/test_marl_sb3_adapter.py`` shows that a ``SAC`` driven through these functions ends bit
for bit where ``SAC.learn`` ends (replay buffer, counters, networks, optimisers, random generators).
Nothing else in mmots touches a private member (a leading underscore) of an SB3 object; moving to another
SB3 minor version is re-reading ``common/off_policy_algorithm.py`` and ``common/base_class.py`` against
this file, then running that test.

Why it exists: ``OffPolicyAlgorithm.learn`` owns its (vectorised) environment, while the lock-step manager
(:class:`mmots.marl.manager.MultiAgentSAC`) steps one joint PettingZoo environment for several learners. So
the manager runs SB3's own loop inside out: per learner and per joint step it calls the pieces below, each
one stretch of SB3's code in SB3's order, for a single environment (``n_envs = 1``):

==========================  =================================================================================
function                    mirrors (SB3 2.9)
==========================  =================================================================================
:func:`sac_arguments`       the keyword arguments of ``SAC.__init__`` (without SB3's private
                            ``_init_setup_model``)
:func:`setup_learn`         ``OffPolicyAlgorithm.learn``'s first call, ``_setup_learn`` (which ends in
                            ``BaseAlgorithm._setup_learn``: counters, ``ep_info_buffer``, logger, callbacks)
:func:`begin_episode`       ``_setup_learn``'s ``env.reset()`` and the VecEnv's automatic reset: sets
                            ``_last_obs`` / ``_last_episode_starts``
:func:`last_obs`            reads ``_last_obs`` (the observation the next action is drawn from)
:func:`end_episode`         clears ``_last_obs`` between episodes (the next :func:`begin_episode` sets it)
:func:`begin_rollout`       ``collect_rollouts`` on entry: ``policy.set_training_mode(False)``, gSDE
                            ``reset_noise``, ``callback.on_rollout_start()``
:func:`sample_action`       ``collect_rollouts``' loop head: gSDE resampling every ``sde_sample_freq`` steps,
                            ``_sample_action(learning_starts, action_noise, 1)``
:func:`record_step`         ``collect_rollouts``' loop body after ``env.step``: ``num_timesteps += 1``,
                            ``callback.update_locals`` / ``on_step``, ``_update_info_buffer``,
                            ``_store_transition``, ``_update_current_progress_remaining``, ``_on_step``, and
                            on ``done`` ``_episode_num += 1``, ``action_noise.reset()``, ``dump_logs()``
:func:`rollout_complete`    ``collect_rollouts``' loop condition, ``should_collect_more_steps``
:func:`end_rollout`         ``collect_rollouts`` on exit (``callback.on_rollout_end()``) and ``learn``'s loop
                            tail: ``train(gradient_steps, batch_size)`` once past ``learning_starts``
:func:`episode_count`       reads ``_episode_num`` (``time/episodes``)
:func:`update_count`        reads ``_n_updates`` (``train/n_updates``)
==========================  =================================================================================

Deliberate differences from ``learn``, all the caller's choice: :func:`setup_learn` takes the
budget as a total counted from the start of the run (SB3 adds ``num_timesteps`` to it when
``reset_num_timesteps=False``), so a resumed run schedules its learning rate like a straight one; and the
environment never resets itself, so ``new_obs`` at the end of an episode is the last observation of that
episode (SB3 reads it from ``info["terminal_observation"]``) and the next episode starts with
:func:`begin_episode`; and the caller decides when to stop (``learn`` checks its budget only between
``train_freq`` chunks, the manager after every joint step).

Reading a saved SAC without unpickling (:func:`read_zip`, :func:`load_actor`, :func:`restore_sac`):
``SAC.load`` runs ``cloudpickle.loads`` on half the entries of the zip's ``data`` JSON (spaces, schedules,
``policy_kwargs``, the episode-info deque), so a planted entry runs code. mmots never calls it on a file
it did not get an explicit ``trust_pickle`` for. It reads the zip's ``*.pth`` files with SB3's own
``load_from_zip_file(load_data=False)`` (``torch.load(weights_only=True)``), the ``data`` JSON keeping
only its plain JSON entries (a pickled entry is kept as its base64 text and never decoded), and builds
the networks from mmots's own known architecture: to fly, SB3's ``Actor`` with an
:class:`~mmots.marl.normalize.ObsNormalizer` and ReLU layers sized from the weights; to resume, a fresh
``SAC`` built from the run's configuration, whose state dicts, entropy coefficient and counters are then
put back (what ``SAC.load`` does after unpickling). A zip this cannot model (another features extractor,
gSDE, extra ``policy_kwargs``) is refused with a ``ValueError`` that names the file.
"""

from __future__ import annotations

import inspect
import json
import os
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.type_aliases import MaybeCallback, TrainFreq
from stable_baselines3.common.utils import should_collect_more_steps
from stable_baselines3.sac.policies import Actor

from mmots._util import one_line
from mmots.marl.normalize import ObsNormalizer
from mmots.policy import ACT_DIM, OBS_DIM

#: the stable-baselines3 versions this module is written against (the pin in ``setup.cfg``)
SB3_VERSIONS = ">=2.9,<2.10"


def sac_arguments() -> frozenset[str]:
    """The public keyword arguments of ``SAC.__init__`` (``policy``, ``env``, ``learning_rate``, ...)."""
    params = inspect.signature(SAC.__init__).parameters
    return frozenset(p for p in params if p != "self" and not p.startswith("_"))


def setup_learn(
    model: SAC, total_timesteps: int, callback: MaybeCallback, *, reset_num_timesteps: bool, tb_log_name: str
) -> BaseCallback:
    """``_setup_learn`` for a run of ``total_timesteps`` env steps in all (counted from the run's start).

    Returns the learner's callback (SB3 wraps ``callback`` into a ``CallbackList`` and inits it); the
    caller then calls its ``on_training_start`` as ``learn`` does.
    """
    _, cb = model._setup_learn(
        total_timesteps, callback, reset_num_timesteps=reset_num_timesteps, tb_log_name=tb_log_name
    )
    model._total_timesteps = total_timesteps  # the run's budget, the same for straight and resumed runs
    return cb


def begin_episode(model: SAC, obs: np.ndarray) -> None:
    """Start an episode at observation ``obs`` (``[obs_dim]``, stored as float32 ``[1, obs_dim]``)."""
    model._last_obs = np.asarray(obs, dtype=np.float32)[None].copy()
    model._last_episode_starts = np.ones((1,), dtype=bool)


def last_obs(model: SAC) -> np.ndarray:
    """The observation the learner acts on next, float32 ``[1, obs_dim]`` (an episode is running)."""
    obs = model._last_obs
    if obs is None:
        raise ValueError("model: no episode in progress (begin_episode was not called)")
    return cast(np.ndarray, obs)


def end_episode(model: SAC) -> None:
    """Forget the last observation: the next action needs a :func:`begin_episode` first."""
    model._last_obs = None


def begin_rollout(model: SAC, callback: BaseCallback) -> None:
    """What ``collect_rollouts`` does on entry, before its first step of a ``train_freq`` chunk."""
    model.policy.set_training_mode(False)
    if model.use_sde:
        model.actor.reset_noise(1)
    callback.on_rollout_start()


def sample_action(model: SAC, steps_in_rollout: int) -> tuple[np.ndarray, np.ndarray]:
    """``(action, buffer_action)``, each ``[1, act_dim]``: the action for the env (in the action space's
    bounds) and the one the replay buffer keeps (scaled to [-1, 1]); ``steps_in_rollout`` = steps already
    collected in this ``train_freq`` chunk."""
    if model.use_sde and model.sde_sample_freq > 0 and steps_in_rollout % model.sde_sample_freq == 0:
        model.actor.reset_noise(1)  # a new gSDE noise matrix
    return model._sample_action(model.learning_starts, model.action_noise, 1)


def record_step(
    model: SAC,
    callback: BaseCallback,
    *,
    action: np.ndarray,
    buffer_action: np.ndarray,
    new_obs: np.ndarray,
    reward: float,
    done: bool,
    info: Mapping[str, Any],
    log_interval: int | None,
) -> bool:
    """Count one env step and store its transition, as ``collect_rollouts`` does after ``env.step``.

    ``new_obs`` (float32 ``[1, obs_dim]``) is the observation after the step (the episode's last one when
    ``done``); ``info`` should carry ``TimeLimit.truncated`` (the replay buffer's timeout flag) and, when
    ``done``, ``episode`` (``{"r", "l", "t"}``, for ``rollout/ep_rew_mean``). Returns False when the
    callback's ``on_step`` stops training: the transition is then not stored, as in SB3.
    """
    infos = [dict(info)]
    rewards = np.array([reward], dtype=np.float32)
    dones = np.array([done])
    model.num_timesteps += 1
    callback.update_locals(
        {
            "self": model,
            "new_obs": new_obs,
            "rewards": rewards,
            "dones": dones,
            "infos": infos,
            "actions": action,
            "buffer_actions": buffer_action,
        }
    )
    if not callback.on_step():
        return False
    model._update_info_buffer(infos, dones)
    assert model.replay_buffer is not None  # SAC builds its buffer in _setup_model
    model._store_transition(model.replay_buffer, buffer_action, new_obs, rewards, dones, infos)
    model._update_current_progress_remaining(model.num_timesteps, model._total_timesteps)
    model._on_step()
    if done:
        model._episode_num += 1
        if model.action_noise is not None:
            model.action_noise.reset()
        if log_interval is not None and model._episode_num % log_interval == 0:
            model.dump_logs()
    return True


def rollout_complete(model: SAC, steps_in_rollout: int, episodes_in_rollout: int) -> bool:
    """True when the ``train_freq`` chunk is complete (``steps``/``episodes`` collected in it so far)."""
    assert isinstance(model.train_freq, TrainFreq)  # SB3 converts it in _setup_model
    return not should_collect_more_steps(model.train_freq, steps_in_rollout, episodes_in_rollout)


def end_rollout(model: SAC, callback: BaseCallback, steps_in_rollout: int) -> None:
    """Close a complete ``train_freq`` chunk of ``steps_in_rollout`` steps: ``on_rollout_end``, then the
    gradient steps ``learn`` takes after ``collect_rollouts`` (none before ``learning_starts``)."""
    callback.on_rollout_end()
    if model.num_timesteps > 0 and model.num_timesteps > model.learning_starts:
        gradient_steps = model.gradient_steps if model.gradient_steps >= 0 else steps_in_rollout
        if gradient_steps > 0:
            model.train(batch_size=model.batch_size, gradient_steps=gradient_steps)


def episode_count(model: SAC) -> int:
    """Episodes the learner has finished since its counters were last reset (SB3's ``time/episodes``)."""
    return int(model._episode_num)


def update_count(model: SAC) -> int:
    """Gradient steps the learner has taken over its life (SB3's ``train/n_updates``)."""
    return int(model._n_updates)


# ------------------------------------------------------------------------------------------------ safe reading
#: the ``policy_kwargs`` keys of a zip mmots wrote (``data["policy_kwargs"]``'s plain repr); anything else
#: is a configuration the safe loaders do not model
_POLICY_KWARGS = frozenset({"net_arch", "features_extractor_class", "features_extractor_kwargs", "use_sde"})
_NORMALIZER = f"<class '{ObsNormalizer.__module__}.{ObsNormalizer.__qualname__}'>"
#: the SB3 counters :func:`restore_sac` puts back from the plain ``data`` JSON
_COUNTERS = (
    "num_timesteps",
    "_total_timesteps",
    "_num_timesteps_at_start",
    "_episode_num",
    "_n_updates",
    "_current_progress_remaining",
)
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


def restore_sac(model: SAC, path: str | os.PathLike, episode_state: Mapping[str, Any]) -> SAC:
    """Put the saved SAC ``path`` back into ``model``, a fresh ``SAC`` built from the same configuration.

    What ``SAC.load`` does after unpickling: every state dict (policy, optimisers), ``log_ent_coef``,
    the counters (:data:`_COUNTERS`), and ``episode_state`` (:func:`sb3_episode_state`'s JSON). The zip's
    plain configuration entries must equal ``model``'s (``ValueError`` naming the entry).
    """
    from collections import deque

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
        for key in _COUNTERS:
            setattr(model, key, type(getattr(model, key))(data[key]))
    except (KeyError, RuntimeError, ValueError, TypeError, AttributeError) as e:
        raise ValueError(f"{where}: does not fit the configured SAC ({type(e).__name__}: {e})") from e
    window = int(data.get("_stats_window_size", 100))
    model.ep_info_buffer = deque(episode_state.get("ep_info_buffer", []), maxlen=window)
    model.ep_success_buffer = deque(episode_state.get("ep_success_buffer", []), maxlen=window)
    return model
