"""Stage-2 speed: our Trainer path against a plain training loop, and batched against one-at-a-time flight.

1. Training steps/s of :class:`mmots.dt.train.DTTrainer` (the path ``train_dt`` runs, our collator
   included) against a plain ``DecisionTransformerModel`` forward/backward loop (``torch.optim.AdamW``
   with its defaults, linear warm-up, gradient clipping, the same masked MSE) on the SAME batches: the
   first batches of the Trainer's own data loader, collated before the plain loop's clock starts.
   Target: ratio >= 1.0. Our path wins mainly through the Trainer's default optimiser, the fused AdamW
   kernel (torch >= 2.8), against the per-parameter loop that ``torch.optim.AdamW`` runs on CPU.
2. Milliseconds per action of :class:`mmots.dt.policy.DecisionTransformerPolicy` flying all slots of
   ``episodes x pursuers`` in one forward pass, against one single-slot policy per slot.
3. (``sizing``) the CPU cost of the candidate model sizes behind the defaults of :mod:`mmots.dt.config`.

1 and 2 use the default model (``DTConfig()``: K = 10, 3 layers, 1 head, hidden 64) on a synthetic table in
the dataset schema. Times are CPU seconds of this process (``time.process_time``), not wall time, and the
two training paths alternate (A B A B ...); every step is timed and the median step is reported (the mean
beside it), because the 2-core machine is shared: under load, wall time measures the neighbours. With more than one torch thread CPU time
adds up over threads; ``--threads 1`` (the default here) gives the cost of one core.

    python benchmarks/perf_dt.py [--quick] [--threads N]        (prints a JSON dict)
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from transformers import PrinterCallback, TrainerCallback, set_seed

from mmots.dt.collator import WindowDataset
from mmots.dt.config import DTConfig
from mmots.dt.model import ModelMeta, build_model
from mmots.dt.policy import DecisionTransformerPolicy
from mmots.dt.synthetic import synthetic_table
from mmots.dt.train import DTTrainer, action_mse, prepare, resolve_dataset, training_arguments
from mmots.util import set_torch_threads


class _StepClock(TrainerCallback):
    """Per-step durations after the first ``skip`` (warm-up) steps: one full step cycle each (data loading,
    forward, backward, clipping, optimiser, scheduler, the Trainer's bookkeeping), from one ``on_step_end``
    to the next."""

    def __init__(self, skip: int, clock=time.process_time):
        self.skip = skip
        self.clock = clock
        self.last: float | None = None
        self.durations: list[float] = []

    def on_step_end(self, args, state, control, **kwargs):
        now = self.clock()
        if state.global_step > self.skip and self.last is not None:
            self.durations.append(now - self.last)
        self.last = now


def _trainer(config: DTConfig, source, workdir: Path, callbacks=()):
    _, collator, train_ends, eval_ends, meta = prepare(source, config)
    set_seed(config.seed)
    model = build_model(config, meta)
    args = training_arguments(config, workdir)
    trainer = DTTrainer(
        model=model,
        args=args,
        train_dataset=WindowDataset(train_ends),
        eval_dataset=WindowDataset(eval_ends[:1]),
        data_collator=collator,
        callbacks=list(callbacks),
    )
    trainer.remove_callback(PrinterCallback)
    return trainer, meta


def trainer_step_times(
    config: DTConfig, source, steps: int, skip: int, clock=time.process_time
) -> list[float]:
    """Seconds (of ``clock``) of each of ``steps`` steps of ``DTTrainer.train()`` after ``skip`` warm-up steps."""
    timer = _StepClock(skip, clock)
    with tempfile.TemporaryDirectory() as d:
        never = 10 * (skip + steps + 1)  # no evaluation or logging inside the timed steps
        cfg = config.replace(max_steps=skip + steps + 1, eval_steps=never, logging_steps=never, save_steps=0)
        trainer, _ = _trainer(cfg, source, Path(d), [timer])
        trainer.train()
    return timer.durations[:steps]


def trainer_batches(config: DTConfig, source, n: int) -> list[dict[str, torch.Tensor]]:
    """The first ``n`` batches the Trainer's data loader yields for ``config`` (the same windows, same order)."""
    with tempfile.TemporaryDirectory() as d:
        trainer, _ = _trainer(config.replace(max_steps=n), source, Path(d))
        out = []
        for batch in trainer.get_train_dataloader():
            out.append(batch)
            if len(out) == n:
                break
    return out


def plain_step_times(config: DTConfig, source, batches, skip: int, clock=time.process_time) -> list[float]:
    """Seconds (of ``clock``) of each step of a hand-written loop over ``batches`` after ``skip`` warm-up steps."""
    _, _, _, _, meta = prepare(source, config)
    set_seed(config.seed)
    model = build_model(config, meta).train()
    opt = torch.optim.AdamW(model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    warm = max(1, config.warmup_steps)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: min(1.0, (s + 1) / warm))
    durations = []
    for i, b in enumerate(batches):
        t0 = clock()
        out = model(
            states=b["states"],
            actions=b["actions"],
            returns_to_go=b["returns_to_go"],
            timesteps=b["timesteps"],
            attention_mask=b["attention_mask"],
            return_dict=True,
        )
        loss = action_mse(out.action_preds, b["actions"], b["attention_mask"])
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), config.max_grad_norm)
        opt.step()
        sched.step()
        if i >= skip:
            durations.append(clock() - t0)
    return durations


