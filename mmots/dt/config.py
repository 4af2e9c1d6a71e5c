"""Training settings of stage 2 (MAIDT and the behaviour-cloning baseline) in one frozen dataclass.

Every field has a one-line help (``DTConfig.help()``); bad values raise ``ValueError`` naming the field and
the value. A config is dumped next to the model it trained (``train_config.json``) and can be read back from a
JSON or TOML file (``DTConfig.from_file``) for ``mmots train-dt --config FILE``.

Defaults, chosen by measurement on the 2-core CPU (``python benchmarks/perf_dt.py``, its ``sizing`` block:
CPU time of one torch thread, measured while the machine was shared, so absolute numbers are pessimistic).
The paper (Table 1: 5000 iterations) used "the usual Decision Transformer settings" of Chen et al.: K = 20,
3 layers, 1 head, hidden 128, lr 1e-4 with warm-up, dropout 0.1, batch 64. We keep the depth, head count,
learning rate, warm-up, dropout, batch size and the 5000 iterations, and halve the context (K = 10) and the
width (hidden 64), because flight, not training, is what the budget cannot afford: the evaluation grid flies
every pursuer of 100 parallel episodes for up to 3000 steps, and the cost of one action grows with
K x hidden^2 (plus K^2 x hidden for attention).

=====================  ======================  ==================  ====================================
model                  train, batch 64         5000 steps          flight, 400 slots in one pass
=====================  ======================  ==================  ====================================
K 20, hidden 128, L 3  233 ms / step           19 min              1.24 ms per slot-step
K 20, hidden 64, L 3   117 ms / step           10 min              0.50 ms per slot-step
K 10, hidden 128, L 3  141 ms / step           12 min              0.72 ms per slot-step
K 10, hidden 64, L 3   57 ms / step (default)  4.7 min             0.28 ms per slot-step
=====================  ======================  ==================  ====================================

The full protocol trains 6 models (MAIDT and BC x 3 pipeline seeds) and flies about 1.6 M slot-steps per
seed (9 cells x 100 episodes x 3 pursuers on average x ~300 steps, MAIDT and BC): about 1.9 h of training and
1.7 h of flight with the paper's model, over the 3 h budget before stage 1 has even run, against about 0.5 h
and 0.4 h with the default. ``DTConfig.paper()`` gives the paper's settings for a run that can afford them.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any


def _help(text: str) -> dict[str, str]:
    return {"help": text}


@dataclasses.dataclass(frozen=True)
class DTConfig:
    """Settings of one stage-2 training run (see the module docstring for the defaults' origin)."""

    # --- model ---
    context_length: int = dataclasses.field(
        default=10, metadata=_help("K: steps of history the model sees (paper: 20)")
    )
    hidden_size: int = dataclasses.field(default=64, metadata=_help("width of the GPT-2 blocks (paper: 128)"))
    n_layer: int = dataclasses.field(default=3, metadata=_help("number of GPT-2 blocks"))
    n_head: int = dataclasses.field(
        default=1, metadata=_help("attention heads per block (divides hidden_size)")
    )
    dropout: float = dataclasses.field(
        default=0.1, metadata=_help("dropout of embeddings, attention, residuals")
    )
    max_ep_len: int = dataclasses.field(
        default=3072, metadata=_help("size of the timestep embedding; > the longest episode (3000 steps)")
    )
    return_conditioned: bool = dataclasses.field(
        default=True, metadata=_help("True: MAIDT; False: behaviour cloning (returns-to-go fed as zeros)")
    )
    # --- data ---
    role: str = dataclasses.field(default="pursuer", metadata=_help("which rows of the table to train on"))
    eval_fraction: float = dataclasses.field(
        default=0.1, metadata=_help("fraction of episodes held out for eval_loss (whole episodes)")
    )
    eval_windows: int = dataclasses.field(
        default=1024, metadata=_help("fixed number of held-out windows scored at each evaluation")
    )
    return_scale: float | None = dataclasses.field(
        default=None, metadata=_help("returns-to-go are divided by this; None: the highest episode return")
    )
    target_return: float | None = dataclasses.field(
        default=None, metadata=_help("default flight target return; None: the highest episode return")
    )
    # --- optimisation ---
    max_steps: int = dataclasses.field(
        default=5000, metadata=_help("gradient steps (paper: 5000 iterations)")
    )
    batch_size: int = dataclasses.field(default=64, metadata=_help("windows per gradient step"))
    learning_rate: float = dataclasses.field(default=1e-4, metadata=_help("peak AdamW learning rate"))
    weight_decay: float = dataclasses.field(default=1e-4, metadata=_help("AdamW weight decay"))
    warmup_steps: int = dataclasses.field(
        default=500, metadata=_help("linear warm-up steps to the peak rate")
    )
    max_grad_norm: float = dataclasses.field(default=0.25, metadata=_help("gradient-norm clipping threshold"))
    eval_steps: int = dataclasses.field(
        default=250, metadata=_help("evaluate eval_loss every this many steps")
    )
    logging_steps: int = dataclasses.field(
        default=25, metadata=_help("log the training loss every this many steps")
    )
    save_steps: int = dataclasses.field(
        default=500, metadata=_help("checkpoint every this many steps so a killed run resumes; 0: never")
    )
    seed: int = dataclasses.field(
        default=0, metadata=_help("seeds the split, the window order, init, dropout")
    )

    def __post_init__(self) -> None:
        def bad(name: str, why: str) -> ValueError:
            return ValueError(f"DTConfig.{name}: {why}, got {getattr(self, name)!r}")

        positive_ints = (
            "context_length",
            "hidden_size",
            "n_layer",
            "n_head",
            "max_ep_len",
            "eval_windows",
            "max_steps",
            "batch_size",
            "eval_steps",
            "logging_steps",
        )
        for name in positive_ints:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise bad(name, "must be a positive integer")
        for name in ("warmup_steps", "save_steps", "seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise bad(name, "must be a non-negative integer")
        if self.hidden_size % self.n_head:
            raise bad("n_head", f"must divide hidden_size={self.hidden_size}")
        if self.max_ep_len <= self.context_length:
            raise bad("max_ep_len", f"must exceed context_length={self.context_length}")
        finite = ("dropout", "eval_fraction", "learning_rate", "weight_decay", "max_grad_norm")
        for name in finite:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise bad(name, "must be a finite number")
        if not 0.0 <= self.dropout < 1.0:
            raise bad("dropout", "must lie in [0, 1)")
        if not 0.0 < self.eval_fraction < 1.0:
            raise bad("eval_fraction", "must lie in (0, 1)")
        if self.learning_rate <= 0:
            raise bad("learning_rate", "must be > 0")
        if self.weight_decay < 0:
            raise bad("weight_decay", "must be >= 0")
        if self.max_grad_norm <= 0:
            raise bad("max_grad_norm", "must be > 0")
        if self.return_scale is not None and (
            isinstance(self.return_scale, bool)
            or not isinstance(self.return_scale, (int, float))
            or not math.isfinite(self.return_scale)
            or self.return_scale <= 0
        ):
            raise bad("return_scale", "must be a finite number > 0 or None")
        if self.target_return is not None and (
            isinstance(self.target_return, bool)
            or not isinstance(self.target_return, (int, float))
            or not math.isfinite(self.target_return)
        ):
            raise bad("target_return", "must be a finite number or None")
        if not isinstance(self.return_conditioned, bool):
            raise bad("return_conditioned", "must be a bool")
        if self.role not in ("pursuer", "evader"):
            raise bad("role", "must be 'pursuer' or 'evader'")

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
        if not isinstance(values, dict):
            raise ValueError(f"DTConfig: expected a mapping of fields, got {type(values).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        for key in values:
            if key not in known:
                raise ValueError(
                    f"DTConfig.{key}: unknown field (value {values[key]!r}); known: {sorted(known)}"
                )
        return cls(**values)

    @classmethod
    def from_file(cls, path: str | Path) -> DTConfig:
        """Read a ``.json`` or ``.toml`` file of fields (a TOML file may put them under a ``[dt]`` table)."""
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"config: file {str(path)!r} does not exist")
        if path.suffix == ".toml":
            import tomllib

            values = tomllib.loads(path.read_text())
            values = values.get("dt", values)
        elif path.suffix == ".json":
            values = json.loads(path.read_text())
        else:
            raise ValueError(f"config: expected a .json or .toml file, got {str(path)!r}")
        return cls.from_dict(values)

    def replace(self, **changes: Any) -> DTConfig:
        """A copy with ``changes`` applied (validated like a new config)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def help(cls) -> dict[str, str]:
        """``{field: one-line help}`` for every field."""
        return {f.name: f.metadata.get("help", "") for f in dataclasses.fields(cls)}
