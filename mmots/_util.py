"""Small helpers shared by the stages: library versions for manifests, the one place torch threads are set,
and progress that suits both a terminal and a log file."""

from __future__ import annotations

import contextlib
import ctypes
import os
import platform
import sys
import time
from collections.abc import Iterator
from importlib import metadata
from typing import Any, TextIO

#: the libraries whose versions shape every artefact (written into manifests and run.json)
LIBRARIES = (
    "mmots",
    "numpy",
    "numba",
    "pymunk",
    "gymnasium",
    "pettingzoo",
    "stable-baselines3",
    "torch",
    "transformers",
    "datasets",
    "pyarrow",
    "matplotlib",
)


def library_versions() -> dict[str, str]:
    """Versions of Python and of :data:`LIBRARIES` (read from package metadata, nothing is imported)."""
    out = {"python": platform.python_version()}
    for name in LIBRARIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def set_torch_threads(n: int | None) -> int | None:
    """Set torch's intra-op threads to ``n`` (``None``: leave them); returns the number before (``None``: untouched).

    The one place mmots sets torch threads: stage 1, collection, stage 2, evaluation, the pipeline and the
    benchmarks all run one thread per process by default and parallelise over processes instead (the
    measurement is in ``results/sizing.md``; see the ``torch_threads`` field of each stage's config). ``ValueError`` unless ``n`` is ``None`` or an
    integer >= 1. torch is imported only when ``n`` is given.
    """
    if n is None:
        return None
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ValueError(f"torch_threads: expected an integer >= 1, got {n!r}")
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(n)
    return before


@contextlib.contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """:func:`set_torch_threads` inside the block, restored after it (``None``: leave them as they are)."""
    before = set_torch_threads(n)
    try:
        yield
    finally:
        if before is not None:
            set_torch_threads(before)


