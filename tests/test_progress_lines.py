"""Progress of stages that run side by side: each stage's progress comes as a bounded number of plain lines
labelled with the stage, never as interleaved bars; ``progress=False`` (``--quiet``) shows none."""

from __future__ import annotations

import io
import sys
from pathlib import Path

from mmots._util import progress_bar
from mmots.pipeline.scheduler import Job, run_job


def _stage(config, work: Path) -> Path:
    bar = progress_bar(400, "train-x", unit="step", enabled=bool(config.get("progress")))
    for _ in range(400):
        bar.update(1)
    bar.close()
    (work / "out.txt").write_text("done")
    return work / "out.txt"


def _run(tmp_path, monkeypatch, extras):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    run_job(tmp_path / "cache", Job("x", {"seed": 0}, {}, "x seed 0"), _stage, extras, None)
    return err.getvalue().splitlines()


def test_side_by_side_stages_show_labelled_plain_lines_bounded_per_stage(tmp_path, monkeypatch):
    # a pool of workers: the backend turns the bars off ("progress": False), the lines stay on
    lines = _run(tmp_path, monkeypatch, {"progress": False, "progress_lines": True})
    assert 1 <= len(lines) <= 20
    assert all(line.startswith("x seed 0 | train-x: ") for line in lines)
    assert lines[-1].startswith("x seed 0 | train-x: 400/400 steps")


def test_quiet_shows_no_progress(tmp_path, monkeypatch):
    assert _run(tmp_path, monkeypatch, {"progress": False, "progress_lines": False}) == []


def test_one_stage_at_a_time_keeps_its_own_unlabelled_progress(tmp_path, monkeypatch):
    lines = _run(tmp_path, monkeypatch, {"progress": True, "progress_lines": True})
    assert lines and all(line.startswith("train-x: ") for line in lines)
