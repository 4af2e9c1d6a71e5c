"""``benchmarks/run_all.py``: ``mmots reproduce``, and after the quick profile's plumbing check the committed
default MAIDT on the paper's full protocol."""

from __future__ import annotations


def _calls(load_benchmark, monkeypatch, argv, rc=0):
    run_all = load_benchmark("run_all")
    calls = []

    def fake_main(args):
        calls.append(list(args))
        return rc

    monkeypatch.setattr(run_all, "main", fake_main)
    monkeypatch.chdir(run_all.ROOT)
    return run_all.run(argv), calls


def test_the_quick_profile_then_flies_the_shipped_default_flight_on_the_full_protocol(
    load_benchmark, monkeypatch
):
    rc, calls = _calls(load_benchmark, monkeypatch, ["--profile", "quick", "--out", "runs/q", "--quiet"])
    assert rc == 0
    assert calls[0] == ["reproduce", "--profile", "quick", "--out", "runs/q", "--quiet"]
    assert calls[1] == [
        "evaluate", "--policy", "default", "--seed", "0", "--workers", "2", "--quiet",
    ]  # fmt: skip
    assert len(calls) == 2  # the protocol's defaults: 9 cells x 100 episodes of up to 3000 steps


def test_other_profiles_a_failed_run_and_no_committed_fly_only_the_pipeline(load_benchmark, monkeypatch):
    assert len(_calls(load_benchmark, monkeypatch, ["--profile", "full", "--out", "x"])[1]) == 1
    assert len(_calls(load_benchmark, monkeypatch, ["--profile=smoke", "--out", "x"])[1]) == 1
    rc, calls = _calls(load_benchmark, monkeypatch, ["--profile", "quick", "--out", "x", "--no-committed"])
    assert rc == 0 and calls == [["reproduce", "--profile", "quick", "--out", "x"]]
    rc, calls = _calls(load_benchmark, monkeypatch, ["--profile", "quick", "--out", "x"], rc=130)
    assert rc == 130 and len(calls) == 1
