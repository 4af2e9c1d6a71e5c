"""A short run of benchmarks/fuzz_arena.py: no NaN, no centre outside the site or in an obstacle, no limit broken."""


def test_short_fuzz_finds_nothing(load_benchmark):
    fuzz = load_benchmark("fuzz_arena")
    counts = fuzz.run(episodes=48, batch=2, max_steps=15, seed=1)  # 24 combinations, two episodes each
    assert counts["episodes"] == 48 and counts["steps"] > 200
    assert {k: v for k, v in counts.items() if k not in ("episodes", "steps")} == dict.fromkeys(
        ("non_finite", "outside_site", "inside_obstacle", "speed_violations", "yaw_rate_violations"), 0
    )
