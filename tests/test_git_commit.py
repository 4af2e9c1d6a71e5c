"""``run.json``'s ``git_commit``: from the checkout, or, in a ``git archive`` export, from ``export-subst``."""

import shutil
import subprocess
from pathlib import Path

import pytest

from mmots.pipeline.report import _git_commit

PACKAGE = Path(__file__).resolve().parents[1] / "mmots"
SHA = "0123456789abcdef0123456789abcdef01234567"


def test_outside_a_checkout_the_commit_comes_from_the_archival_file(tmp_path):
    (tmp_path / "_git_archival.txt").write_text(f"node: {SHA}\n")
    assert _git_commit(tmp_path) == f"{SHA}-archive"
    (tmp_path / "_git_archival.txt").write_text("node: $Format:%H$\n")  # not substituted: not an export
    assert _git_commit(tmp_path) == "unknown"
    (tmp_path / "_git_archival.txt").unlink()
    assert _git_commit(tmp_path) == "unknown"


def test_git_archive_writes_the_commit_into_the_archival_file(tmp_path):
    if shutil.which("git") is None or _git_commit(PACKAGE) == "unknown":
        pytest.skip("not a git checkout")
    head = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=PACKAGE, capture_output=True, text=True, check=True
    ).stdout.strip()
    listed = subprocess.run(
        ["git", "ls-files", "--error-unmatch", "_git_archival.txt"], cwd=PACKAGE, capture_output=True
    )
    if listed.returncode != 0:
        pytest.skip("mmots/_git_archival.txt is not committed yet")
    tar = subprocess.run(
        ["git", "archive", "--format=tar", "HEAD", "mmots/_git_archival.txt"],
        cwd=PACKAGE.parent,
        capture_output=True,
        check=True,
    ).stdout
    (tmp_path / "a.tar").write_bytes(tar)
    shutil.unpack_archive(tmp_path / "a.tar", tmp_path / "x")
    assert _git_commit(tmp_path / "x" / "mmots") == f"{head}-archive"
