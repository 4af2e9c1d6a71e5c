"""The flight forward pass of a ``DecisionTransformerModel``: the last step's actions only, bit for bit.

:class:`LeanActionForward` gives exactly (to the bit) the ``action_preds[:, -1]`` of
``DecisionTransformerModel.forward`` for the same inputs, calling the same torch kernels on the same
weights, with less work around and inside them:

- no transformers machinery per call (keyword merging, output capture, mask builders, output dataclasses),
  and the weights are looked up once, not through module attributes every call;
- the state and return heads (unused in flight) are not computed;
- the current step's action token (a zero placeholder after the state token) is left out of every block:
  attention is causal, so it only ever feeds itself;
- the last GPT-2 block runs its attention, projection and MLP for the last few tokens of each window
  only (its query rows; keys and values stay the full window), then the final layer norm and the action
  head see the last state token only. Every earlier block runs as in transformers, on all other tokens.

What makes the result identical rather than close (checked bitwise on the committed models and on models
of other shapes by ``tests/test_dt_lean.py``, and on whole evaluation grids by ``benchmarks/perf_grid.py``;
stated here as the conditions the class relies on; where they are not known to hold,
:func:`lean_forward_applies` says so and the policy flies the transformers forward):

- **one torch thread on CPU, float32.** There, row ``i`` of ``torch.addmm(b, X, W)`` (GPT-2's ``Conv1D``)
  does not depend on how many other rows ``X`` has once it has a few (``r``, below; MKL takes another path
  for fewer rows, which differs in the last bit), and ``F.layer_norm`` works row by row; so a block run on
  a subset of rows gives those rows' numbers exactly. The rows kept in the last block are ``r`` per window.
- **attention with ``r`` or more query rows.** ``F.scaled_dot_product_attention`` on CPU gives the same
  bits for a subset of at least ``r`` query rows against the full keys and values, with the boolean
  causal-and-padding mask of those rows, as for all rows with ``is_causal=True`` or with the full boolean
  mask (with fewer query rows it does not); so does one key and query fewer at the end (the left-out
  placeholder), which every other row masks anyway. The earlier blocks get what transformers gives them:
  ``is_causal=True`` and no mask when no window of the batch is padded, else the boolean mask
  ``causal & padding``.
- **the plan is measured on the machine, not assumed.** These thresholds depend on the CPU's kernels
  (one CPU gives transformers' bits with ``r = 3`` and the left-out placeholder, another needs more rows
  or the placeholder kept). :func:`calibrated_plan` picks, once per model object, the cheapest :class:`LeanPlan` (placeholder
  left out or not, ``r`` from 3 to 8) whose actions equal the transformers forward's on random windows with
  the model's own weights; where none does, :func:`lean_forward_applies` refuses and the transformers
  forward flies.
- **the action head on the layout transformers uses.** ``nn.Linear(hidden, act_dim)`` then ``tanh`` are
  applied to a ``[B, K, hidden]`` view with the same strides as transformers' ``x[:, 1]`` (only its last
  row per window filled; a row's result does not depend on the others), because for that narrow output
  the kernel's result does depend on the number of rows, and ``tanh`` on the position of an element.

Anything else (GPU, ``eager`` attention, ``reorder_and_upcast_attn``, cross-attention, training mode,
other dtypes) keeps the transformers forward: :func:`lean_forward_applies` returns why not; so does more
than one torch thread, which the policy checks at every step.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from typing import Any, NamedTuple

import torch
import torch.nn.functional as F
from transformers import DecisionTransformerModel

from mmots._util import torch_threads

#: the fewest and the most query rows per window the last block runs (:func:`calibrated_plan`)
MIN_LAST_BLOCK_ROWS, MAX_LAST_BLOCK_ROWS = 3, 8
#: batch sizes of the calibration windows: one slot left, a few, 10 episodes x 4 pursuers, 131
PROBE_BATCHES = (1, 2, 3, 5, 40, 131)


class LeanPlan(NamedTuple):
    """How much work :class:`LeanActionForward` leaves out (module docstring)."""

    omit_placeholder: bool  #: leave the current step's action token out of every block
    rows: int  #: query rows per window of the last block


#: the plans :func:`calibrated_plan` tries, cheapest first
PLANS = tuple(
    LeanPlan(omit, r) for omit in (True, False) for r in range(MIN_LAST_BLOCK_ROWS, MAX_LAST_BLOCK_ROWS + 1)
)
_PLANS: weakref.WeakKeyDictionary[DecisionTransformerModel, LeanPlan | None] = weakref.WeakKeyDictionary()


def probe_windows(
    B: int, K: int, state_dim: int, act_dim: int, max_ep_len: int, gen: torch.Generator, padded: bool
) -> tuple[torch.Tensor, ...]:
    """Random flight inputs ``(states, actions, returns_to_go, timesteps, attention_mask)`` for ``B``
    windows of ``K`` steps; ``padded``: each window left-padded at random as the policy pads a young
    episode (zeros, timestep 0, mask 0); the current action a zero placeholder."""
    states = torch.randn(B, K, state_dim, generator=gen) * 2
    actions = torch.rand(B, K, act_dim, generator=gen) * 2 - 1
    rtg = torch.randn(B, K, 1, generator=gen) * 3
    steps = torch.randint(0, max_ep_len, (B, K), generator=gen)
    mask = torch.ones(B, K)
    if padded:
        for b, pad in enumerate(torch.randint(0, K, (B,), generator=gen).tolist()):
            mask[b, :pad] = 0
            states[b, :pad] = actions[b, :pad] = rtg[b, :pad] = 0
            steps[b, :pad] = 0
    actions[:, -1] = 0
    return states, actions, rtg, steps, mask


def transformers_actions(model: DecisionTransformerModel, *window: torch.Tensor) -> torch.Tensor:
    """``action_preds[:, -1]`` of ``DecisionTransformerModel.forward``: the reference of the lean pass."""
    states, actions, rtg, steps, mask = window
    with torch.inference_mode():
        out = model(
            states=states,
            actions=actions,
            returns_to_go=rtg,
            timesteps=steps,
            attention_mask=mask,
            return_dict=True,
        )
    return out.action_preds[:, -1]


def calibrated_plan(model: DecisionTransformerModel) -> LeanPlan | None:
    """The first of :data:`PLANS` for which the lean pass gives ``model``'s transformers-forward actions to the
    bit on this machine, with one torch thread, on random windows of the model's context length
    (:data:`PROBE_BATCHES`, each unpadded and left-padded: 364 windows, generator seed 0); ``None`` when none
    does. Calibrated once per model object, on its own weights (a fraction of a second per plan tried). A
    sample, not a proof: a mismatch rarer than these windows show would go unseen (``tests/test_dt_lean.py``
    and ``benchmarks/perf_grid.py`` fly more)."""
    if model not in _PLANS:
        cfg = model.config
        meta = getattr(cfg, "mmots", None) or {}
        K = int(meta.get("context_length", cfg.n_positions // 3))
        dims = (int(cfg.state_dim), int(cfg.act_dim), int(cfg.max_ep_len))
        gen = torch.Generator().manual_seed(0)
        windows = [probe_windows(B, K, *dims, gen, pad) for B in PROBE_BATCHES for pad in (False, True)]
        with torch_threads(1):
            wanted = [transformers_actions(model, *w) for w in windows]
            _PLANS[model] = None
            for plan in PLANS:
                lean = LeanActionForward(model, plan)
                if all(torch.equal(lean(*w), a) for w, a in zip(windows, wanted)):
                    _PLANS[model] = plan
                    break
    return _PLANS[model]


def lean_forward_applies(model: DecisionTransformerModel, device: torch.device) -> str | None:
    """``None`` when :class:`LeanActionForward` gives the transformers forward's actions bit for bit for
    ``model`` on ``device`` (with one torch thread, which the caller checks per call: threads change), else
    the reason it would not be known to."""
    cfg = model.config
    if device.type != "cpu":
        return f"device {device.type!r} (checked on CPU only)"
    if model.training:
        return "the model is in training mode"
    if getattr(cfg, "_attn_implementation", None) != "sdpa":
        return f"attention implementation {getattr(cfg, '_attn_implementation', None)!r} (not 'sdpa')"
    if cfg.add_cross_attention or cfg.reorder_and_upcast_attn:
        return "cross-attention or reorder_and_upcast_attn"
    if any(p.dtype != torch.float32 for p in model.parameters()):
        return "weights not float32"
    if calibrated_plan(model) is None:
        return "no lean plan gives the transformers forward's actions to the bit on this machine (calibrated_plan)"
    return None


def _param(module: object, name: str) -> torch.Tensor:
    value = getattr(module, name)
    if not isinstance(value, torch.Tensor):
        raise TypeError(f"{type(module).__name__}.{name}: expected a tensor, got {type(value).__name__}")
    return value


def _affine(module: object) -> tuple[torch.Tensor, torch.Tensor]:
    """``(weight, bias)`` of a ``Linear`` or ``Conv1D``."""
    return _param(module, "weight"), _param(module, "bias")


def _norm(module: Any) -> tuple[torch.Tensor, torch.Tensor, float]:
    """``(weight, bias, eps)`` of a ``LayerNorm``."""
    return _param(module, "weight"), _param(module, "bias"), float(module.eps)


class _Block(NamedTuple):
    """One GPT-2 block's weights and settings (transformers' ``DecisionTransformerGPT2Block``)."""

    ln_1: tuple[torch.Tensor, torch.Tensor, float]
    c_attn: tuple[torch.Tensor, torch.Tensor]
    c_proj: tuple[torch.Tensor, torch.Tensor]
    ln_2: tuple[torch.Tensor, torch.Tensor, float]
    c_fc: tuple[torch.Tensor, torch.Tensor]
    act: Callable[[torch.Tensor], torch.Tensor] | None  # None: ReLU, applied in place (the same numbers)
    mlp_proj: tuple[torch.Tensor, torch.Tensor]
    heads: int
    head_dim: int
    scale: float


def _block(b: Any) -> _Block:
    attn, mlp = b.attn, b.mlp
    act = mlp.act
    return _Block(
        ln_1=_norm(b.ln_1),
        c_attn=_affine(attn.c_attn),
        c_proj=_affine(attn.c_proj),
        ln_2=_norm(b.ln_2),
        c_fc=_affine(mlp.c_fc),
        act=None if isinstance(act, torch.nn.ReLU) else act,
        mlp_proj=_affine(mlp.c_proj),
        heads=int(attn.num_heads),
        head_dim=int(attn.head_dim),
        scale=float(attn.scaling),
    )


class LeanActionForward:
    """``__call__(states, actions, returns_to_go, timesteps, attention_mask) -> [B, act_dim]``: the last step's
    actions of ``model`` (same shapes and dtypes as ``DecisionTransformerModel.forward``'s arguments; the
    attention mask is 1.0 for real steps, 0.0 for left padding). See the module docstring."""

    def __init__(self, model: DecisionTransformerModel, plan: LeanPlan | None = None):
        cfg = model.config
        self.hidden = int(cfg.hidden_size)
        plan = calibrated_plan(model) if plan is None else plan
        if plan is None:
            raise ValueError(f"LeanActionForward: {lean_forward_applies(model, torch.device('cpu'))}")
        #: what this pass leaves out (:func:`calibrated_plan` unless given)
        self.plan = plan
        enc = model.encoder
        self.blocks = [_block(b) for b in enc.h]
        self.ln_f = _norm(enc.ln_f)
        self.wpe0 = _param(enc.wpe, "weight")[0]  # GPT-2's position table at position 0 (DT passes zeros)
        self.embed_timestep = _param(model.embed_timestep, "weight")
        self.embed_return = _affine(model.embed_return)
        self.embed_state = _affine(model.embed_state)
        self.embed_action = _affine(model.embed_action)
        self.embed_ln = _norm(model.embed_ln)
        head = model.predict_action
        self.action_head = _affine(head[0])
        self.action_tanh = len(head) > 1
        self._head_in = torch.zeros(0, 0, 3, 0)  # [B, K, 3, hidden] scratch: the action head's input layout
        self._mask_cache: dict[int, tuple[int, int, torch.Tensor, torch.Tensor | None]] = {}

    def __call__(
        self,
        states: torch.Tensor,
        actions: torch.Tensor,
        returns_to_go: torch.Tensor,
        timesteps: torch.Tensor,
        attention_mask: torch.Tensor,
    ) -> torch.Tensor:
        with torch.inference_mode():
            return self._forward(states, actions, returns_to_go, timesteps, attention_mask)

    def _masks(self, K: int) -> tuple[int, int, torch.Tensor, torch.Tensor | None]:
        """``(N, lo, causal [N, N], rows)`` for windows of ``K`` steps: the ``N`` tokens run (all but the last
        when the plan omits the placeholder and ``T - 1 >= 2 + rows``), the first query row ``lo`` of the last
        block and its ``rows`` rows (``None``: the last block runs every row)."""
        if K not in self._mask_cache:
            T = 3 * K
            omit, n_rows = self.plan
            N = T - 1 if omit and T - 1 >= 2 + n_rows else T
            end = N if N < T else T - 1  # the rows up to the last state token (position T - 2)
            lo = end - n_rows
            rows = torch.arange(lo, end) if lo > 0 else None
            self._mask_cache[K] = (N, lo, torch.ones(N, N, dtype=torch.bool).tril(), rows)
        return self._mask_cache[K]

    def _forward(
        self,
        states: torch.Tensor,
        actions: torch.Tensor,
        returns_to_go: torch.Tensor,
        timesteps: torch.Tensor,
        attention_mask: torch.Tensor,
    ) -> torch.Tensor:
        B, K = states.shape[0], states.shape[1]
        H, T = self.hidden, 3 * K
        N, lo, causal, rows = self._masks(K)
        # embeddings, as DecisionTransformerModel.forward
        time = F.embedding(timesteps, self.embed_timestep)
        s = F.linear(states, *self.embed_state) + time
        a = F.linear(actions, *self.embed_action) + time
        r = F.linear(returns_to_go, *self.embed_return) + time
        x = torch.stack((r, s, a), dim=1).permute(0, 2, 1, 3).reshape(B, T, H)
        x = F.layer_norm(x, (H,), self.embed_ln[0], self.embed_ln[1], self.embed_ln[2])
        # DecisionTransformerGPT2Model.forward: position ids are all zero; dropout is off in eval mode. The
        # current step's action token (a placeholder) is left out: causally it only ever feeds itself
        x = x[:, :N] + self.wpe0
        mask = None  # no window padded: is_causal, as transformers gives it
        if not bool(attention_mask.all()):
            keep = (
                attention_mask.bool()[:, :, None].expand(B, K, 3).reshape(B, T)[:, :N]
            )  # (R, s, a) per step
            mask = causal[None, None] & keep[:, None, None, :]
        last = len(self.blocks) - 1
        t = N
        for i, blk in enumerate(self.blocks):
            nh, hd, scale = blk.heads, blk.head_dim, blk.scale
            h = F.layer_norm(x, (H,), blk.ln_1[0], blk.ln_1[1], blk.ln_1[2])
            qkv = torch.addmm(blk.c_attn[1], h.view(-1, H), blk.c_attn[0]).view(B, N, 3 * H)
            q, k, v = qkv.split(H, dim=2)
            q = q.view(B, N, nh, hd).transpose(1, 2)
            k = k.view(B, N, nh, hd).transpose(1, 2)
            v = v.view(B, N, nh, hd).transpose(1, 2)
            if i == last and rows is not None:  # the rows the last state token needs: module docstring
                t = len(rows)
                m = causal[None, None, lo : lo + t] if mask is None else mask[:, :, lo : lo + t]
                y = F.scaled_dot_product_attention(
                    q[:, :, rows], k, v, attn_mask=m.expand(B, 1, t, N).contiguous(), scale=scale
                )
                x = x[:, lo : lo + t]
            else:
                y = F.scaled_dot_product_attention(
                    q, k, v, attn_mask=mask, scale=scale, is_causal=mask is None
                )
            y = y.transpose(1, 2).contiguous().reshape(B, t, H)
            # residual sums in place: IEEE addition is commutative, so the order of the operands is moot
            x = torch.addmm(blk.c_proj[1], y.view(-1, H), blk.c_proj[0]).view(B, t, H).add_(x)
            h = F.layer_norm(x, (H,), blk.ln_2[0], blk.ln_2[1], blk.ln_2[2])
            h = torch.addmm(blk.c_fc[1], h.view(-1, H), blk.c_fc[0])
            h = torch.relu_(h) if blk.act is None else blk.act(h)
            x = torch.addmm(blk.mlp_proj[1], h, blk.mlp_proj[0]).view(B, t, H).add_(x)
        # the last state token (position T - 2) of each window
        x = F.layer_norm(
            x[:, -1 if rows is not None else T - 2], (H,), self.ln_f[0], self.ln_f[1], self.ln_f[2]
        )
        # the action head on transformers' layout: x[:, 1] of a [B, K, 3, H] tensor permuted to [B, 3, K, H]
        if self._head_in.shape[0] < B or self._head_in.shape[1] != K or self._head_in.shape[3] != H:
            self._head_in = torch.zeros(B, K, 3, H)
        buf = self._head_in[:B]
        buf[:, K - 1, 1] = x
        out = F.linear(buf.permute(0, 2, 1, 3)[:, 1], *self.action_head)
        if self.action_tanh:
            out = torch.tanh(out)
        return out[:, -1]
