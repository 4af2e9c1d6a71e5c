"""The one policy interface that every stage of mmots shares.

A :class:`Policy` controls a batch of *slots*. A slot is one UAV in one episode; a batched evaluation of
``E`` episodes with ``n`` pursuers each has ``E * n`` slots. The episode runner (``mmots.rollout``), the
data collector, the evaluation grid and the environment itself (for evaders it flies) all talk to
policies through these three calls:

``reset(agent_ids, rng=None)``
    Start fresh episodes. ``agent_ids[k]`` is the agent name of slot ``k`` (``"pursuer_0"``,
    ``"evader_0"``, ...), which lets a policy with one model per UAV route each slot to its own model.
    ``rng`` is the caller's ``numpy.random.Generator`` (an environment passes its ``np_random``); a
    stochastic policy draws from it and from nothing else.

``act(obs, infos=None) -> actions``
    ``obs`` is ``float32 [n_slots, 28]`` in physical units (see ``mmots.envs.pursuit_evasion_v0``);
    ``infos`` is an optional sequence of the per-slot ``info`` dicts of the last step. Returns
    ``float32 [n_slots, 2]`` actions in ``[-1, 1]`` (fractions of the acceleration and yaw-acceleration
    limits). Every slot is passed on every call, including slots whose episode has ended: their actions
    are ignored by the caller.

``observe(rewards, dones)``
    Called after every environment step with ``float32 [n_slots]`` rewards and ``bool [n_slots]`` done
    flags, so that a return-conditioned policy (the Decision Transformer) can decrease its return-to-go.
    The default does nothing.

Policies are built from ``KIND[:PATH]`` strings by :func:`mmots.registry.load_policy`, which looks ``KIND``
up in :data:`mmots.registry.POLICY_KINDS` and calls the class's :meth:`Policy.from_spec`.

This module is the base of the project's layers: it imports nothing of mmots.
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar, cast

import numpy as np

OBS_DIM = 28
ACT_DIM = 2


class Policy(abc.ABC):
    """A batched, possibly stateful controller for ``n_slots`` UAVs (see the module docstring)."""

    #: short name used in tables and logs
    name: str = "policy"
    #: whether the ``KIND:PATH`` spec of this policy kind needs a ``PATH`` (a saved model's directory)
    needs_path: ClassVar[bool] = False
    #: the per-slot ``infos`` keys :meth:`act` cannot do without; whoever flies the policy checks them with
    #: :func:`check_infos` before the first step (an environment that cannot serve one refuses the policy)
    requires_infos: tuple[str, ...] = ()

    @classmethod
    def from_spec(cls, path: str, **kwargs: Any) -> Policy:
        """Build from the ``PATH`` of a ``KIND[:PATH]`` spec (``""`` when it has none): ``cls(**kwargs)``.

        A kind that loads saved weights sets :attr:`needs_path` and overrides this.
        """
        return cls(**kwargs)

    def reset(self, agent_ids: Sequence[str], rng: np.random.Generator | None = None) -> None:
        """Start new episodes for ``len(agent_ids)`` slots; the default only remembers the ids."""
        self.agent_ids = list(agent_ids)
        self.rng = rng

    @abc.abstractmethod
    def act(self, obs: np.ndarray, infos: Sequence[Mapping[str, Any]] | None = None) -> np.ndarray:
        """``float32 [n, 28]`` observations -> ``float32 [n, 2]`` actions in ``[-1, 1]``."""

    def observe(self, rewards: np.ndarray, dones: np.ndarray) -> None:  # noqa: B027 - optional hook
        """Receive the rewards ``[n]`` and done flags ``[n]`` of the step that followed :meth:`act`."""

    def __call__(self, obs: np.ndarray, infos: Sequence[Mapping[str, Any]] | None = None) -> np.ndarray:
        return self.act(obs, infos)


class FunctionPolicy(Policy):
    """Wrap a stateless callable ``f(obs [n, 28], infos) -> actions [n, 2]`` as a :class:`Policy`."""

    def __init__(self, fn: Callable[..., np.ndarray], name: str | None = None):
        self.fn = fn
        self.name = name or cast(str, getattr(fn, "__name__", "function"))

    def act(self, obs, infos=None):
        return np.asarray(self.fn(obs, infos), dtype=np.float32).reshape(len(obs), ACT_DIM)


class ConstantPolicy(Policy):
    """Always the same action; ``ConstantPolicy([-1, 0])`` brakes to a standstill (a UAV that never moves)."""

    def __init__(self, action: Sequence[float] = (0.0, 0.0), name: str = "constant"):
        self.action = np.clip(np.asarray(action, dtype=np.float32).reshape(ACT_DIM), -1.0, 1.0)
        self.name = name

    def act(self, obs, infos=None):
        return np.broadcast_to(self.action, (len(obs), ACT_DIM)).copy()


class HoverPolicy(ConstantPolicy):
    """Brakes to a standstill and stays (the ``hover`` policy kind)."""

    name = "hover"

    def __init__(self) -> None:
        super().__init__((-1.0, 0.0), name="hover")


class RandomPolicy(Policy):
    """Uniform random actions drawn from the generator given to :meth:`reset` (the ``random`` data tier)."""

    name = "random"

    def __init__(self, seed: int | None = None):
        self._own_rng = np.random.default_rng(seed)

    def act(self, obs, infos=None):
        rng = getattr(self, "rng", None) or self._own_rng
        return rng.uniform(-1.0, 1.0, size=(len(obs), ACT_DIM)).astype(np.float32)


def check_infos(policy: Policy, served: Sequence[str], where: str) -> None:
    """Refuse, with one ``ValueError`` naming the missing key, a ``policy`` whose :attr:`Policy.requires_infos`
    are not all among the info keys ``served`` by the environment or view ``where``."""
    missing = [k for k in getattr(policy, "requires_infos", ()) if k not in served]
    if missing:
        raise ValueError(
            f"policy {policy.name!r} needs the info key(s) {', '.join(map(repr, missing))}, which {where} "
            f"does not serve (it serves: {', '.join(served) or 'none'})"
        )


def as_policy(obj: Policy | Callable[..., np.ndarray]) -> Policy:
    """Return ``obj`` if it is a :class:`Policy`, else wrap a callable in a :class:`FunctionPolicy`."""
    if isinstance(obj, Policy):
        return obj
    if callable(obj):
        return FunctionPolicy(obj)
    raise ValueError(f"policy: expected a Policy or a callable, got {obj!r}")
