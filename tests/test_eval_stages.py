"""Specifications of the cached, resumable pipeline stages (mmots.pipeline.cache)."""

import json

import pytest

from mmots.pipeline.cache import load_stage, run_stage


class Counter:
    """A stage function that records its calls and can be told to fail (an interruption)."""

    def __init__(self, fail=False):
        self.calls = 0
        self.fail = fail

    def __call__(self, config, work):
        self.calls += 1
        (work / "artefact.txt").write_text(json.dumps(dict(config)))
        if self.fail:
            raise KeyboardInterrupt("interrupted")
        return work


def test_finished_stage_is_reused_not_recomputed(tmp_path):
    fn = Counter()
    first = run_stage(tmp_path, "sac", {"steps": 10}, fn)
    second = run_stage(tmp_path, "sac", {"steps": 10}, fn)
    assert fn.calls == 1
    assert (first.cached, second.cached) == (False, True)
    assert second.artefact == first.artefact
    assert (second.artefact / "artefact.txt").read_text() == '{"steps": 10}'


def test_changed_config_runs_the_stage_again_in_its_own_directory(tmp_path):
    fn = Counter()
    a = run_stage(tmp_path, "sac", {"steps": 10}, fn)
    b = run_stage(tmp_path, "sac", {"steps": 20}, fn)
    assert fn.calls == 2
    assert a.root != b.root and a.root.exists() and b.root.exists()


def test_interrupted_stage_leaves_no_finished_artefact_and_reruns_on_resume(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        run_stage(tmp_path, "dt", {"lr": 1}, Counter(fail=True))
    assert load_stage(tmp_path, "dt", {"lr": 1}) is None
    partial = [p for p in tmp_path.iterdir() if p.name.endswith(".partial")]
    assert len(partial) == 1  # kept, so a stage that can resume finds its checkpoints
    fn = Counter()
    done = run_stage(tmp_path, "dt", {"lr": 1}, fn)
    assert fn.calls == 1 and not done.cached
    assert not partial[0].exists()


def test_stage_returning_a_directory_outside_its_own_is_rejected(tmp_path):
    with pytest.raises(ValueError, match="not inside"):
        run_stage(tmp_path / "a", "x", {}, lambda config, work: tmp_path)