def one_thread_per_worker() -> None:
    """A process pool's ``initializer``: one OpenMP/MKL thread per worker (two workers with two threads each
    would thrash two cores). It takes effect because a worker imports torch only after it runs, if at all."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    # Ctrl-C is the parent's to handle (one line, then it ends the pool: terminate_pool); a worker dies with
    # its parent (Linux PR_SET_PDEATHSIG), so a grid's cell workers never outlive a stage worker ended so
    import signal

    with contextlib.suppress(ValueError, OSError):  # not the main thread (a Ray task's own thread)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    # blocked since the spawn (sigint_held): ignored now, so it may pass
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG = 1


@contextlib.contextmanager
def sigint_held() -> Iterator[None]:
    """Hold Ctrl-C back while this thread starts worker processes (wrap a pool's ``submit`` calls, which spawn
    them). The signal is blocked in this thread, so a child inherits the block through ``exec`` and a Ctrl-C
    pressed while it is still importing cannot kill it with a traceback before :func:`one_thread_per_worker`
    ignores it; and a press that another thread of this process receives meanwhile is only recorded (in the
    main thread), so that no ``KeyboardInterrupt`` breaks off a worker's start half-way (the child would read
    a closed pipe). When the block ends, a held or recorded press goes to the handler that was there before:
    ``KeyboardInterrupt`` at once, as usual."""
    import signal

    if not hasattr(signal, "pthread_sigmask"):  # Windows: no signal masks (and Ctrl-C reaches workers there)
        yield
        return
    pressed: list[int] = []
    try:
        before_handler = signal.signal(signal.SIGINT, lambda signum, frame: pressed.append(signum))
    except ValueError:  # not the main thread (a Ray task's own thread): the block alone
        before_handler = None
    before_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        if before_handler is not None:
            signal.signal(signal.SIGINT, before_handler)
        signal.pthread_sigmask(signal.SIG_SETMASK, before_mask)  # a press held here reaches that handler now
        if pressed:
            signal.raise_signal(signal.SIGINT)


def terminate_pool(executor: Any) -> None:
    """End a ``ProcessPoolExecutor`` now, on Ctrl-C or an error: its queued jobs cancelled and its worker
    processes terminated (``shutdown`` alone would wait for every running job, which ignores Ctrl-C)."""
    manager = getattr(executor, "_executor_manager_thread", None)
    for proc in list((getattr(executor, "_processes", None) or {}).values()):
        with contextlib.suppress(Exception):
            proc.terminate()
    executor.shutdown(wait=False, cancel_futures=True)
    # its manager thread ends as soon as it sees the workers gone; joined here, it cannot race the
    # interpreter's exit hook for its wake-up pipe (a "Bad file descriptor" traceback on the way out)
    if manager is not None:
        manager.join(timeout=30)


# ------------------------------------------------------------------------------------------------ pickles
#: ``MMOTS_TRUST_PICKLE=1`` in the environment: the loaders may unpickle files of a foreign origin (an SB3
#: zip mmots did not write), which runs whatever code a tampered file holds. ``--trust-pickle`` on
#: ``evaluate``, ``collect``, ``reproduce`` and ``sweep`` sets it, so that the worker processes a command
#: spawns inherit the choice.
TRUST_PICKLE_ENV = "MMOTS_TRUST_PICKLE"


def pickle_trusted(trust_pickle: bool = False) -> bool:
    """Whether a loader may unpickle: ``trust_pickle`` given, or ``$MMOTS_TRUST_PICKLE`` is ``1``."""
    return bool(trust_pickle) or os.environ.get(TRUST_PICKLE_ENV) == "1"


# ------------------------------------------------------------------------------------------------ devices
#: the torch devices a stage can be asked for: ``auto`` is CUDA when ``torch.cuda.is_available()``, else CPU
DEVICES = ("cpu", "cuda", "auto")
#: the environment variable holding the device of every stage a command runs (``mmots ... --device`` sets
#: it, so that the worker processes it spawns inherit it); a stage given no device reads it, else uses its
#: own default. It is never part of a cache key: on CPU a run gives the same bytes with it or without it.
DEVICE_ENV = "MMOTS_DEVICE"


def resolve_device(device: str | None, default: str = "cpu") -> str:
    """The torch device a stage runs on, ``"cpu"`` or ``"cuda"``.

    ``device`` is one of :data:`DEVICES`; ``None`` reads ``$MMOTS_DEVICE`` (:data:`DEVICE_ENV`), and when that
    is unset too, ``default`` (stage 1 and flight: ``cpu``; stage-2 training: ``auto``). ``cuda`` without a
    usable GPU is refused with a ``ValueError``; ``cpu`` never imports torch.
    """
    name = device if device is not None else os.environ.get(DEVICE_ENV) or default
    if name not in DEVICES:
        where = "device" if device is not None else f"${DEVICE_ENV}"
        raise ValueError(f"{where}: expected one of {', '.join(DEVICES)}, got {name!r}")
    if name == "cpu":
        return "cpu"
    import torch

    if torch.cuda.is_available():
        return "cuda"
    if name == "cuda":
        raise ValueError(
            f"device: 'cuda' asked for, but torch {torch.__version__} sees no CUDA GPU "
            "(torch.cuda.is_available() is False); use --device cpu or auto"
        )
    return "cpu"


# ------------------------------------------------------------------------------------------------ progress
class LineProgress:
    """Progress for a stream that is not a terminal (a log file, a pipe, CI): plain lines, a bounded number.

    ``update`` writes ``DESC: DONE/TOTAL UNITs[, POSTFIX], ELAPSED s (RATE UNITs/s, ETA S s)`` when the count reaches the next of
    ``max_lines`` evenly spaced steps, and always at the last; so a log holds at most ``max_lines`` lines
    however many updates there are (a tqdm bar redrawn into a file writes one per refresh). The methods are
    the part of tqdm's interface the stages use.
    """

    def __init__(
        self, total: int, desc: str, unit: str, file: TextIO, max_lines: int = 20, initial: int = 0
    ) -> None:
        self.total, self.desc, self.unit, self.file = max(int(total), 0), desc, unit, file
        self.n = self._initial = int(initial)
        self._every = max(1, -(-self.total // max(1, max_lines)))  # ceil(total / max_lines)
        self._postfix = ""
        self._t0 = time.perf_counter()

    def update(self, n: int = 1) -> None:
        before, self.n = self.n, self.n + n
        if n and (self.n // self._every > before // self._every or self.n == self.total):
            postfix = f", {self._postfix}" if self._postfix else ""
            elapsed = time.perf_counter() - self._t0
            rate = (self.n - self._initial) / elapsed if elapsed > 0 else 0.0
            eta = f", ETA {(self.total - self.n) / rate:.0f} s" if rate > 0 and self.n < self.total else ""
            line = (
                f"{self.desc}: {self.n}/{self.total} {self.unit}s{postfix}, {elapsed:.0f} s"
                f" ({rate:.3g} {self.unit}s/s{eta})\n"
            )
            self.file.write(line)
            self.file.flush()

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        self._postfix = s

    def set_postfix(self, refresh: bool = True, **values: Any) -> None:
        self._postfix = ", ".join(f"{k}={v}" for k, v in values.items())

    def close(self) -> None:
        pass


def progress_bar(
    total: int,
    desc: str,
    *,
    unit: str,
    enabled: bool = True,
    file: TextIO | None = None,
    max_lines: int = 20,
    initial: int = 0,
    leave: bool = False,
) -> Any:
    """A tqdm bar on a terminal, :class:`LineProgress` lines anywhere else, nothing when not ``enabled``.

    ``file`` is the stream (default ``sys.stderr``, where tqdm writes); ``initial`` the count already done
    (a resumed run).
    """
    from tqdm.auto import tqdm

    stream = sys.stderr if file is None else file
    if not enabled:
        return tqdm(total=total, initial=initial, disable=True)
    isatty = getattr(stream, "isatty", None)
    if callable(isatty) and isatty():
        return tqdm(
            total=total, initial=initial, desc=desc, unit=unit, file=stream, leave=leave, dynamic_ncols=True
        )
    return LineProgress(total, desc, unit, stream, max_lines, initial=initial)


# ------------------------------------------------------------------------------------------------ messages
#: advice that libraries put into their refusals and that a user must not follow for a file they do not
#: trust (torch: "Re-running `torch.load` with `weights_only` set to `False` will likely succeed")
UNSAFE_ADVICE = ("weights_only", "allow_pickle=True", "trust_remote_code=True")


def one_line(message: object) -> str:
    """An error's message as one line: its lines joined, those advising to turn a safety check off
    (:data:`UNSAFE_ADVICE`) left out."""
    lines = [ln.strip() for ln in str(message).splitlines() if ln.strip()]
    kept = [ln for ln in lines if not any(a in ln for a in UNSAFE_ADVICE)]
    return " ".join(kept) if kept else "refused"
