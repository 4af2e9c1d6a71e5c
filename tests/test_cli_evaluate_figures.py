"""``mmots evaluate --out DIR`` draws the per-cell figures too: Figs. 6 (PNG and GIF), 7 and 8."""

from __future__ import annotations

import pytest
from PIL import Image

from mmots.cli import main


@pytest.mark.slow  # end-to-end: a whole command or pipeline run
def test_evaluate_out_draws_the_figures_of_its_example_cell(tmp_path, capsys):
    out = tmp_path / "eval"
    argv = ["evaluate", "--policy", "scripted", "--capture-distance", "8", "--pursuers", "2", "3"]
    assert main([*argv, "--episodes", "2", "--max-steps", "40", "--quiet", "--out", str(out)]) == 0
    for name in ("fig6_trajectory.png", "fig7_per_uav_returns.png", "fig8_success_rate.png"):
        with Image.open(out / name) as img:
            assert img.format == "PNG", name
    with Image.open(out / "fig6_trajectory.gif") as gif:
        assert gif.n_frames > 1 and gif.info["loop"] == 0
    printed = capsys.readouterr().out
    assert "fig6_trajectory.gif" in printed and str(out) in printed
    # evaluate's own files: --overwrite replaces them all
    assert (
        main([*argv, "--episodes", "2", "--max-steps", "40", "--quiet", "--out", str(out), "--overwrite"])
        == 0
    )