def policy_ms_per_action(model_dir: Path, episodes: int, pursuers: int, steps: int) -> dict[str, float]:
    """ms per action: one policy over ``episodes * pursuers`` slots against one single-slot policy per slot."""
    n = episodes * pursuers
    rng = np.random.default_rng(0)
    obs = rng.uniform(0, 50, size=(steps, n, 28)).astype(np.float32)
    rew = rng.choice([-2.0, 2.0], size=(steps, n)).astype(np.float32)
    done = np.zeros(n, dtype=bool)

    batched = DecisionTransformerPolicy.from_pretrained(model_dir)
    batched.reset([f"pursuer_{i % pursuers}" for i in range(n)])
    t0 = time.process_time()
    for t in range(steps):
        batched.act(obs[t])
        batched.observe(rew[t], done)
    t_batched = time.process_time() - t0

    singles = [DecisionTransformerPolicy.from_pretrained(model_dir) for _ in range(n)]
    for p in singles:
        p.reset(["pursuer_0"])
    t0 = time.process_time()
    for t in range(steps):
        for i, p in enumerate(singles):
            p.act(obs[t, i : i + 1])
            p.observe(rew[t, i : i + 1], done[:1])
    t_single = time.process_time() - t0
    per = steps * n
    return {
        "slots": n,
        "steps": steps,
        "batched_ms_per_action": 1e3 * t_batched / per,
        "single_ms_per_action": 1e3 * t_single / per,
        "batched_speedup": t_single / t_batched,
    }


#: the model sizes compared when the defaults were chosen (see mmots.dt.config)
SIZES = ((20, 128, 3), (20, 64, 3), (10, 128, 3), (10, 64, 3))


def sizing(steps: int = 5, slots: int = 400) -> list[dict[str, float]]:
    """CPU cost of each of :data:`SIZES` ``(K, hidden, layers)``: ms per training step (batch 64, fused
    AdamW) and ms per action when ``slots`` slots fly in one forward pass; random inputs."""
    rows = []
    g = torch.Generator().manual_seed(0)
    for k, hidden, layers in SIZES:
        config = DTConfig(context_length=k, hidden_size=hidden, n_layer=layers)
        meta = ModelMeta(tuple([0.0] * 28), tuple([1.0] * 28), 1.0, 1.0, k)
        torch.manual_seed(0)
        model = build_model(config, meta)

        def batch(n: int, k: int = k) -> dict[str, torch.Tensor]:
            return {
                "states": torch.randn(n, k, 28, generator=g),
                "actions": torch.rand(n, k, 2, generator=g) * 2 - 1,
                "returns_to_go": torch.randn(n, k, 1, generator=g),
                "timesteps": torch.randint(0, 3000, (n, k), generator=g),
                "attention_mask": torch.ones(n, k),
            }

        b = batch(config.batch_size)
        opt = torch.optim.AdamW(model.parameters(), lr=1e-4, fused=True)
        model.train()
        for i in range(steps + 2):
            if i == 2:
                t0 = time.process_time()
            loss = action_mse(model(**b, return_dict=True).action_preds, b["actions"], b["attention_mask"])
            opt.zero_grad()
            loss.backward()
            opt.step()
        train_ms = 1e3 * (time.process_time() - t0) / steps
        model.eval()
        f = batch(slots)
        with torch.inference_mode():
            model(**f)
            t0 = time.process_time()
            for _ in range(steps):
                model(**f)
        flight_ms = 1e3 * (time.process_time() - t0) / steps / slots
        rows.append(
            {
                "context_length": k,
                "hidden_size": hidden,
                "n_layer": layers,
                "train_ms_per_step": train_ms,
                "minutes_for_5000_steps": train_ms * 5000 / 6e4,
                "flight_ms_per_slot_step": flight_ms,
            }
        )
    return rows


def run(quick: bool = False, threads: int | None = 1) -> dict:
    """Run both measurements; returns a JSON-serialisable dict (``quick``: fewer steps, a few seconds)."""
    if threads is not None:
        set_torch_threads(threads)
    config = DTConfig(seed=0)
    table, stats = synthetic_table(n_episodes=12, n_pursuers=2, length=(200, 400), seed=0)
    source = resolve_dataset(table, **stats)
    steps, skip, repeats = (10, 3, 1) if quick else (60, 5, 5)

    batches = trainer_batches(config, source, skip + steps)
    ours, plain = [], []
    for _ in range(repeats):  # alternate so that a burst of load elsewhere hits both sides
        ours += trainer_step_times(config, source, steps, skip)
        plain += plain_step_times(config, source, batches, skip)
    # the median step is robust to the bursts of a shared machine; the mean is reported beside it
    med_ours, med_plain = statistics.median(ours), statistics.median(plain)
    train = {
        "batch_size": config.batch_size,
        "context_length": config.context_length,
        "hidden_size": config.hidden_size,
        "n_layer": config.n_layer,
        "timed_steps_each": len(ours),
        "trainer_steps_per_s": 1.0 / med_ours,
        "plain_steps_per_s": 1.0 / med_plain,
        "ratio": med_plain / med_ours,
        "ratio_of_means": statistics.fmean(plain) / statistics.fmean(ours),
        "cpu_s_per_step": med_ours,
        "cpu_minutes_for_max_steps": config.max_steps * med_ours / 60.0,
    }
    with tempfile.TemporaryDirectory() as d:
        set_seed(0)
        _, _, _, _, meta = prepare(source, config)
        build_model(config, meta).save_pretrained(d)
        flight = policy_ms_per_action(
            Path(d), episodes=4 if quick else 16, pursuers=4, steps=5 if quick else 25
        )
    return {
        "torch_threads": torch.get_num_threads(),
        "train": train,
        "flight": flight,
        "sizing": sizing(steps=2 if quick else 5, slots=100 if quick else 400),
        "meets_target": train["ratio"] >= 1.0 and flight["batched_speedup"] > 1.0,
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a few seconds instead of about a minute")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    a = parser.parse_args()
    print(json.dumps(run(a.quick, a.threads), indent=2))
