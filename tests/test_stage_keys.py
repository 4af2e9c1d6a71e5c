"""The cache keys of the pipeline stages are hashes of their configurations: they must not drift.

A stage's folder is ``<name>-<key>``; the committed full-profile run (``results/full_run/``) was made with
these keys, so a change in the JSON encoding or the hashing of configurations would silently orphan every
cached stage (and every committed artefact) of an existing run.
"""

from pathlib import Path

import pytest

from mmots.eval import pipeline

COMMITTED = Path(__file__).parents[1] / "results" / "full_run"


def _stub(config, work):
    return work


def test_the_full_profile_has_the_stage_keys_of_the_committed_run(tmp_path, monkeypatch):
    if not COMMITTED.is_dir():
        pytest.skip("results/full_run is not in this checkout")
    committed = {p.name for p in COMMITTED.iterdir() if p.is_dir()}

    class _NoGrid:
        @staticmethod
        def load(path):
            return _NoGrid()

        def rows(self):
            return []

    # the stages and the report are stubbed: only the keys (the folder names) are computed
    monkeypatch.setattr(pipeline, "GridResult", _NoGrid)
    monkeypatch.setattr(pipeline, "write_report", lambda *args, **kwargs: {})
    prof = pipeline.get_profile("full").replace(workers=1)  # workers are not part of any key
    stages = dict.fromkeys(("sac", "data", "dt", "bc", "eval"), _stub)
    result = pipeline.reproduce(prof, tmp_path, stages=stages, progress=False, log=None)
    assert {run.root.name for run in result.stages} == committed
    assert "sac-428e9a9299b9" in committed
