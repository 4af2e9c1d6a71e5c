"""rgb_array frames, the Fig. 6-style trajectory plot and the demo command."""

import json

import numpy as np
import pytest
from PIL import Image

from mmots.cli import main
from mmots.envs import ArenaConfig, plot_trajectories, pursuit_evasion_v0
from mmots.registry import load_policy
from mmots.rollout import run_episodes


def test_rgb_array_frames_are_uint8_and_show_the_uavs():
    env = pursuit_evasion_v0.parallel_env(n_pursuers=2, render_mode="rgb_array", render_size=(305, 215))
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (215, 305, 3) and first.dtype == np.uint8
    env.step({"pursuer_0": np.array([1.0, 0.0]), "pursuer_1": np.array([1.0, 1.0])})
    env.step({"pursuer_0": np.array([1.0, 0.0]), "pursuer_1": np.array([1.0, 1.0])})
    second = env.render()
    assert not np.array_equal(first, second)  # the UAVs moved
    reds = np.all(second == [214, 39, 40], axis=2).sum()
    assert reds > 0  # the evader is drawn in red
    assert pursuit_evasion_v0.parallel_env(n_pursuers=2).render() is None


def test_trajectory_plot_is_a_readable_png(tmp_path):
    cfg = ArenaConfig(n_pursuers=3, start="fig6", max_steps=200)
    (rec,) = run_episodes(cfg, load_policy("scripted"), [0])
    out = plot_trajectories(cfg, rec.obstacles, rec.positions, tmp_path / "fig6.png")
    with Image.open(out) as img:
        assert img.format == "PNG" and img.size[0] > 400


@pytest.mark.slow  # end-to-end: a whole command or pipeline run
def test_demo_command_writes_png_gif_and_summary(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--pursuers", "2", "--gif", "--max-steps", "60"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["outcome"] in {"captured", "timeout", "pursuers_crashed", "evader_crashed"}
    with Image.open(tmp_path / "trajectory.png") as img:
        assert img.format == "PNG"
    with Image.open(tmp_path / "episode.gif") as img:
        assert img.format == "GIF" and img.n_frames > 1
