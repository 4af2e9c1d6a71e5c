"""Hostile files and careless commands: every case, tried again, in one table.

    python benchmarks/hostile.py [--fast] [--only SUBSTRING ...] [--keep DIR]

The cases are the tests of ``tests/test_hostile_*.py`` (planted pickle payloads, edited and truncated files,
careless ``--out`` and ``--overwrite``, two writers at once, edited cached numbers, sizes that cannot fit,
Ctrl-C and ``kill -9`` at any moment, the Ray backend) and of the two spec files the reviews' other cases live
in, ``tests/test_no_overwrite.py`` (what a command may write over) and ``tests/test_env_validation.py``
(settings, obstacles and actions refused at the boundary). Each case lives there once, as a test; this script
runs them through pytest, the ``slow`` ones included (``pytest`` leaves those out by default; CI runs them
with ``-m slow``), and prints one table: section (the test file), case (the test, as its name states what must
hold), expected (the first sentence of the test's docstring, else of its file's: the section's rule),
observed (``passed``, the skip reason, or the failure's first error line), ok, seconds. pytest's progress
goes to stderr, the table to stdout. It exits 1 when any case failed.

``--fast`` leaves the ``slow`` cases out (what ``pytest`` runs by default); ``--only`` keeps the cases whose
test name holds one of the substrings; ``--keep DIR`` keeps every case's temporary directory under ``DIR``
(pytest's ``--basetemp``). Run it from anywhere: it finds the tests beside itself.
"""

from __future__ import annotations

import argparse
import contextlib
import re
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
TESTS = ROOT / "tests"
#: spec files that hold hostile cases beside ``test_hostile_*.py`` (the driver's own test is left out)
OTHER_FILES = ("test_no_overwrite.py", "test_env_validation.py")
DRIVER_TEST = "test_hostile_script.py"


def case_files() -> list[Path]:
    """The test files whose tests are the cases, in table order."""
    hostile = [p for p in sorted(TESTS.glob("test_hostile_*.py")) if p.name != DRIVER_TEST]
    return [*hostile, *(TESTS / name for name in OTHER_FILES)]


def section(path: str) -> str:
    """``tests/test_hostile_pickle.py`` -> ``pickle``; ``tests/test_no_overwrite.py`` -> ``no overwrite``."""
    stem = Path(path).stem.removeprefix("test_").removeprefix("hostile_")
    return stem.replace("_", " ")


def case_name(nodeid: str) -> str:
    """A test's node id as the table names it: the test's name in words, its parameters in brackets."""
    name = nodeid.rpartition("::")[2]
    base, _, params = name.partition("[")
    words = base.removeprefix("test_").replace("_", " ")
    return f"{words} [{params}" if params else words


def first_sentence(doc: str | None) -> str:
    """The first sentence of a docstring, on one line (``""`` for none)."""
    text = " ".join((doc or "").split())
    return re.split(r"(?<=[.;])\s", text, maxsplit=1)[0]


def short(text: str, n: int = 160) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= n else text[: n - 1] + "…"


@dataclass
class Row:
    section: str
    case: str
    expected: str
    observed: str = "not run"
    ok: bool = False
    seconds: float = 0.0


class Collector:
    """A pytest plugin that keeps one :class:`Row` per collected test, filled in as the test runs."""

    def __init__(self) -> None:
        self.rows: dict[str, Row] = {}

    def pytest_collection_finish(self, session: Any) -> None:
        for item in session.items:  # after deselection by -m and -k
            fn, module = getattr(item, "function", None), getattr(item, "module", None)
            expected = first_sentence(getattr(fn, "__doc__", None)) or first_sentence(
                getattr(module, "__doc__", None)
            )
            self.rows[item.nodeid] = Row(section(str(item.path)), case_name(item.nodeid), expected)

    def pytest_runtest_logreport(self, report: Any) -> None:
        row = self.rows.get(report.nodeid)
        if row is None:
            return
        row.seconds += report.duration
        if report.skipped:
            reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
            row.observed, row.ok = f"skipped: {short(reason.removeprefix('Skipped: '), 120)}", True
        elif report.failed:
            lines = [ln for ln in str(report.longrepr).splitlines() if ln.strip()]
            errors = [ln for ln in lines if ln.lstrip().startswith("E ")]
            what = errors[0] if errors else (lines or ["failed"])[-1]
            row.observed, row.ok = (
                f"{report.when} failed: {short(what.lstrip().removeprefix('E').strip(), 140)}",
                False,
            )
        elif report.when == "call":
            row.observed, row.ok = "passed", True


def table(rows: Sequence[Row]) -> str:
    out = ["| § | case | expected | observed | ok | s |", "|---|---|---|---|---|---|"]
    for r in rows:
        cells = [r.section, r.case, r.expected, r.observed]
        cells = [c.replace("|", "\\|") for c in cells]
        out.append(f"| {' | '.join(cells)} | {'ok' if r.ok else '**NOT OK**'} | {r.seconds:.1f} |")
    return "\n".join(out)


def pytest_args(fast: bool, only: Sequence[str], keep: str | None) -> list[str]:
    args = [*map(str, case_files()), "-q", "-p", "no:cacheprovider", "--rootdir", str(ROOT)]
    args += ["-m", "not slow" if fast else ""]  # the last -m wins over the configuration's 'not slow'
    if only:
        args += ["-k", " or ".join(only)]
    if keep:
        args += ["--basetemp", keep]
    return args


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--fast", action="store_true", help="leave out the slow cases (training, kills)")
    parser.add_argument("--only", nargs="*", default=(), help="the cases whose test name holds a substring")
    parser.add_argument("--keep", help="keep the cases' temporary directories under this (new) directory")
    args = parser.parse_args(argv)
    if args.keep and Path(args.keep).exists():
        parser.error(f"--keep: {args.keep} exists; give a new directory")
    import pytest

    collector = Collector()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(sys.stderr):  # pytest's progress on stderr, the table alone on stdout
        exit_code = pytest.main(pytest_args(args.fast, args.only, args.keep), plugins=[collector])
    rows = list(collector.rows.values())
    print(table(rows))
    n_ok = sum(r.ok for r in rows)
    print(f"\n{n_ok}/{len(rows)} cases ok, {len(rows) - n_ok} not ok; {time.perf_counter() - t0:.0f} s wall")
    if exit_code not in (0, 5) and n_ok == len(rows):  # pytest itself failed (a collection error, ...)
        print(f"pytest exited {int(exit_code)}", file=sys.stderr)
        return 1
    return 0 if rows and n_ok == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
