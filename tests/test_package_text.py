"""The package's own text describes the API, not its history: no docstring, comment or ``help=`` string in
``mmots/`` names an issue, a commit, a timing or the machine it was measured on (that goes to CHANGELOG.md,
the commit log and ``results/``); CHANGELOG.md keeps the Keep-a-Changelog form."""

from __future__ import annotations

import ast
import io
import re
import tokenize
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "mmots"

#: what a sentence of history or of one machine's measurement looks like
FORBIDDEN = {
    "an issue or pull request number": re.compile(
        r"\b(?:[Ii]ssues?|PR|pull request) ?#?\d+|(?<![\w&/])#\d+\b"
    ),
    "a commit hash": re.compile(r"(?<![\w-])(?=[0-9a-f]*[a-f])(?=[0-9a-f]*[0-9])[0-9a-f]{7,40}(?![\w-])"),
    "a machine fact": re.compile(
        r"\b\d+-core\b|\bAVX|\bEPYC\b|\bproject machine\b|\b(?:idle|busy|loaded|shared) (?:\d+ )?(?:machine|CPU|cores?)\b"
    ),
    "a timing": re.compile(
        r"\b\d+(?:\.\d+)? ?(?:ms|µs)\b(?! units)|\b(?:seconds|minutes|hours) on\b"
        r"|\b\d+(?:[.,]\d+)? ?(?:s|min|h) (?:on|of wall|wall)\b|\b\d+(?:\.\d+)? ?x (?:faster|slower)\b"
    ),
}


def _texts(path: Path) -> list[tuple[int, str]]:
    """``(line, text)`` of every docstring (module, class, function, attribute), comment and ``help=``
    string of one source file."""
    source = path.read_text(encoding="utf-8")
    found: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(source)):
        if (
            isinstance(node, ast.Expr)
            and isinstance(node.value, ast.Constant)
            and isinstance(node.value.value, str)
        ):
            found.append((node.lineno, node.value.value))
        elif isinstance(node, ast.keyword) and node.arg in ("help", "description", "epilog"):
            for sub in ast.walk(node.value):
                if isinstance(sub, ast.Constant) and isinstance(sub.value, str):
                    found.append((sub.lineno, sub.value))
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            found.append((tok.start[0], tok.string))
    return found


def _hits(text: str) -> list[str]:
    return [f"{what} ({m.group(0)!r})" for what, rx in FORBIDDEN.items() for m in rx.finditer(text)]


@pytest.mark.parametrize(
    "text",
    [
        "issue 18's fix",
        "see #12",
        "as main afc736e produced them",
        "on the 2-core machine",
        "an AVX2 AMD EPYC",
        "about 30 s on an idle machine",
        "~2.6 ms of checks per reset",
        "5x faster than before",
    ],
)
def test_the_patterns_catch_history_and_machine_facts(text):
    assert _hits(text), text


@pytest.mark.parametrize(
    "text",
    [
        "dt = 0.5 s per env step",
        "speed 0 .. 6 m/s",
        "GIF timing is in 10 ms units",
        "SHA-256 of every file",
        "the fig6 starts",
        "start Ray on this machine",
    ],
)
def test_the_patterns_leave_units_and_decisions_alone(text):
    assert not _hits(text), text


def test_no_docstring_comment_or_help_in_the_package_carries_history_or_machine_facts():
    bad = [
        f"{path.relative_to(ROOT)}:{line}: {hit}"
        for path in sorted(PACKAGE.rglob("*.py"))
        for line, text in _texts(path)
        for hit in _hits(text)
    ]
    assert not bad, "history belongs in CHANGELOG.md, measurements in results/:\n" + "\n".join(bad)


def test_the_changelog_keeps_the_keep_a_changelog_form():
    text = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    lines = text.splitlines()
    assert lines[0] == "# Changelog"
    assert "keepachangelog.com" in text
    versions = [ln for ln in lines if ln.startswith("## ")]
    assert versions and versions[0] == "## [Unreleased]", versions
    for v in versions[1:]:
        assert re.fullmatch(r"## \[\d+\.\d+\.\d+\] - \d{4}-\d{2}-\d{2}", v), v
    kinds = {"Added", "Changed", "Deprecated", "Removed", "Fixed", "Security"}
    sections = [ln[4:] for ln in lines if ln.startswith("### ")]
    assert sections and set(sections) <= kinds, sections
    assert not _hits_of_issue_numbers(text), "the changelog says what changed, not which ticket"


def _hits_of_issue_numbers(text: str) -> list[str]:
    return FORBIDDEN["an issue or pull request number"].findall(text)
