"""Flying a trained MAIDT (or behaviour-cloning) model: a stateful, batched :class:`~mmots.policy.Policy`.

Each slot (one pursuer in one episode) keeps its own context of the last ``K`` steps: returns-to-go, states
(normalised with the stored statistics), actions, timesteps. This is decentralised execution: a slot sees
only its own history, so a model trained on two-pursuer data flies a team of any size, one slot per
pursuer. Every :meth:`~DecisionTransformerPolicy.act` runs ONE forward pass for all live slots (every
pursuer of every parallel episode; slots whose episode has ended are skipped and get zero actions); slots
with shorter histories are left-padded and masked, which gives the same actions as flying each slot alone
(tested to 1e-5). On CPU with one torch thread the pass is :class:`mmots.dt.lean.LeanActionForward`: the
actions of ``DecisionTransformerModel.forward`` to the bit, with less work (``hf_forward=True``, another
device or more threads fly the transformers forward itself).

Return conditioning follows the paper: a slot starts from the target return (by default the highest
stage-1 episode return, stored in the model) and :meth:`~DecisionTransformerPolicy.observe` subtracts each
reward received. The behaviour-cloning model (:class:`BCPolicy`) is the same network trained and flown with
all returns-to-go set to zero, so it sees only states, actions and timesteps.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from transformers import DecisionTransformerModel

from mmots._util import resolve_device
from mmots.dt.lean import LeanActionForward, lean_forward_applies, transformers_actions
from mmots.dt.model import load_model, model_meta
from mmots.policy import ACT_DIM, OBS_DIM, Policy


class DecisionTransformerPolicy(Policy):
    """MAIDT flown per slot; ``model`` is a ``DecisionTransformerModel`` saved by :func:`mmots.dt.train.train_dt`.

    ``target_return`` (reward units) overrides the stored default target; ``target_scale`` multiplies the
    target (the default or ``target_return``), which is how a target-return sweep is given to models whose
    default targets differ (``mmots.eval.levers.target_return_sweep``). ``hf_forward=True`` always flies
    ``DecisionTransformerModel.forward`` (the reference :class:`~mmots.dt.lean.LeanActionForward` is tested
    against); by default the lean pass flies wherever :func:`~mmots.dt.lean.lean_forward_applies` allows,
    with the same actions.
    """

    name = "maidt"
    #: whether the models this class flies are return-conditioned (False: behaviour cloning)
    return_conditioned = True
    needs_path = True

    def __init__(
        self,
        model: DecisionTransformerModel,
        target_return: float | None = None,
        device: str | torch.device = "cpu",
        target_scale: float = 1.0,
        hf_forward: bool = False,
    ):
        meta = model_meta(model)
        if meta.return_conditioned != self.return_conditioned:
            found = "a MAIDT" if meta.return_conditioned else "a behaviour-cloning"
            expected = "a MAIDT" if self.return_conditioned else "a behaviour-cloning"
            other = "DecisionTransformerPolicy ('dt:')" if meta.return_conditioned else "BCPolicy ('bc:')"
            where = getattr(model, "name_or_path", "") or "model"
            raise ValueError(
                f"model: {str(where)!r} is {found} model (return_conditioned={meta.return_conditioned}); "
                f"{type(self).__name__} expects {expected} model; load it with {other}"
            )
        if target_return is not None and not np.isfinite(target_return):
            raise ValueError(f"target_return: must be finite, got {target_return!r}")
        if isinstance(target_scale, bool) or not (
            isinstance(target_scale, (int, float)) and np.isfinite(target_scale) and target_scale > 0
        ):
            raise ValueError(f"target_scale: expected a finite number > 0, got {target_scale!r}")
        self.model = model.to(device).eval()  # type: ignore[arg-type]  # transformers' @wraps(Module.to) hides self
        self.device = torch.device(device)
        self.meta = meta
        self.context_length = int(meta.context_length)
        self.max_ep_len = int(model.config.max_ep_len)
        self.state_mean = np.asarray(meta.state_mean, dtype=np.float32)
        self.state_std = np.asarray(meta.state_std, dtype=np.float32)
        self.return_scale = float(meta.return_scale)
        base = float(meta.target_return if target_return is None else target_return)
        self.target_return = base * float(target_scale)
        self._n = -1
        self.hf_forward = bool(hf_forward)
        #: why the lean pass does not fly this model (``None``: it does, unless threads or device change)
        self.lean_refused = "hf_forward=True" if hf_forward else lean_forward_applies(self.model, self.device)
        self._lean = LeanActionForward(self.model) if self.lean_refused is None else None

    @classmethod
    def from_pretrained(
        cls,
        path: str | Path,
        target_return: float | None = None,
        device: str | torch.device | None = None,
        target_scale: float = 1.0,
        hf_forward: bool = False,
    ) -> DecisionTransformerPolicy:
        """Load a saved model directory (``save_pretrained`` output; nothing else is needed).

        ``device``: ``cpu``, ``cuda``, ``auto`` or a ``torch.device``; default ``$MMOTS_DEVICE``, else ``cpu``.
        """
        if not isinstance(device, torch.device):
            device = resolve_device(device, default="cpu")
        return cls(
            load_model(path, device),
            target_return=target_return,
            device=device,
            target_scale=target_scale,
            hf_forward=hf_forward,
        )

    @classmethod
    def from_spec(cls, path: str, **kwargs: Any) -> Policy:
        """The ``dt:DIR`` (``bc:DIR``) policy kind: :meth:`from_pretrained` ``DIR``."""
        return cls.from_pretrained(path, **kwargs)

    # ------------------------------------------------------------------------------------------ episodes
    def reset(self, agent_ids: Sequence[str], rng: np.random.Generator | None = None) -> None:
        """Empty the context of ``len(agent_ids)`` slots and set their return-to-go to the target return."""
        super().reset(agent_ids, rng)
        n, k = len(self.agent_ids), self.context_length
        self._n = n
        self._states = np.zeros((n, k, OBS_DIM), dtype=np.float32)
        self._actions = np.zeros((n, k, ACT_DIM), dtype=np.float32)
        self._rtg = np.zeros((n, k, 1), dtype=np.float32)
        self._timesteps = np.zeros((n, k), dtype=np.int64)
        self._mask = np.zeros((n, k), dtype=np.float32)
        self._t = np.zeros(n, dtype=np.int64)
        self._return_left = np.full(n, self.target_return, dtype=np.float64)  # unscaled reward units
        self._done = np.zeros(n, dtype=bool)

    def act(self, obs: np.ndarray, infos: Sequence[Mapping[str, Any]] | None = None) -> np.ndarray:
        """``float32 [n, 28]`` observations -> ``float32 [n, 2]`` actions, one forward pass for all slots."""
        obs = np.asarray(obs, dtype=np.float32)
        if self._n < 0:
            self.reset([f"slot_{i}" for i in range(len(obs))])
        if obs.shape != (self._n, OBS_DIM):
            raise ValueError(f"obs: expected shape ({self._n}, {OBS_DIM}) after reset, got {obs.shape}")
        finite = np.all(np.isfinite(obs), axis=1)
        if not np.all(finite | self._done):
            bad = [self.agent_ids[i] for i in np.flatnonzero(~finite & ~self._done)]
            raise ValueError(f"obs: NaN or inf for live slots {bad}")
        obs = np.where(
            finite[:, None], obs, 0.0
        )  # an ended slot's stale observation must not poison the batch
        # slide every context one step left and write the current step at the end
        for buf in (self._states, self._actions, self._rtg, self._timesteps, self._mask):
            buf[:, :-1] = buf[:, 1:]
        self._states[:, -1] = (obs - self.state_mean) / self.state_std
        self._actions[:, -1] = 0.0  # placeholder: the action token of step t comes after the state token
        if self.return_conditioned:
            self._rtg[:, -1, 0] = self._return_left / self.return_scale
        else:
            self._rtg[:, -1, 0] = 0.0
        self._timesteps[:, -1] = np.minimum(self._t, self.max_ep_len - 1)
        self._mask[:, -1] = 1.0
        actions = np.zeros((self._n, ACT_DIM), dtype=np.float32)
        live = np.flatnonzero(~self._done)
        if len(live) == 0:
            return actions
        # ended slots are skipped: the caller ignores their actions, and an evaluation batch is mostly
        # ended slots once the quick episodes are over
        rows = slice(None) if len(live) == self._n else live
        preds = self._forward(
            self._tensor(self._states[rows]),
            self._tensor(self._actions[rows]),
            self._tensor(self._rtg[rows]),
            self._tensor(self._timesteps[rows]),
            self._tensor(self._mask[rows]),
        )
        actions[live] = np.clip(preds.float().cpu().numpy(), -1.0, 1.0)
        self._actions[:, -1] = actions
        return actions

    def _forward(
        self,
        states: torch.Tensor,
        actions: torch.Tensor,
        returns_to_go: torch.Tensor,
        timesteps: torch.Tensor,
        attention_mask: torch.Tensor,
    ) -> torch.Tensor:
        """The last step's ``[B, 2]`` predicted actions of ``B`` windows: ONE forward pass (lean or transformers')."""
        if self._lean is not None and torch.get_num_threads() == 1 and not self.model.training:
            return self._lean(states, actions, returns_to_go, timesteps, attention_mask)
        return transformers_actions(self.model, states, actions, returns_to_go, timesteps, attention_mask)

    def _tensor(self, a: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(a)).to(self.device)

    def observe(self, rewards: np.ndarray, dones: np.ndarray) -> None:
        """Subtract each live slot's reward ``[n]`` from its return-to-go and advance its clock."""
        if self._n < 0:
            raise ValueError("observe: called before reset/act")
        rewards = np.asarray(rewards, dtype=np.float64).reshape(-1)
        dones = np.asarray(dones, dtype=bool).reshape(-1)
        if rewards.shape != (self._n,) or dones.shape != (self._n,):
            raise ValueError(
                f"observe: expected rewards and dones of shape ({self._n},), got {rewards.shape} and {dones.shape}"
            )
        live = ~self._done
        self._return_left[live] -= np.where(np.isfinite(rewards[live]), rewards[live], 0.0)
        self._t[live] += 1
        self._done |= dones

    @property
    def returns_to_go(self) -> np.ndarray:
        """``float64 [n]``: each slot's remaining target return (unscaled reward units)."""
        return self._return_left.copy()


class BCPolicy(DecisionTransformerPolicy):
    """The behaviour-cloning baseline: the same network flown without return conditioning."""

    name = "bc"
    return_conditioned = False
