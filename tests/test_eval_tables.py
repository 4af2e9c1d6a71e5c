"""Specifications of Table 2 (mmots.eval.tables) and the figures (mmots.eval.figures) on hand-made rows."""

import csv
import io

import numpy as np
import pytest
from PIL import Image

from mmots.eval.figures import fig4_sac_returns, fig5_dt_loss, fig7_per_uav_returns, fig8_success_bars
from mmots.eval.metrics import EpisodeOutcome, cell_metrics
from mmots.eval.tables import LOSSES_TITLE, PAPER_TABLE2, table2_csv, table2_markdown, write_table2


def _row(policy, seed, cd, n, k, episodes=10, evader="avoid"):
    outcomes = [
        EpisodeOutcome(
            seed=i,
            n_pursuers=n,
            success=i < k,
            steps=20,
            dt_s=0.5,
            pursuers_crashed=0,
            timeout=i >= k,
            min_separation_m=7.0,
        )
        for i in range(episodes)
    ]
    return {
        "policy": policy,
        "evader": evader,
        "start": "fig6",
        "pipeline_seed": seed,
        "capture_distance_m": cd,
        "n_pursuers": n,
        **cell_metrics(outcomes).as_dict(),
    }


def _grid_rows(policies=("dt", "scripted"), seeds=(0, 1), evaders=("avoid",)):
    return [
        _row(p, s, cd, n, k=min(10, n + s + (cd == 8.0)), evader=e)
        for p in policies
        for s in seeds
        for e in evaders
        for cd in (6.0, 7.0, 8.0)
        for n in (2, 3, 4)
    ]


def _is_png(path):
    with Image.open(path) as im:
        im.verify()
        return im.format == "PNG"


def test_markdown_table_has_one_line_per_cell_and_paper_beside_every_policy():
    md = table2_markdown(_grid_rows())
    lines = [ln for ln in md.splitlines() if ln.startswith("|")]
    head, body = lines[0], lines[2:]
    assert len(body) == 9
    assert "paper MMOTS" in head and "MAIDT" in head and "scripted" in head and "MAIDT − paper" in head
    # 6 m, 2 pursuers: dt seeds succeed 2/10 and 3/10 -> 25.0 ± 7.1 over 20 pooled episodes.
    first = [c.strip() for c in body[0].strip("|").split("|")]
    assert first[:5] == ["avoid", "fig6", "6", "2", "70.6 ± 6.7"]
    assert first[5].startswith("25.0 ± 7.1 [")
    assert first[-1] == "-45.6"


def test_csv_table_is_wide_with_paper_numbers_and_every_policy():
    rows = list(csv.DictReader(io.StringIO(table2_csv(_grid_rows(policies=("dt", "bc", "sac", "scripted"))))))
    assert len(rows) == 9
    for r in rows:
        assert (float(r["paper_mean_pct"]), float(r["paper_std_pct"])) == PAPER_TABLE2[
            (float(r["capture_distance_m"]), int(r["n_pursuers"]))
        ]
        for p in ("dt", "bc", "sac", "scripted"):
            assert (
                float(r[f"{p}_wilson_low_pct"])
                <= float(r[f"{p}_mean_pct"])
                <= float(r[f"{p}_wilson_high_pct"])
            )
            assert r[f"{p}_episodes"] == "20" and r[f"{p}_seeds"] == "2"


def test_extra_evader_rows_follow_the_default_avoid_rows():
    rows = list(csv.DictReader(io.StringIO(table2_csv(_grid_rows(evaders=("flee", "avoid"))))))
    assert [r["evader"] for r in rows] == ["avoid"] * 9 + ["flee"] * 9


def test_write_table2_writes_both_files(tmp_path):
    md, cs = write_table2(_grid_rows(), tmp_path)
    assert md.read_text().startswith("### Table 2") and cs.read_text().startswith("evader,")


def test_every_figure_is_a_readable_png(tmp_path):
    episodes_csv = tmp_path / "episodes.csv"
    episodes_csv.write_text(  # the layout of mmots.marl's episodes.csv
        "episode,length,return_pursuer_0,return_pursuer_1,return_evader_0\n"
        + "".join(f"{e},30,{e * 10},{e * 9},-500\n" for e in range(12))
    )
    log = [{"step": s, "loss": 1.0 / s} for s in range(1, 20)] + [{"step": 19, "eval_loss": 0.1}]
    rng = np.random.default_rng(0)
    returns = [{"pursuer_0": float(rng.normal()), "evader_0": -500.0} for _ in range(20)]
    paths = [
        fig4_sac_returns([episodes_csv, episodes_csv], tmp_path / "fig4.png"),
        fig5_dt_loss(log, tmp_path / "fig5.png"),
        fig7_per_uav_returns(returns, tmp_path / "fig7.png"),
        fig8_success_bars(_grid_rows(), tmp_path / "fig8.png"),
    ]
    assert all(_is_png(p) for p in paths)


def test_episode_csv_without_return_column_is_rejected(tmp_path):
    bad = tmp_path / "episodes.csv"
    bad.write_text("episode,length\n0,3\n")
    with pytest.raises(ValueError, match="return"):
        fig4_sac_returns([bad], tmp_path / "fig4.png")


