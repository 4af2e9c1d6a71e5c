"""Training settings of stage 2 (MAIDT and the behaviour-cloning baseline) in one frozen dataclass.

Every field has a one-line help (its docstring, shown by ``mmots train-dt --help``); types and ranges are
checked at construction by pydantic (:mod:`mmots._config`), bad values raise ``ValueError`` naming the field
and the value. A config is dumped next to the model it trained (``train_config.json``) and can be read back
from a JSON or TOML file (``DTConfig.from_file``) for ``mmots train-dt --config FILE``.

Defaults, chosen by measurement on a CPU (``python benchmarks/perf_dt.py``, its ``sizing`` block; the table
is in ``results/sizing.md``). The paper (Table 1: 5000 iterations) used "the usual Decision
Transformer settings" of Chen et al.: K = 20, 3 layers, 1 head, hidden 128, lr 1e-4 with warm-up, dropout 0.1,
batch 64. We keep the depth, head count, learning rate, warm-up, dropout, batch size and the 5000 iterations,
and halve the context (K = 10) and the width (hidden 64), because flight, not training, is what the budget
cannot afford: the evaluation grid flies every pursuer of 100 parallel episodes for up to 3000 steps, and the
cost of one action grows with K x hidden^2 (plus K^2 x hidden for attention). ``DTConfig.paper()`` gives the
paper's settings for a run that can afford them.

The stage-2 levers (``results/stage2_levers/README.md``) kept these: row ``paper-dt-size`` of
``levers.md`` (the paper's K 20 / hidden 128 on the team data) against row ``team-data``, and the
target-return sweep (``team-data-target-sweep.csv``) for the default target (``target_return=None``: the
highest return of the training table). ``top_fraction`` (1: every episode) is the switch of its "10 % BC"
row (``bc10-team``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field

from mmots._config import Finite, NonNegativeInt, PositiveFloat, PositiveInt, config, read_config_file


@config
class DTConfig:
    """Settings of one stage-2 training run (see the module docstring for the defaults' origin)."""

    # --- model ---
    context_length: PositiveInt = 10
    """K: steps of history the model sees (paper: 20)"""
    hidden_size: PositiveInt = 64
    """width of the GPT-2 blocks (paper: 128)"""
    n_layer: PositiveInt = 3
    """number of GPT-2 blocks"""
    n_head: PositiveInt = 1
    """attention heads per block (divides hidden_size)"""
    dropout: Annotated[float, Field(ge=0, lt=1)] = 0.1
    """dropout of embeddings, attention, residuals, in [0, 1)"""
    max_ep_len: PositiveInt = 3072
    """size of the timestep embedding; > the longest episode (3000 steps)"""
    return_conditioned: bool = True
    """True: MAIDT; False: behaviour cloning (returns-to-go fed as zeros)"""
    # --- data ---
    role: Literal["pursuer", "evader"] = "pursuer"
    """which rows of the table to train on"""
    top_fraction: Annotated[float, Field(gt=0, le=1)] = 1.0
    """fraction of the training episodes kept, best first by the mean return of their pursuers, in (0, 1];
    1: all. With ``return_conditioned=False``, 0.1 is CORL's "10 % BC" (filtered behaviour cloning)"""
    eval_fraction: Annotated[float, Field(gt=0, lt=1)] = 0.1
    """fraction of episodes held out for eval_loss (whole episodes), in (0, 1)"""
    eval_windows: PositiveInt = 1024
    """fixed number of held-out windows scored at each evaluation"""
    return_scale: PositiveFloat | None = None
    """returns-to-go are divided by this; None: the highest episode return"""
    target_return: Finite | None = None
    """default flight target return; None: the highest episode return"""
    # --- optimisation ---
    max_steps: PositiveInt = 5000
    """gradient steps (paper: 5000 iterations)"""
    batch_size: PositiveInt = 64
    """windows per gradient step"""
    learning_rate: PositiveFloat = 1e-4
    """peak AdamW learning rate"""
    weight_decay: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 1e-4
    """AdamW weight decay"""
    warmup_steps: NonNegativeInt = 500
    """linear warm-up steps to the peak rate"""
    max_grad_norm: PositiveFloat = 0.25
    """gradient-norm clipping threshold"""
    eval_steps: PositiveInt = 250
    """evaluate eval_loss every this many steps"""
    logging_steps: PositiveInt = 25
    """log the training loss every this many steps"""
    save_steps: NonNegativeInt = 500
    """checkpoint every this many steps so a killed run resumes; 0: never"""
    seed: NonNegativeInt = 0
    """seeds the split, the window order, init, dropout"""

    def _check(self) -> None:
        if self.hidden_size % self.n_head:
            raise ValueError(f"n_head: must divide hidden_size={self.hidden_size}, got {self.n_head!r}")
        if self.max_ep_len <= self.context_length:
            raise ValueError(
                f"max_ep_len: must exceed context_length={self.context_length}, got {self.max_ep_len!r}"
            )

    @classmethod
    def paper(cls, **changes: Any) -> DTConfig:
        """The paper's settings (the usual DT ones): K = 20, hidden 128, 3 layers, 1 head, 5000 iterations."""
        return cls(**{"context_length": 20, "hidden_size": 128, "n_layer": 3, "n_head": 1, **changes})

    # --- conversion ---
    def to_dict(self) -> dict[str, Any]:
        """Plain ``dict`` of every field (JSON-serialisable)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> DTConfig:
        """Build from a mapping; an unknown key raises ``ValueError`` naming it."""
        return cls(**values)

    @classmethod
    def from_file(cls, path: str | Path) -> DTConfig:
        """Read a ``.json`` or ``.toml`` file of fields (a TOML file may put them under a ``[dt]`` table)."""
        return cls.from_dict(read_config_file(path, table="dt"))

    def replace(self, **changes: Any) -> DTConfig:
        """A copy with ``changes`` applied (validated like a new config)."""
        return dataclasses.replace(self, **changes)
