"""Hostile files and careless commands: every case, tried again, in one table.

    python benchmarks/hostile.py [--only SUBSTRING ...] [--fast] [--keep DIR]

Each case plants a payload, edits a file, gives a careless command or kills a run with ``kill -9``, on tiny
settings in a temporary directory, and checks what mmots does: a pickle payload never runs (each one
``touch``-es a marker file when unpickled), a refusal is one line naming the field or the file, nothing the
command did not write is deleted or overwritten, a killed run resumes to the bytes of an uninterrupted one.
Sections ``1`` .. ``6`` and ``kill`` cover loading that runs code, writing over what mmots did not
write, unchecked numbers, resume, obstacles, sizes and ``kill -9``; ``lost``, ``mixed``, ``one line`` and
``ray`` cover user data lost, two writers or an edited cache silently mixed, tracebacks and Ctrl-C
instead of one line, the Ray backend on the release its extra installs. Every refusal is also checked not
to advise turning a safety check off (torch's "re-running with weights_only=False will likely succeed").
The script prints one table (section, case, expected behaviour, observed, ok) and the
counts; it exits 1 when any case is not ok. ``--fast`` runs the cases that need no training and kill
nothing (``tests/test_hostile_script.py`` runs them, so that the list cannot rot); ``--only`` the cases
whose name contains one of the substrings. Commands run in this process through ``mmots.cli.main`` (one
torch thread); the ``kill -9`` cases run the killed command in a subprocess and resume it here.
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import csv
import functools
import io
import json
import math
import os
import pickle
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import traceback
import warnings
import zipfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ARENA = {"mode": "train", "n_pursuers": 2, "n_evaders": 2, "max_steps": 20}
TINY_SAC = {"learning_starts": 10, "batch_size": 8, "buffer_size": 500, "policy_kwargs": {"net_arch": [8]}}
GRID = ["--capture-distance", "8", "--pursuers", "2", "--episodes", "1", "--max-steps", "10", "--quiet"]
GRID4 = ["--capture-distance", "6", "8", "--pursuers", "2", "3", "--episodes", "2", "--max-steps", "15"]
TINY_DT = ["--context-length", "4", "--hidden-size", "16", "--n-layer", "1", "--n-head", "2",
           "--batch-size", "8", "--eval-steps", "10", "--logging-steps", "10", "--max-ep-len", "64",
           "--eval-windows", "16", "--quiet"]  # fmt: skip
USER_TEXT = "the user's notes\n"


class NotOk(Exception):
    """A case's observation when it is not the expected behaviour."""


def check(cond: bool, observed: str) -> None:
    if not cond:
        raise NotOk(observed)


# ------------------------------------------------------------------------------------------------ payloads
class Payload:
    """Unpickling this runs ``touch MARKER`` (pickled as a call of ``os.system``: no class is needed)."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self) -> tuple[Any, ...]:
        return (os.system, (f"touch {self.marker}",))


def rewrite_zip(path: Path, changes: dict[str, bytes]) -> None:
    """Replace (or add) entries of a zip, as an attacker with write access would."""
    with zipfile.ZipFile(path) as z:
        entries = {n: z.read(n) for n in z.namelist()}
    entries.update(changes)
    with zipfile.ZipFile(path, "w") as z:
        for n, b in entries.items():
            z.writestr(n, b)


def plant_in_data(path: Path, marker: Path, key: str = "policy_kwargs") -> None:
    """Swap the cloudpickled ``key`` entry of an SB3 zip's ``data`` JSON for the payload."""
    with zipfile.ZipFile(path) as z:
        data = json.loads(z.read("data"))
    data[key][":serialized:"] = base64.b64encode(pickle.dumps(Payload(marker))).decode()
    rewrite_zip(path, {"data": json.dumps(data).encode()})


def rehash(d: Path, key: str = "sha256", **changes: Any) -> None:
    """Recompute the SHA-256 entries of a manifest (not a signature: anyone can) and apply ``changes``."""
    from mmots.util import file_sha256

    man = json.loads((d / "manifest.json").read_text())
    names = sorted(p.name for p in d.iterdir() if p.is_file() and p.name != "manifest.json")
    man[key] = {n: file_sha256(d / n) for n in names if not n.startswith(".")}
    man.update(changes)
    (d / "manifest.json").write_text(json.dumps(man))


# ------------------------------------------------------------------------------------------------ running
@dataclass
class Ran:
    rc: int
    out: str
    err: str

    @property
    def err_lines(self) -> list[str]:
        """stderr without tqdm/transformers bars and Python's warning source lines."""
        return [ln for ln in self.err.splitlines() if ln.strip() and "\r" not in ln and "it/s]" not in ln]


def cli(*argv: str) -> Ran:
    """``mmots ARGV`` in this process: exit status, stdout, stderr."""
    from mmots.cli import main

    out, err = io.StringIO(), io.StringIO()
    trusted = os.environ.get("MMOTS_TRUST_PICKLE")  # --trust-pickle sets it for the command's process only
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), warnings.catch_warnings():
        warnings.simplefilter("always")
        try:
            rc = main(list(argv))
        except SystemExit as e:
            rc = int(e.code or 0)
        finally:
            if trusted is None:
                os.environ.pop("MMOTS_TRUST_PICKLE", None)
            else:
                os.environ["MMOTS_TRUST_PICKLE"] = trusted
    return Ran(int(rc or 0), out.getvalue(), err.getvalue())


#: advice a refusal must never give: to turn the safety check off that refused a hostile file
UNSAFE_ADVICE = ("weights_only", "allow_pickle=True", "trust_remote_code=True")


def no_unsafe_advice(text: str) -> None:
    found = [a for a in UNSAFE_ADVICE if a in text]
    check(not found, f"the refusal advises {found}: {text[:150]}")


def refused_in_one_line(r: Ran, *needles: str) -> str:
    """Check ``r`` is exit status 2 with a one-line error holding every needle and no advice to disable a
    safety check; return that line."""
    lines = [ln for ln in r.err_lines if "error" in ln]
    check(r.rc == 2, f"exit {r.rc}: {(r.err_lines or [''])[-1][:150]}")
    check(len(lines) == 1, f"{len(lines)} error lines: {r.err[-200:]!r}")
    no_unsafe_advice(r.err)
    missing = [n for n in needles if n not in lines[0]]
    check(not missing, f"error lacks {missing}: {lines[0][:160]}")
    return f"exit 2: {short(lines[0])}"


def short(s: str, n: int = 110) -> str:
    s = " ".join(str(s).split())
    for prefix in (str(TMP.root) + "/",) if TMP.root else ():
        s = s.replace(prefix, "")
    return s if len(s) <= n else s[: n - 1] + "…"


def value_error(fn: Callable[[], Any], *needles: str) -> str:
    """Check ``fn()`` raises a one-line ValueError starting with/holding every needle."""
    try:
        fn()
    except ValueError as e:
        msg = str(e)
        check("\n" not in msg, f"multi-line: {msg[:120]!r}")
        no_unsafe_advice(msg)
        missing = [n for n in needles if n not in msg]
        check(not missing, f"message lacks {missing}: {msg[:150]}")
        return f"ValueError: {short(msg, 100)}"
    raise NotOk("accepted")


def subprocess_env() -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}
    env.pop("MMOTS_TRUST_PICKLE", None)
    return env