def test_crash_cause_table_pools_runs_and_marks_unrecorded_causes(tmp_path, load_benchmark):
    from mmots.eval.grid import CellResult, Grid, GridResult
    from mmots.eval.protocol import Protocol

    mod = load_benchmark("results/diagnostics/crash_causes")

    def grid_dir(name, causes):
        crashed = [2 if c is None else sum(c.values()) for c in causes]
        outs = [
            EpisodeOutcome(i, 2, k == 0, 10, 0.5, k, False, 9.0, crash_causes=c)
            for i, (k, c) in enumerate(zip(crashed, causes))
        ]
        cell = CellResult(8.0, 2, cell_metrics(outs), outs)
        res = GridResult("dt", Grid((8.0,), (2,), Protocol(episodes=len(outs))), 0, [cell])
        return str(res.save(tmp_path / name))

    uav, wall = {"uav": 2, "obstacle": 0, "wall": 0}, {"uav": 0, "obstacle": 0, "wall": 2}
    ok = {"uav": 0, "obstacle": 0, "wall": 0}
    a, b = grid_dir("a", [uav, uav, ok, ok]), grid_dir("b", [wall, ok, ok, ok])
    out = tmp_path / "causes.md"
    assert mod.main(["--evals", a, b, "--out", str(out)]) == 0
    (line,) = [row for row in out.read_text().splitlines() if row.startswith("| dt")]
    assert line == "| dt | avoid | 8 | 2 | 8 | 62.5 | 37.5 | 25.0 | 0.0 | 12.5 |"
    old = grid_dir("old", [None, None])  # outcomes saved before causes were recorded
    assert mod.main(["--evals", old, "--out", str(out)]) == 0
    assert "| — | — | — |" in out.read_text()
    assert mod.main(["--evals", str(tmp_path / "missing")]) == 2


# ------------------------------------------------------------------ losses beside the success rate
def _lossy_row(policy, seed, cd, n, lost_in):
    """10 captures; the first ``lost_in`` episodes each lose 2 pursuers to each other on the way."""
    outcomes = [
        EpisodeOutcome(
            seed=i,
            n_pursuers=n,
            success=True,
            steps=20,
            dt_s=0.5,
            pursuers_crashed=2 if i < lost_in else 0,
            timeout=False,
            min_separation_m=7.0,
            crash_causes={"uav": 2 if i < lost_in else 0, "obstacle": 0, "wall": 0},
        )
        for i in range(10)
    ]
    return {
        "policy": policy,
        "evader": "avoid",
        "start": "fig6",
        "pipeline_seed": seed,
        "capture_distance_m": cd,
        "n_pursuers": n,
        **cell_metrics(outcomes).as_dict(),
    }


def _lossy_rows():
    return [
        _lossy_row("dt-team", s, cd, n, lost_in=s + 2)
        for s in (0, 1)
        for cd in (6.0, 7.0, 8.0)
        for n in (2, 3, 4)
    ]


def test_csv_shows_clean_capture_and_losses_beside_the_success_rate():
    rows = list(csv.DictReader(io.StringIO(table2_csv(_lossy_rows()))))
    r = rows[0]
    assert float(r["dt-team_mean_pct"]) == 100.0
    assert float(r["dt-team_clean_capture_mean_pct"]) == pytest.approx(75.0)  # 8/10 and 7/10 clean
    assert float(r["dt-team_clean_capture_std_pct"]) == pytest.approx(
        100 * np.std([0.8, 0.7], ddof=1), abs=0.01
    )  # rounded to 2 places
    low, high = (
        float(r["dt-team_clean_capture_wilson_low_pct"]),
        float(r["dt-team_clean_capture_wilson_high_pct"]),
    )
    assert low < 75.0 < high
    assert float(r["dt-team_pursuers_lost_mean"]) == pytest.approx(0.5)  # 5 of 20 episodes lost 2 each
    assert float(r["dt-team_uav_lost_mean"]) == pytest.approx(0.5)
    assert float(r["dt-team_obstacle_lost_mean"]) == 0.0 and float(r["dt-team_wall_lost_mean"]) == 0.0


def test_markdown_has_a_losses_table_and_marks_rows_that_did_not_record_them():
    old = [
        {k: v for k, v in row.items() if not k.startswith("clean")} for row in _grid_rows(policies=("sac",))
    ]
    md = table2_markdown([*_lossy_rows(), *old], LOSSES_TITLE, clean=True)
    body = [ln for ln in md.splitlines() if ln.startswith("| avoid")]
    assert len(body) == 9
    cells = [c.strip() for c in body[0].strip("|").split("|")]
    assert any(c.startswith("75.0 ± 7.1 [") and c.endswith("(0.50 lost)") for c in cells)
    assert "—" in cells  # the SAC rows carry no clean-capture counts


def test_write_table2_writes_the_success_table_then_the_losses_table(tmp_path):
    md, _ = write_table2(_lossy_rows(), tmp_path)
    text = md.read_text()
    assert text.index("Table 2 — pursuit success rate") < text.index(LOSSES_TITLE)