def killed(argv: Sequence[str], when: Callable[[], bool], timeout_s: float = 240.0) -> str:
    """Run ``argv`` in a subprocess and ``kill -9`` it as soon as ``when()`` holds; what it did meanwhile."""
    proc = subprocess.Popen(
        list(argv), env=subprocess_env(), cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    deadline = time.monotonic() + timeout_s
    try:
        while not when():
            if proc.poll() is not None:
                err = proc.stderr.read().decode() if proc.stderr else ""
                raise NotOk(f"finished (exit {proc.returncode}) before the kill point: {err[-150:]}")
            if time.monotonic() > deadline:
                raise NotOk("never reached the kill point")
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        return f"killed -9 (exit {proc.returncode})"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def mmots_argv(*argv: str) -> list[str]:
    return [sys.executable, "-m", "mmots", *argv]


def user_file(d: Path, name: str = "notes.txt") -> Path:
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_text(USER_TEXT)
    return d / name


# ------------------------------------------------------------------------------------------------ fixtures
class Tmp:
    """The temporary root and the tiny artefacts cases share (each built when first asked for)."""

    root: Path | None = None

    def path(self, name: str) -> Path:
        assert self.root is not None
        p = self.root / name
        if p.exists():
            raise RuntimeError(f"case directory {p} used twice")
        return p

    def copy(self, src: Path, name: str) -> Path:
        dst = self.path(name)
        shutil.copytree(src, dst)
        return dst

    def sac_config(self, **changes: Any) -> Any:
        from mmots.marl import TrainSACConfig

        base = TrainSACConfig(
            arena=ARENA, sac=TINY_SAC, seed=3, episodes=2, checkpoint_every=1, progress_bar=False
        )
        return base.replace(**changes)

    @functools.cached_property
    def sac_run(self) -> Path:
        """A 2-episode stage-1 run (checkpoints after each episode)."""
        from mmots.marl import train_sac

        out = self.path("fixture-sac")
        train_sac(self.sac_config(), out)
        return out

    @functools.cached_property
    def config_file(self) -> Path:
        f = self.path("fixture-sac.json")
        f.write_text(json.dumps(self.sac_config().to_dict()))
        return f

    @functools.cached_property
    def foreign(self) -> Path:
        """A folder of plain SB3 ``SAC`` zips (MlpPolicy): only ``SAC.load``, i.e. unpickling, reads them."""
        from stable_baselines3 import SAC

        from mmots.envs import pursuit_evasion_v0
        from mmots.marl.manager import placeholder_env

        env = pursuit_evasion_v0.parallel_env(**ARENA)
        d = self.path("fixture-foreign") / "best"
        d.mkdir(parents=True)
        for agent in ("pursuer_0", "pursuer_1"):
            sac = SAC("MlpPolicy", placeholder_env(env, agent), policy_kwargs={"net_arch": [8]}, device="cpu")
            sac.save(d / f"{agent}.zip")
        return d

    @functools.cached_property
    def dataset(self) -> Path:
        """4 scripted train-mode episodes of 30 steps (2 per tier)."""
        out = self.path("fixture-ds")
        r = cli("collect", "--out", str(out), "--episodes", "2", "--tiers", "expert=scripted", "random",
                "--arena", "max_steps=30", "--seed", "5", "--no-progress")  # fmt: skip
        assert r.rc == 0, r.err
        return out

    @functools.cached_property
    def model(self) -> Path:
        """A tiny MAIDT model trained by ``train-dt`` (20 steps)."""
        out = self.path("fixture-model")
        r = cli("train-dt", "--dataset", str(self.dataset), "--out", str(out), "--max-steps", "20", *TINY_DT)
        assert r.rc == 0, r.err
        return out


TMP = Tmp()


# ------------------------------------------------------------------------------------------------ the cases
@dataclass(frozen=True)
class Case:
    section: str
    name: str
    expected: str
    run: Callable[[], str]
    fast: bool


CASES: list[Case] = []


def case(section: str, name: str, expected: str, *, fast: bool = False) -> Callable[[Callable[[], str]], Any]:
    def register(fn: Callable[[], str]) -> Callable[[], str]:
        CASES.append(Case(section, name, expected, fn, fast))
        return fn

    return register


# ---- 1. loading runs code
@case(
    "1", "payload in a policy zip's data: evaluate sac:DIR", "flies from weights + JSON; payload never runs"
)
def _() -> str:
    d = TMP.copy(TMP.sac_run, "1-zip-data")
    marker = d / "RAN"
    plant_in_data(d / "best" / "pursuer_0.zip", marker)
    plant_in_data(d / "best" / "pursuer_1.zip", marker, key="ep_info_buffer")
    rehash(d / "best")  # the attacker recomputes the hashes
    r = cli("evaluate", "--policy", f"sac:{d}", *GRID)
    check(not marker.exists(), f"payload RAN (exit {r.rc})")
    check(r.rc == 0, f"exit {r.rc}: {r.err[-150:]}")
    return "exit 0, payload not run"


@case(
    "1",
    "payload in a policy zip's data: collect --policies",
    "collects from weights + JSON; payload never runs",
)
def _() -> str:
    d = TMP.copy(TMP.sac_run, "1-zip-collect")
    marker = d / "RAN"
    plant_in_data(d / "best" / "pursuer_0.zip", marker)
    rehash(d / "best")
    r = cli("collect", "--out", str(TMP.path("1-zip-collect-ds")), "--policies", str(d), "--episodes", "1",
            "--arena", "max_steps=10", "--no-progress")  # fmt: skip
    check(not marker.exists(), f"payload RAN (exit {r.rc})")
    check(r.rc == 0, f"exit {r.rc}: {r.err[-150:]}")
    return "exit 0, payload not run"


@case("1", "pickled object as the zip's policy.pth", "refused in one line naming the zip; payload never runs")
def _() -> str:
    import torch

    d = TMP.copy(TMP.sac_run, "1-pth")
    marker = d / "RAN"
    buf = io.BytesIO()
    torch.save({"actor.mu.weight": Payload(marker)}, buf)
    rewrite_zip(d / "best" / "pursuer_0.zip", {"policy.pth": buf.getvalue()})
    rehash(d / "best")
    r = cli("evaluate", "--policy", f"sac:{d}", *GRID)
    check(not marker.exists(), "payload RAN")
    return refused_in_one_line(r, "pursuer_0.zip")


@case(
    "1",
    "rng.pkl payload in a checkpoint: train-sac --resume",
    "skipped naming format 1, resume refused; never runs",
)
def _() -> str:
    from mmots.marl.checkpoint import list_checkpoints

    d = TMP.copy(TMP.sac_run, "1-rng")
    marker = d / "RAN"
    for ck in list_checkpoints(d / "checkpoints"):
        (ck / "rng.json").unlink()
        (ck / "rng.pkl").write_bytes(pickle.dumps(Payload(marker)))
        rehash(ck, key="files", format=1)
    r = cli("train-sac", "--out", str(d), "--config", str(TMP.config_file), "--resume", "--episodes", "3")
    check(not marker.exists(), "payload RAN")
    check("format 1" in r.err, "the skipped checkpoints' format is not named")
    return refused_in_one_line(r, "another format")


@case(
    "1", "pickled replay buffer in a checkpoint: --resume", "refused in one line naming the file; never runs"
)
def _() -> str:
    from mmots.marl.checkpoint import list_checkpoints

    d = TMP.copy(TMP.sac_run, "1-replay")
    marker = d / "RAN"
    ck = list_checkpoints(d / "checkpoints")[-1]
    with open(ck / "pursuer_0.replay.npz", "wb") as f:
        np.savez(f, pos=np.int64(0), full=np.bool_(False), observations=np.array([Payload(marker)]))
    rehash(ck, key="files")
    r = cli("train-sac", "--out", str(d), "--config", str(TMP.config_file), "--resume", "--episodes", "3")
    check(not marker.exists(), "payload RAN")
    return refused_in_one_line(r, "pursuer_0.replay.npz")


@case(
    "1",
    "foreign SB3 zip: evaluate sac:DIR [--trust-pickle]",
    "refused naming --trust-pickle; with it: flies, says so",
)
def _() -> str:
    refused = refused_in_one_line(cli("evaluate", "--policy", f"sac:{TMP.foreign}", *GRID), "--trust-pickle")
    r = cli("evaluate", "--policy", f"sac:{TMP.foreign}", "--trust-pickle", *GRID)
    check(r.rc == 0 and "unpickled" in r.err, f"with the flag: exit {r.rc}, warned={'unpickled' in r.err}")
    return f"{refused}; with it exit 0 + warning"


# ---- 2. writing over what mmots did not write
@case("2", "train-sac --out a user's non-empty dir", "refused (with or without flags); every file kept")
def _() -> str:
    d = TMP.path("2-user")
    f = user_file(d, "config.json")
    user_file(d / "best", "mine.txt")
    outs = [cli("train-sac", "--out", str(d), "--episodes", "1", "--no-progress-bar", *fl)
            for fl in ([], ["--resume"], ["--overwrite"])]  # fmt: skip
    for r in outs:
        refused_in_one_line(r, "not an mmots output directory")
    check(
        f.read_text() == USER_TEXT and (d / "best" / "mine.txt").read_text() == USER_TEXT,
        "user files changed",
    )
    return f"3 x {refused_in_one_line(outs[0])[:60]}…; files kept"


@case(
    "2",
    "train-sac --out its own run: no flag / --overwrite with a user file",
    "needs --resume/--overwrite; user file kept",
)
def _() -> str:
    d = TMP.copy(TMP.sac_run, "2-own")
    before = (d / "manifest.json").read_text()
    a = refused_in_one_line(
        cli("train-sac", "--out", str(d), "--config", str(TMP.config_file)), "--resume or --overwrite"
    )
    f = user_file(d)
    refused_in_one_line(
        cli("train-sac", "--out", str(d), "--config", str(TMP.config_file), "--overwrite"), "notes.txt"
    )
    check(
        (d / "manifest.json").read_text() == before and f.read_text() == USER_TEXT, "run or user file changed"
    )
    check((d / "best").is_dir() and (d / "final").is_dir(), "best/ or final/ deleted")
    return f"{a[:70]}…; --overwrite refused naming notes.txt"


@case(
    "2",
    "evaluate --out over a user's table2.md / its own output",
    "refused; own output needs --overwrite",
    fast=True,
)
def _() -> str:
    d = TMP.path("2-eval")
    g = user_file(d, "table2.md")
    refused_in_one_line(
        cli("evaluate", "--policy", "scripted", *GRID, "--out", str(d)), "not an mmots output"
    )
    check(g.read_text() == USER_TEXT, "user's table2.md changed")
    own = TMP.path("2-eval-own")
    check(cli("evaluate", "--policy", "scripted", *GRID, "--out", str(own)).rc == 0, "first evaluate failed")
    table = (own / "table2.md").read_text()
    b = refused_in_one_line(cli("evaluate", "--policy", "scripted", *GRID, "--out", str(own)), "--overwrite")
    check((own / "table2.md").read_text() == table, "own table2.md rewritten")
    return f"user dir refused; {b[:70]}…"


@case(
    "2", "reproduce --out a user's dir holding run.json", "refused before any stage; run.json kept", fast=True
)
def _() -> str:
    d = TMP.path("2-repro")
    g = user_file(d, "run.json")
    r = cli("reproduce", "--profile", "smoke", "--out", str(d), "--quiet")
    out = refused_in_one_line(r, "not an mmots output directory")
    check(g.read_text() == USER_TEXT and sorted(p.name for p in d.iterdir()) == ["run.json"], "dir changed")
    return out


# ---- 3. unchecked numbers
def _edited_dataset(name: str, edit: Callable[[dict[str, Any]], None]) -> Path:
    d = TMP.copy(TMP.dataset, name)
    m = json.loads((d / "manifest.json").read_text())
    edit(m)
    (d / "manifest.json").write_text(json.dumps(m))
    return d


for _field, _edit in (
    ("obs_std[5]=0", lambda m: m["obs_std"].__setitem__(5, 0.0)),
    ("obs_mean[0]+1e-9", lambda m: m["obs_mean"].__setitem__(0, m["obs_mean"][0] + 1e-9)),
    ("max_return=1e9", lambda m: m.__setitem__("max_return", 1e9)),
):

    @case("3", f"dataset manifest edited: {_field}", "dataset-info and train-dt refuse in one line naming it")
    def _(field: str = _field, edit: Callable[[dict[str, Any]], None] = _edit) -> str:
        d = _edited_dataset(f"3-ds-{field}", edit)
        name = field.split("[")[0].split("=")[0]
        a = refused_in_one_line(cli("dataset-info", str(d)), name)
        refused_in_one_line(
            cli(
                "train-dt",
                "--dataset",
                str(d),
                "--out",
                str(TMP.path(f"3-m-{field}")),
                "--max-steps",
                "2",
                *TINY_DT,
            ),
            name,
        )
        return a


def _model_copy(name: str, manifest: bool = True) -> Path:
    d = TMP.copy(TMP.model, name)
    if not manifest:
        (d / "manifest.json").unlink()
    return d


def _dt_eval(d: Path) -> Ran:
    return cli("evaluate", "--policy", f"dt:{d}", *GRID)


@case("3", "one flipped byte in model.safetensors", "evaluate refuses in one line naming the file")
def _() -> str:
    d = _model_copy("3-flip")
    w = d / "model.safetensors"
    b = bytearray(w.read_bytes())
    b[len(b) // 2] ^= 0x01
    w.write_bytes(bytes(b))
    return refused_in_one_line(_dt_eval(d), "model.safetensors", "SHA-256")


@case("3", "model without manifest.json", "flown, with a one-line warning that it is unverified")
def _() -> str:
    r = _dt_eval(_model_copy("3-nomanifest", manifest=False))
    warned = [ln for ln in r.err_lines if "manifest.json" in ln and "unverified" in ln]
    check(r.rc == 0 and len(warned) == 1, f"exit {r.rc}, {len(warned)} warnings")
    return f"exit 0, warns: {short(warned[0].split('UserWarning: ')[-1], 70)}"


@case("3", "context_length=500 in config.json (hashed / unhashed)", "refused in one line either way")
def _() -> str:
    out = []
    for hashed in (True, False):
        d = _model_copy(f"3-ctx-{hashed}", manifest=hashed)
        cfg = json.loads((d / "config.json").read_text())
        cfg["mmots"]["context_length"] = 500
        (d / "config.json").write_text(json.dumps(cfg))
        out.append(refused_in_one_line(_dt_eval(d), "config.json" if hashed else "context_length 500"))
    return f"{out[0][:55]}… / {out[1][-45:]}"


@case("3", "truncated config.json / model.safetensors (unhashed)", "one-line error, no traceback")
def _() -> str:
    seen = []
    for name in ("config.json", "model.safetensors"):
        d = _model_copy(f"3-trunc-{name}", manifest=False)
        f = d / name
        f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
        r = _dt_eval(d)
        check("Traceback" not in r.err, f"{name}: traceback")
        seen.append(refused_in_one_line(r))
    return " / ".join(s[:60] for s in seen)


@case("3", "wrong layer count (n_layer 1 -> 2, unhashed)", "refused in one line: weights do not fit")
def _() -> str:
    d = _model_copy("3-layers", manifest=False)
    cfg = json.loads((d / "config.json").read_text())
    cfg["n_layer"] += 1
    (d / "config.json").write_text(json.dumps(cfg))
    return refused_in_one_line(_dt_eval(d), "do not fit")


@case(
    "3",
    "team dir: a member's config.json edited / team.json members swapped",
    "refused in one line naming the file",
)
def _() -> str:
    from mmots.dt.team import write_team

    out = []
    for what in ("member", "swap"):
        root = TMP.path(f"3-team-{what}")
        for n in (2, 3):
            shutil.copytree(TMP.model, root / f"n{n}")
        write_team(root, "dt", [2, 3])
        if what == "member":
            f = root / "n2" / "config.json"
            cfg = json.loads(f.read_text())
            cfg["mmots"]["target_return"] = 1e9
            f.write_text(json.dumps(cfg))
        else:
            t = json.loads((root / "team.json").read_text())
            t["models"] = {"2": "n3", "3": "n2"}
            (root / "team.json").write_text(json.dumps(t))
        r = cli("evaluate", "--policy", f"team:{root}", *GRID)
        out.append(refused_in_one_line(r, "n2/config.json" if what == "member" else "team.json", "SHA-256"))
    return "exit 2 naming n2/config.json (SHA-256 differs) / naming team.json (SHA-256 differs)"


@case("3", "stage-1 run: config.json or a best/ zip edited", "sac:RUN refused in one line naming the file")
def _() -> str:
    d = TMP.copy(TMP.sac_run, "3-sac-edit")
    with open(d / "config.json", "a") as f:
        f.write(" ")
    a = refused_in_one_line(cli("evaluate", "--policy", f"sac:{d}", *GRID), "config.json", "SHA-256")
    (d / "config.json").write_text((TMP.sac_run / "config.json").read_text())
    z = d / "best" / "pursuer_1.zip"
    b = bytearray(z.read_bytes())
    b[len(b) // 3] ^= 0x01
    z.write_bytes(bytes(b))
    refused_in_one_line(cli("evaluate", "--policy", f"sac:{d}", *GRID), "pursuer_1.zip")
    return f"{a[:80]}…; the zip likewise"


# ---- 4. --resume with another configuration
@case(
    "4",
    "train-sac --resume --config with another max_steps / capture distance / lr / seed",
    "refused naming the field; config.json kept",
)
def _() -> str:
    d = TMP.copy(TMP.sac_run, "4-resume")
    saved = (d / "config.json").read_text()
    base = TMP.sac_config()
    fields = {
        "arena.max_steps": {"arena": {**ARENA, "max_steps": 25}},
        "arena.capture_distance": {"arena": {**ARENA, "capture_distance": 9.0}},
        "sac.learning_rate": {"sac": {**TINY_SAC, "learning_rate": 1e-3}},
        "seed": {"seed": 4},
    }
    for field, changes in fields.items():
        other = TMP.path(f"4-{field}.json")
        other.write_text(json.dumps(base.replace(**changes).to_dict()))
        r = cli("train-sac", "--out", str(d), "--config", str(other), "--resume", "--episodes", "3")
        refused_in_one_line(r, f"{field}: differs")
    check((d / "config.json").read_text() == saved, "config.json rewritten")
    return f"4/4 refused naming {', '.join(fields)}"


# ---- 5. obstacles
@case("5", "polygon with a repeated vertex", "ValueError naming obstacles[0].vertices", fast=True)
def _() -> str:
    from mmots.envs.config import ArenaConfig

    poly = {"type": "polygon", "vertices": [[0, 0], [20, 0], [20, 0], [0, 20]]}
    return value_error(lambda: ArenaConfig(obstacles=[poly]), "vertices")


@case("5", "self-intersecting pentagram", "ValueError: self-intersecting", fast=True)
def _() -> str:
    from mmots.envs.config import ArenaConfig

    star = [[30 * math.cos(math.pi / 2 + k * 4 * math.pi / 5), 30 * math.sin(math.pi / 2 + k * 4 * math.pi / 5)]
            for k in range(5)]  # fmt: skip
    return value_error(
        lambda: ArenaConfig(obstacles=[{"type": "polygon", "vertices": star}]), "self-intersecting"
    )


# ---- 6. smaller
@case("6", "ArenaConfig: capture_distance 0.9, substeps 1e7, safe_distance 300, n_random_obstacles 1e4",
      "ValueError naming each field", fast=True)  # fmt: skip
def _() -> str:
    from mmots.envs.config import ArenaConfig

    bad = {"capture_distance": 0.9, "substeps": 10**7, "safe_distance": 300.0, "n_random_obstacles": 10000}
    for field, value in bad.items():
        value_error(lambda f=field, v=value: ArenaConfig(**{f: v}), f"{field}: ")
    return f"4/4 refused: {', '.join(bad)}"


@case("6", "actions as strings / complex numbers", "ValueError naming the agent", fast=True)
def _() -> str:
    from mmots.envs import pursuit_evasion_v0

    env = pursuit_evasion_v0.parallel_env(n_pursuers=1, mode="game", max_steps=5)
    env.reset(seed=0)
    a = value_error(lambda: env.step({"pursuer_0": ["0.5", "0.1"]}), "pursuer_0")
    env.reset(seed=0)
    value_error(lambda: env.step({"pursuer_0": np.array([0.5 + 1j, 0.1])}), "pursuer_0")
    return a


@case("6", "two UAVs starting at one point", "ValueError naming both", fast=True)
def _() -> str:
    from mmots.envs import pursuit_evasion_v0

    env = pursuit_evasion_v0.parallel_env(n_pursuers=2, obstacles="empty")
    start = {"pursuer_0": [0.0, 0.0, 0.0], "pursuer_1": [0.0, 0.0, 0.0], "evader_0": [100.0, 0.0, 0.0]}
    return value_error(lambda: env.reset(seed=0, options={"start": start}), "pursuer_0 and pursuer_1")


@case(
    "6",
    "collect --episodes 1e12",
    "refused in one line with the memory estimate, before any episode",
    fast=True,
)
def _() -> str:
    t0 = time.perf_counter()
    out = refused_in_one_line(
        cli("collect", "--out", str(TMP.path("6-collect-huge")), "--episodes", str(10**12),
            "--tiers", "expert=scripted", "--no-progress"),
        "episodes: 1000000000000", "GiB",
    )  # fmt: skip
    check(time.perf_counter() - t0 < 30, "took longer than 30 s")
    return out


@case("6", "evaluate --episodes 1e12", "refused in one line with the estimate; --out untouched", fast=True)
def _() -> str:
    out = TMP.path("6-eval-huge")
    r = cli("evaluate", "--policy", "scripted", "--episodes", str(10**12), "--out", str(out))
    msg = refused_in_one_line(r, "episodes: 1000000000000", "GiB")
    check(not out.exists(), "--out was created")
    return msg


@case(
    "6",
    "--out naming a file: evaluate / reproduce / train-sac",
    "refused before any work; file kept",
    fast=True,
)
def _() -> str:
    f = user_file(TMP.path("6-file"))
    for argv in (["evaluate", "--policy", "scripted", *GRID], ["reproduce", "--profile", "smoke", "--quiet"],
                 ["train-sac", "--episodes", "1", "--no-progress-bar"]):  # fmt: skip
        refused_in_one_line(cli(*argv, "--out", str(f)), "is an existing file")
    check(f.read_text() == USER_TEXT, "file changed")
    return "3/3 exit 2: ...is an existing file, not a directory"


@case("6", "evaluate --out keeps per-cell checkpoints", "one cells/cell_*.json per finished cell", fast=True)
def _() -> str:
    out = TMP.path("6-cells")
    r = cli("evaluate", "--policy", "scripted", *GRID4, "--quiet", "--out", str(out))
    check(r.rc == 0, f"exit {r.rc}")
    cells = sorted(p.name for p in (out / "cells").glob("cell_*.json")) if (out / "cells").is_dir() else []
    check(len(cells) == 4, f"{len(cells)} cell files")
    return f"{len(cells)} cells: {', '.join(cells[:2])}, …"


@case(
    "6",
    "safe_distance=0: ram walls at full speed",
    "overlap <= v_max*dt/substeps (stated bound); step <= v_max*dt",
    fast=True,
)
def _() -> str:
    from mmots.envs import pursuit_evasion_v0
    from mmots.envs.lidar import BEAM_ANGLES

    worst, longest = math.inf, 0.0
    env = pursuit_evasion_v0.parallel_env(
        n_pursuers=1, mode="game", safe_distance=0.0, capture_distance=1.01, evader="static", max_steps=250
    )
    for seed in range(2):
        obs, _ = env.reset(seed=seed)
        rng, last = np.random.default_rng(seed), None
        while env.agents:
            o = obs["pursuer_0"]
            toward = (BEAM_ANGLES[int(np.argmin(o[:24]))] + np.pi) % (2 * np.pi) - np.pi
            turn = np.sign(toward) if rng.uniform() < 0.7 else rng.choice([-1.0, 1.0])
            obs, _, _, _, infos = env.step({"pursuer_0": np.array([1.0, turn], np.float32)})
            info = infos["pursuer_0"]
            worst = min(worst, float(info["clearance"]))
            pos = np.asarray(info["position"], dtype=float)
            longest = max(longest, float(np.linalg.norm(pos - last))) if last is not None else 0.0
            last = pos
    cfg = env.config
    overlap, bound = cfg.uav_radius - worst, cfg.max_speed * cfg.dt / cfg.substeps
    check(overlap <= bound + 1e-9, f"overlap {overlap:.3f} m > bound {bound:.3f} m")
    check(longest <= cfg.max_speed * cfg.dt + 1e-9, f"step {longest:.3f} m > {cfg.max_speed * cfg.dt} m")
    return f"max overlap {overlap:.3f} m (bound {bound:.3f}), longest step {longest:.3f} m (<= {cfg.max_speed * cfg.dt})"


@case("6", "collect --batch-episodes 1 vs 3, deterministic SAC expert",
      "the same table for any batch size, or batch_episodes in the recorded recipe")  # fmt: skip
def _() -> str:
    from mmots.data import read_manifest

    hashes, recorded = [], []
    for b in (1, 3):
        out = TMP.path(f"6-batch-{b}")
        r = cli("collect", "--out", str(out), "--policies", str(TMP.sac_run), "--episodes", "3",
                "--arena", "max_steps=15", "--batch-episodes", str(b), "--no-progress")  # fmt: skip
        check(r.rc == 0, f"exit {r.rc}: {r.err[-120:]}")
        m = read_manifest(out)
        hashes.append(m["content_sha256"])
        recorded.append(m.get("config", {}).get("batch_episodes"))
    if hashes[0] == hashes[1]:
        return "same content SHA-256 for batches of 1 and 3"
    check(recorded == [1, 3], f"tables differ and the manifest records {recorded}")
    return "tables differ; the manifests record batch_episodes 1 / 3 (documented: part of the recipe)"


@case(
    "6",
    ".tmp-* leftovers of a killed writer",
    "removed by the next writer; live writers' and user's kept",
    fast=True,
)
def _() -> str:
    from mmots._fs import remove_dead_temporaries

    d = TMP.path("6-leftovers")
    d.mkdir()
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    dead = d / f".ep000003.tmp-{p.pid}-0123abcd"
    dead.mkdir()
    live = d / f".ep000004.tmp-{os.getpid()}-0123abcd"
    live.mkdir()
    user = user_file(d, ".ep000003.tmp-notes")
    removed = remove_dead_temporaries(d)
    check(removed == [dead] and live.exists() and user.exists(), f"removed {[x.name for x in removed]}")
    return "the dead writer's removed; a live one's and the user's kept"


@case("6", "TensorBoard after a resume that redoes an episode", "each step logged once")
def _() -> str:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from mmots.marl import train_sac

    out = TMP.path("6-tb")
    cfg = TMP.sac_config(episodes=3, log_interval=1)
    train_sac(cfg, out)
    shutil.rmtree(
        out / "checkpoints" / "ep000003"
    )  # killed after episode 3 was logged, before its checkpoint
    (out / "manifest.json").unlink()
    train_sac(cfg, out, resume=True)
    dupes = 0
    for name in ("team", "pursuer_0"):
        acc = EventAccumulator(str(out / "tensorboard" / name))
        acc.Reload()
        for tag in acc.Tags()["scalars"]:
            steps = [e.step for e in acc.Scalars(tag)]
            dupes += len(steps) - len(set(steps))
    check(dupes == 0, f"{dupes} duplicate points")
    return "0 duplicate points (team, pursuer_0)"


# ---- lost: user data that a careless command used to delete (replayed from the review of the writers)
@case(
    "lost",
    "train-sac --out P --overwrite, P another tool's run (config.json, checkpoints/)",
    "refused in one line naming P; nothing deleted",
    fast=True,
)
def _() -> str:
    from mmots.util import tree_sha256

    p = TMP.path("lost-other-tool")
    user_file(p, "config.json")
    user_file(p / "checkpoints", "ep1.bin")
    before = tree_sha256(p)
    r = cli("train-sac", "--out", str(p), "--overwrite", "--episodes", "1", "--no-progress-bar")
    out = refused_in_one_line(r, str(p), "not an mmots output directory")
    check(tree_sha256(p) == before, "the other tool's files changed")
    return out


@case(
    "lost",
    "reproduce --out U, U holding stages/ and the user's report.html, run.json",
    "refused in one line; report.html and run.json kept",
    fast=True,
)
def _() -> str:
    from mmots.util import tree_sha256

    u = TMP.path("lost-reproduce")
    (u / "stages").mkdir(parents=True)
    user_file(u, "report.html")
    user_file(u, "run.json")
    before = tree_sha256(u)
    outs = [
        cli("reproduce", "--profile", "smoke", "--out", str(u), "--quiet", *fl)
        for fl in ([], ["--overwrite"])
    ]
    for r in outs:
        refused_in_one_line(r, "not an mmots output directory")
    check(tree_sha256(u) == before, "the user's files changed")
    return f"2 x {refused_in_one_line(outs[0])[:70]}…"


@case(
    "lost",
    "train-dt --out M, an existing model holding the user's notes.txt",
    "without a flag: needs --overwrite; with it: refused naming notes.txt; kept",
)
def _() -> str:
    m = TMP.copy(TMP.model, "lost-model")
    f = user_file(m)
    argv = ["train-dt", "--dataset", str(TMP.dataset), "--out", str(m), "--max-steps", "5", *TINY_DT]
    refused_in_one_line(cli(*argv), "holds files mmots did not write (notes.txt)")
    (m / "notes.txt").unlink()
    a = refused_in_one_line(cli(*argv), "pass --overwrite")
    f = user_file(m)
    b = refused_in_one_line(cli(*argv, "--overwrite"), "notes.txt")
    check(f.read_text() == USER_TEXT, "notes.txt changed")
    return f"{a[:50]}…; {b[:50]}…"


@case(
    "lost",
    "collect --out DS --overwrite, DS a dataset holding the user's notes.txt",
    "refused in one line naming notes.txt; kept",
)
def _() -> str:
    ds = TMP.copy(TMP.dataset, "lost-dataset")
    f = user_file(ds)
    r = cli("collect", "--out", str(ds), "--overwrite", "--episodes", "1", "--tiers", "random",
            "--arena", "max_steps=10", "--no-progress")  # fmt: skip
    out = refused_in_one_line(r, "notes.txt")
    check(f.read_text() == USER_TEXT and (ds / "manifest.json").is_file(), "the dataset or notes.txt changed")
    return out


@case(
    "lost",
    "train-dt --out X beside a user's .X.work/",
    "trains; .X.work/ untouched (mmots's scratch is .X.mmots-work, marked)",
)
def _() -> str:
    x = TMP.path("lost-x")
    user = x.parent / f".{x.name}.work"
    f = user_file(user)
    r = cli("train-dt", "--dataset", str(TMP.dataset), "--out", str(x), "--max-steps", "5", *TINY_DT)
    check(r.rc == 0, f"exit {r.rc}: {r.err[-150:]}")
    check(f.read_text() == USER_TEXT, ".X.work/ was touched")
    check(not (x.parent / f".{x.name}.mmots-work").exists(), "its own scratch folder was left")
    return "exit 0; the user's .X.work/ kept, mmots's scratch removed"


# ---- mixed: two writers of one output, a cached number edited, counters out of range
def _together(commands: Sequence[Sequence[str]]) -> list[Ran]:
    procs = [
        subprocess.Popen(mmots_argv(*c), env=subprocess_env(), cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
        for c in commands
    ]  # fmt: skip
    out = []
    for p in procs:
        stdout, stderr = p.communicate(timeout=600)
        out.append(Ran(p.returncode, stdout, stderr))
    return out


def _one_of_two(runs: Sequence[Ran]) -> Ran:
    """Check exactly one of two concurrent writers succeeded and the other was refused in one line."""
    check(sorted(r.rc for r in runs) == [0, 2], f"exit statuses {[r.rc for r in runs]}")
    loser = next(r for r in runs if r.rc == 2)
    refused_in_one_line(loser)
    return loser


@case(
    "mixed",
    "two train-sac --out R (seeds 1, 2) at once into one fresh folder, 3 tries",
    "one exits 0, the other is refused in one line; episodes.csv of one seed",
)
def _() -> str:
    lines = set()
    for t in range(3):
        r = TMP.path(f"mixed-sac-{t}")
        base = ["train-sac", "--out", str(r), "--episodes", "1", "--no-progress-bar", "--arena", "max_steps=20",
                "--sac", "learning_starts=10", "batch_size=8", "buffer_size=500"]  # fmt: skip
        loser = _one_of_two(_together([[*base, "--seed", "1"], [*base, "--seed", "2"]]))
        lines.add(refused_in_one_line(loser).split(": ", 1)[-1][-60:])
        rows = (r / "episodes.csv").read_text().splitlines()
        check(len(rows) == 2, f"episodes.csv holds {len(rows) - 1} episodes")
    return f"3/3 one refused ({'; '.join(sorted(lines))[:90]})"


@case(
    "mixed",
    "two evaluate --out E (scripted, hover) at once, 3 tries",
    "one exits 0, the other is refused; cells.json and table2.csv of one policy",
)
def _() -> str:
    for t in range(3):
        e = TMP.path(f"mixed-eval-{t}")
        base = ["evaluate", *GRID4, "--quiet", "--out", str(e)]
        runs = _together([[*base, "--policy", "scripted"], [*base, "--policy", "hover"]])
        _one_of_two(runs)
        winner = "scripted" if runs[0].rc == 0 else "hover"
        cells = json.loads((e / "cells.json").read_text())
        check(winner in json.dumps(cells.get("policy")), f"cells.json names {cells.get('policy')!r}")
        check(winner in (e / "table2.md").read_text(), "table2.md is of the other policy")
    return "3/3: one refused in one line; cells.json and table2 of the winner"


@case(
    "mixed",
    "a success_rate edited in a cached stages/eval-*/cells.json, then reproduce again",
    "refused in one line naming cells.json; nothing published",
    fast=True,
)
def _() -> str:
    from mmots.pipeline import Profile, reproduce

    prof = Profile(name="hostile", seeds=(0,), policies=("scripted",), capture_distances_m=(6.0,), n_pursuers=(2,),
                   episodes=1, eval_max_steps=5, extra_evaders=(), workers=1)  # fmt: skip
    out = TMP.path("mixed-eval-stage")
    reproduce(prof, out, progress=False, log=None)
    table = (out / "table2.csv").read_text()
    cells = next((out / "stages").glob("eval-*/cells.json"))
    data = json.loads(cells.read_text())
    row = data["rows"][0]
    check("success_rate" in row, f"no success_rate in {sorted(row)}")
    row["success_rate"] = 1.0 - float(row["success_rate"]) if row["success_rate"] <= 1 else 0.0
    cells.write_text(json.dumps(data))
    msg = value_error(lambda: reproduce(prof, out, progress=False, log=None), "cells.json", "SHA-256")
    check((out / "table2.csv").read_text() == table, "table2.csv was rewritten")
    return msg


def _edited_checkpoint(name: str, edit: Callable[[Path], None]) -> Path:
    """A copy of the fixture run whose last checkpoint ``edit`` changed and whose hashes were recomputed."""
    from mmots.util import file_sha256

    d = TMP.copy(TMP.sac_run, name)
    ck = sorted((d / "checkpoints").glob("ep*"))[-1]
    edit(ck)
    man = json.loads((ck / "manifest.json").read_text())
    man["files"] = {n: file_sha256(ck / n) for n in man["files"]}
    (ck / "manifest.json").write_text(json.dumps(man))
    return d


def _resume(d: Path) -> Ran:
    return cli("train-sac", "--out", str(d), "--config", str(TMP.config_file), "--resume", "--episodes", "3")


def _edit_json(path: Path, edit: Callable[[Any], None]) -> None:
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))


def _edit_npz(path: Path, **changes: Any) -> None:
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays.update(changes)
    with open(path, "wb") as f:
        np.savez(f, **arrays)


@case(
    "mixed",
    "checkpoint counters num_episodes=1e9 / num_timesteps=-100 (hashes recomputed), then --resume",
    "refused in one line naming manager.json and the field",
)
def _() -> str:
    outs = []
    for field, value in (("num_episodes", 10**9), ("num_timesteps", -100)):
        d = _edited_checkpoint(
            f"mixed-counter-{field}",
            lambda ck, f=field, v=value: _edit_json(
                ck / "manager.json", lambda s: s["manager"].__setitem__(f, v)
            ),
        )
        outs.append(refused_in_one_line(_resume(d), "manager.json", field))
    return "; ".join(o[:60] + "…" for o in outs)


# ---- one line: what used to be a traceback
@case(
    "one line",
    "checkpoint rng.json key 2**40 / replay pos 1e9 / pos -5 / a buffer field as text (hashes recomputed)",
    "each refused in one line naming the file and the field",
)
def _() -> str:
    def rng_key(ck: Path) -> None:
        _edit_json(ck / "rng.json", lambda s: s["numpy"][1].__setitem__(3, 2**40))

    edits = {
        "rng.json": (rng_key, "numpy[3]"),
        "pos=1e9": (lambda ck: _edit_npz(ck / "pursuer_0.replay.npz", pos=np.int64(10**9)), "pos"),
        "pos=-5": (lambda ck: _edit_npz(ck / "pursuer_0.replay.npz", pos=np.int64(-5)), "pos"),
        "text": (lambda ck: _edit_npz(ck / "pursuer_0.replay.npz", rewards=np.array(["x"] * 3)), "rewards"),
    }
    seen = []
    for name, (edit, field) in edits.items():
        d = _edited_checkpoint(f"line-{name}", edit)
        file = "rng.json" if name == "rng.json" else "pursuer_0.replay.npz"
        r = _resume(d)
        check(r.rc == 2, f"{name}: exit {r.rc}: {(r.err_lines or [''])[-1][:120]}")
        refused_in_one_line(r, file, field)
        seen.append(name)
    return f"{len(seen)}/4 refused in one line naming file and field"


@case(
    "one line",
    "an obstacle polygon of 100,000 (and 8,000) vertices",
    "ValueError naming the vertex limit, in well under a second, no big allocation",
    fast=True,
)
def _() -> str:
    from mmots.envs.config import ArenaConfig
    from mmots.envs.layouts import MAX_POLYGON_VERTICES

    out = []
    for n in (100_000, 8_000):
        ring = [[100 * math.cos(2 * math.pi * k / n), 100 * math.sin(2 * math.pi * k / n)] for k in range(n)]
        t0 = time.perf_counter()
        msg = value_error(lambda r=ring: ArenaConfig(obstacles=[{"type": "polygon", "vertices": r}]),
                          str(MAX_POLYGON_VERTICES))  # fmt: skip
        secs = time.perf_counter() - t0
        check(secs < 1.0, f"{n} vertices took {secs:.1f} s")
        out.append(f"{n}: {secs * 1000:.0f} ms")
    ring = [
        [100 * math.cos(2 * math.pi * k / 1000), 100 * math.sin(2 * math.pi * k / 1000)] for k in range(1000)
    ]
    t0 = time.perf_counter()
    ArenaConfig(obstacles=[{"type": "polygon", "vertices": ring}])
    out.append(f"1000 accepted in {1000 * (time.perf_counter() - t0):.0f} ms")
    return f"{msg[:60]}…; " + ", ".join(out)


@case("one line", "train-dt / train-bc --out /dev/null/x", "refused in one line, no traceback", fast=True)
def _() -> str:
    outs = [refused_in_one_line(cli(c, "--dataset", str(TMP.root), "--out", "/dev/null/x", "--quiet"), "/dev/null")
            for c in ("train-dt", "train-bc")]  # fmt: skip
    return outs[0]


def _interrupt(argv: Sequence[str], when: Callable[[], bool], timeout_s: float = 300.0) -> Ran:
    """Start ``mmots ARGV`` in its own process group and press Ctrl-C (SIGINT to the whole group, as a
    terminal does) as soon as ``when()`` holds; its exit status and output."""
    proc = subprocess.Popen(mmots_argv(*argv), env=subprocess_env(), cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)  # fmt: skip
    deadline = time.monotonic() + timeout_s
    while not when() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
    try:
        stdout, stderr = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired:  # the signal was swallowed: the run went on
        os.killpg(proc.pid, signal.SIGKILL)
        stdout, stderr = proc.communicate()
        raise NotOk("Ctrl-C was swallowed: still running 120 s later") from None
    return Ran(proc.returncode, stdout, stderr)


@case(
    "one line",
    "Ctrl-C during reproduce (2 workers) at 4 moments, then the same command again",
    "one line 'interrupted; run the same command again to resume', exit 130; the rerun finishes",
)
def _() -> str:
    out = TMP.path("line-ctrl-c")
    stages = out / "stages"
    argv = ["reproduce", "--profile", "smoke", "--policies", "scripted", "--seeds", "0", "1", "2", "3",
            "--episodes", "3", "--eval-max-steps", "300", "--workers", "2", "--quiet", "--out", str(out)]  # fmt: skip
    t0 = [0.0]
    moments: dict[str, Callable[[], bool]] = {
        "at start-up": lambda: time.monotonic() - t0[0] > 0.5,
        "as the first stage starts": lambda: any(stages.glob("*.partial")),
        "mid-stage": lambda: (
            any(stages.glob("*.partial/cells/cell_*.json")) or any(stages.glob("*/stage.json"))
        ),
        "after a stage finished": lambda: any(stages.glob("*/stage.json")),
    }
    seen = []
    for name, when in moments.items():
        t0[0] = time.monotonic()
        r = _interrupt(argv, when)
        if r.rc == 0:
            seen.append(f"{name}: finished first")
            continue
        lines = [ln for ln in r.err_lines if "warning" not in ln.lower()]
        check(r.rc == 130, f"{name}: exit {r.rc}: {r.err[-200:]!r}")
        check(len(lines) == 1 and "interrupted; run the same command again to resume" in lines[0],
              f"{name}: {len(lines)} lines: {r.err[-300:]!r}")  # fmt: skip
        seen.append(f"{name}: 130")
    done = len(list(stages.glob("*/stage.json")))
    r = cli(*argv)
    check(r.rc == 0, f"rerun exit {r.rc}: {r.err[-150:]}")
    return f"{', '.join(seen)}; {done} stages kept; rerun exit 0"


@case(
    "one line",
    "a pickled object as policy.pth: the refusal's text",
    "one line, without torch's advice to re-run with weights_only=False (with --trust-pickle too)",
)
def _() -> str:
    import torch

    d = TMP.copy(TMP.sac_run, "line-pth")
    marker = d / "RAN"
    buf = io.BytesIO()
    torch.save({"x": Payload(marker)}, buf)
    rewrite_zip(d / "best" / "pursuer_0.zip", {"policy.pth": buf.getvalue()})
    rehash(d / "best")
    r = cli("evaluate", "--policy", f"sac:{d}", *GRID)
    out = refused_in_one_line(r, "pursuer_0.zip")
    check(not marker.exists(), "payload RAN")
    # with --trust-pickle SAC.load reads it, and torch's own check refuses it: still one line, no advice
    refused_in_one_line(cli("evaluate", "--policy", f"sac:{d}", "--trust-pickle", *GRID), "pursuer_0.zip")
    check(not marker.exists(), "payload RAN with --trust-pickle")
    return f"{out}; with --trust-pickle too"


# ---- ray: the backend on the release its extra installs
@case(
    "ray",
    "reproduce --backend ray on the newest release the ray extra admits (2 stages, logging with print)",
    "exit 0; every stage ran as a Ray task (skipped: ray not installed)",
)
def _() -> str:
    try:
        import ray
    except ImportError:
        return "skipped: the ray extra is not installed"
    out = TMP.path("ray-smoke")
    r = cli("reproduce", "--profile", "smoke", "--policies", "scripted", "--seeds", "0", "1", "--episodes", "1",
            "--eval-max-steps", "5", "--backend", "ray", "--quiet", "--out", str(out))  # fmt: skip
    check(r.rc == 0, f"exit {r.rc}: {(r.err_lines or [''])[-1][:150]}")
    nodes = {s["node"] for s in json.loads((out / "run.json").read_text())["stages"]}
    check(all(n.startswith("ray:") for n in nodes), f"nodes {nodes}")
    return f"exit 0 on ray {ray.__version__}; stages on {len(nodes)} Ray node(s)"


# ---- kill -9 resumes
def _actor_state(z: Path) -> dict[str, Any]:
    from mmots.marl._sb3 import load_actor

    return load_actor(z).state_dict()


@case(
    "kill",
    "kill -9 stage 1 (train-sac) mid-run, then --resume",
    "resumes to the weights of an uninterrupted run",
)
def _() -> str:
    import torch

    from mmots.marl import train_sac

    cfg = TMP.sac_config(episodes=30, seed=7)
    cfg_file = TMP.path("k1.json")
    cfg_file.write_text(json.dumps(cfg.to_dict()))
    straight = TMP.path("k1-straight")
    train_sac(cfg, straight)
    out = TMP.path("k1-killed")
    how = killed(
        mmots_argv("train-sac", "--out", str(out), "--config", str(cfg_file)),
        lambda: (out / "checkpoints" / "ep000003" / "manifest.json").is_file(),
    )
    r = cli("train-sac", "--out", str(out), "--config", str(cfg_file), "--resume")
    check(r.rc == 0, f"resume exit {r.rc}: {r.err[-150:]}")
    m = json.loads((out / "manifest.json").read_text())
    for a in ("pursuer_0", "pursuer_1"):
        s, k = _actor_state(straight / "final" / f"{a}.zip"), _actor_state(out / "final" / f"{a}.zip")
        check(all(torch.equal(s[n], k[n]) for n in s), f"{a}: final weights differ")
    return f"{how} at {m['resumed_from']}; resumed: final weights equal"


@case(
    "kill",
    "kill -9 stage 2 (train-dt) mid-run, then rerun",
    "resumes from its checkpoint; same model.safetensors",
)
def _() -> str:
    argv = ["--dataset", str(TMP.dataset), "--max-steps", "60", "--save-steps", "10", *TINY_DT]
    straight = TMP.path("k2-straight")
    check(cli("train-dt", "--out", str(straight), *argv).rc == 0, "straight run failed")
    out = TMP.path("k2-killed")
    work = out.parent / f".{out.name}.mmots-work" / "trainer"
    how = killed(
        mmots_argv("train-dt", "--out", str(out), *argv),
        lambda: any(work.glob("checkpoint-*/trainer_state.json")) and any(work.glob("checkpoint-2*")),
    )
    r = cli("train-dt", "--out", str(out), *argv)
    check(r.rc == 0, f"rerun exit {r.rc}: {r.err[-150:]}")
    m = json.loads((out / "manifest.json").read_text())
    same = (out / "model.safetensors").read_bytes() == (straight / "model.safetensors").read_bytes()
    check(same and m["resumed_from_step"], f"resumed_from_step={m['resumed_from_step']}, same weights={same}")
    return f"{how}; resumed from step {m['resumed_from_step']}: same weights"


REPRO = """
import sys
from mmots.pipeline import get_profile, reproduce
p = get_profile("smoke").replace(policies=("dt", "sac", "scripted"), capture_distances_m=(8.0,), n_pursuers=(2,),
                                 extra_evaders=(), extra_policies=())
reproduce(p, sys.argv[1], progress=False, log=None)
"""


@case("kill", "kill -9 reproduce during stage 2, then rerun", "finished stages reused; same table2.csv")
def _() -> str:
    from mmots.pipeline import get_profile, reproduce

    profile = get_profile("smoke").replace(
        policies=("dt", "sac", "scripted"), capture_distances_m=(8.0,), n_pursuers=(2,), extra_evaders=(),
        extra_policies=(),
    )  # fmt: skip
    straight = TMP.path("k3-straight")
    reproduce(profile, straight, progress=False, log=None)
    out = TMP.path("k3-killed")
    how = killed([sys.executable, "-c", REPRO, str(out)], lambda: any((out / "stages").glob("dt-*")))
    again = reproduce(profile, out, progress=False, log=None)
    cached = sum(r.cached for r in again.stages)
    same = (out / "table2.csv").read_bytes() == (straight / "table2.csv").read_bytes()
    check(same and cached >= 1, f"same table2.csv={same}, {cached} stages reused")
    return f"{how}; rerun reused {cached}/{len(again.stages)} stages, same table2.csv"


@case(
    "kill",
    "kill -9 collect --overwrite over an old dataset",
    "old dataset intact until replaced; rerun = straight run",
)
def _() -> str:
    from mmots.data import load_dataset, read_manifest
    from mmots.data.hashing import content_sha256

    ds = TMP.copy(TMP.dataset, "k4-ds")
    old = read_manifest(ds)["content_sha256"]
    argv = ["--episodes", "40", "--tiers", "expert=scripted", "--arena", "max_steps=60", "--seed", "9",
            "--batch-episodes", "2", "--no-progress"]  # fmt: skip
    how = killed(
        mmots_argv("collect", "--out", str(ds), "--overwrite", *argv),
        lambda: any(ds.parent.glob(f".{ds.name}.tmp-*")),
    )
    check(content_sha256(load_dataset(ds)) == old, "the old dataset was damaged")
    r = cli("collect", "--out", str(ds), "--overwrite", *argv)
    check(r.rc == 0, f"rerun exit {r.rc}: {r.err[-150:]}")
    straight = TMP.path("k4-straight")
    check(cli("collect", "--out", str(straight), *argv).rc == 0, "straight collect failed")
    same = read_manifest(ds)["content_sha256"] == read_manifest(straight)["content_sha256"]
    left = list(ds.parent.glob(f".{ds.name}.tmp-*"))
    check(same and not left, f"same hash={same}, leftovers={len(left)}")
    return f"{how} mid-write; old table intact; rerun = straight run, no leftovers"


@case(
    "kill", "kill -9 evaluate --out after its first cell, then rerun", "rerun runs the rest; same cells.csv"
)
def _() -> str:
    def rows(d: Path) -> list[dict[str, str]]:
        with open(d / "cells.csv") as f:
            return [{k: v for k, v in row.items() if k != "seconds"} for row in csv.DictReader(f)]

    argv = ["evaluate", "--policy", "scripted", *GRID4[:-1], "120", "--quiet"]
    straight = TMP.path("k5-straight")
    check(cli(*argv, "--out", str(straight)).rc == 0, "straight run failed")
    out = TMP.path("k5-killed")
    how = killed(mmots_argv(*argv, "--out", str(out)), lambda: any((out / "cells").glob("cell_*.json")))
    done = len(list((out / "cells").glob("cell_*.json")))
    r = cli(*argv, "--out", str(out))
    check(r.rc == 0, f"rerun exit {r.rc}: {r.err[-150:]}")
    check(rows(out) == rows(straight), "cells.csv differs")
    return f"{how} with {done}/4 cells saved; rerun: same cells.csv"


# ------------------------------------------------------------------------------------------------ main
@contextlib.contextmanager
def temporary_root(keep: str | None) -> Iterator[Path]:
    if keep:
        root = Path(keep)
        root.mkdir(parents=True, exist_ok=False)
        TMP.root = root
        yield root
        return
    with tempfile.TemporaryDirectory(prefix="mmots-hostile-") as d:
        TMP.root = Path(d)
        yield Path(d)


def run_case(c: Case) -> tuple[str, bool, float]:
    t0 = time.perf_counter()
    try:
        observed, ok = c.run(), True
    except NotOk as e:
        observed, ok = str(e), False
    except Exception as e:  # a crash is an observation too: the table says where
        tb = traceback.extract_tb(e.__traceback__)[-1]
        observed, ok = f"{type(e).__name__}: {e} ({Path(tb.filename).name}:{tb.lineno})", False
    return short(observed, 120), ok, time.perf_counter() - t0


def select(only: Sequence[str], fast: bool) -> list[Case]:
    return [c for c in CASES if (not fast or c.fast) and (not only or any(s in c.name for s in only))]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", nargs="*", default=(), help="run the cases whose name holds a substring")
    parser.add_argument("--fast", action="store_true", help="only the cases with no training and no kill")
    parser.add_argument("--keep", help="work in this (new) directory and keep it")
    args = parser.parse_args(argv)
    from mmots.util import set_torch_threads

    set_torch_threads(1)
    os.environ.pop("MMOTS_TRUST_PICKLE", None)
    cases = select(args.only, args.fast)
    rows = []
    t0 = time.perf_counter()
    with temporary_root(args.keep):
        for c in cases:
            observed, ok, secs = run_case(c)
            rows.append((c, observed, ok, secs))
            print(
                f"[{'ok' if ok else 'NOT OK'}] {c.section} {c.name} ({secs:.1f} s)",
                file=sys.stderr,
                flush=True,
            )
    print("| § | case | expected | observed | ok | s |\n|---|---|---|---|---|---|")
    for c, observed, ok, secs in rows:
        cell = observed.replace("|", "\\|")
        print(
            f"| {c.section} | {c.name} | {c.expected} | {cell} | {'ok' if ok else '**NOT OK**'} | {secs:.1f} |"
        )
    n_ok = sum(ok for _, _, ok, _ in rows)
    print(f"\n{n_ok}/{len(rows)} cases ok, {len(rows) - n_ok} not ok; {time.perf_counter() - t0:.0f} s wall")
    return 0 if n_ok == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
