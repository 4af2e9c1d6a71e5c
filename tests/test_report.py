"""``OUT/report.html``: Table 2, the figures and the run, through relative links that all resolve, no network.

The page is checked with the standard library's HTML parser (every ``src``/``href`` is a relative path to a
file in the run's folder) and, in a ``slow`` test, rendered by headless Chromium
(``benchmarks/report_screenshot.py``): the test skips where no Chromium is installed (``.ci/run`` installs
Debian's).
"""

from __future__ import annotations

import json
import shutil
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import urlparse

import pytest
from PIL import Image

from mmots.eval.report import ANIMATION_NAME, REPORT_NAME, protocol_note, write_html_report
from mmots.pipeline import Profile, get_profile, reproduce


class _Links(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.links: list[tuple[str, str]] = []
        self.tags: list[str] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        for name, value in attrs:
            if name in ("src", "href") and value is not None:
                self.links.append((tag, value))

    def handle_data(self, data):
        self.text.append(data)


def _parse(path: Path) -> _Links:
    parser = _Links()
    parser.feed(path.read_text(encoding="utf-8"))
    parser.close()
    return parser


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A reproduce run of the scripted pursuer alone (no training), with the figure cell 8 m x 4 pursuers."""
    out = tmp_path_factory.mktemp("run")
    profile = Profile(
        name="tiny",
        seeds=(0,),
        policies=("scripted",),
        capture_distances_m=(8.0,),
        n_pursuers=(2, 4),
        episodes=2,
        eval_max_steps=60,
        extra_evaders=(),
        extra_policies=(),
        workers=1,
    )
    reproduce(profile, out, progress=False, log=_LOG.append)
    return out


_LOG: list[str] = []  #: what the fixture's reproduce logged


@pytest.mark.slow  # end-to-end: a whole command or pipeline run
def test_the_log_names_the_report_and_its_animation(run_dir):
    (wrote,) = [line for line in _LOG if line.startswith("reproduce: wrote ")]
    assert f"{ANIMATION_NAME}, " in wrote and f"{REPORT_NAME}, " in wrote and wrote.endswith(f" to {run_dir}")


@pytest.mark.slow  # end-to-end: a whole command or pipeline run
def test_reproduce_writes_the_report_and_its_animation(run_dir):
    assert (run_dir / REPORT_NAME).is_file()
    with Image.open(run_dir / ANIMATION_NAME) as gif:
        assert gif.format == "GIF" and gif.n_frames > 1 and gif.info["loop"] == 0


@pytest.mark.slow  # end-to-end: a whole command or pipeline run
def test_every_link_of_the_report_is_relative_and_resolves(run_dir):
    page = _parse(run_dir / REPORT_NAME)
    assert page.links, "the page links nothing"
    for tag, link in page.links:
        parsed = urlparse(link)
        assert not parsed.scheme and not parsed.netloc and not link.startswith("/"), (tag, link)
        assert (run_dir / parsed.path).is_file(), (tag, link)
    images = {link for tag, link in page.links if tag == "img"}
    assert {
        "fig6_trajectory.png",
        "fig7_per_uav_returns.png",
        "fig8_success_rate.png",
        ANIMATION_NAME,
    } <= images
    assert not {"script", "link", "iframe"} & set(page.tags)  # nothing that could fetch from elsewhere


@pytest.mark.slow  # end-to-end: a whole command or pipeline run
def test_the_report_shows_table2_and_the_run(run_dir):
    page = _parse(run_dir / REPORT_NAME)
    text = " ".join(page.text)
    assert page.tags.count("table") >= 2  # Table 2 and the run's facts
    assert "Table 2 — pursuit success rate (%)" in text and "scripted" in text
    assert "clean-capture rate" in text and " lost)" in text  # the losses table beside the success table
    run = json.loads((run_dir / "run.json").read_text())
    assert run["git_commit"] in text and "plumbing check" in text  # 2 episodes of 60 steps: not the paper's


@pytest.mark.slow  # end-to-end: a whole command or pipeline run
def test_a_second_run_in_the_same_folder_replaces_the_report(run_dir):
    before = (run_dir / REPORT_NAME).read_text()
    reproduce(
        Profile(
            name="tiny",
            seeds=(0,),
            policies=("scripted",),
            capture_distances_m=(8.0,),
            n_pursuers=(2, 4),
            episodes=2,
            eval_max_steps=60,
            extra_evaders=(),
            extra_policies=(),
            workers=1,
        ),
        run_dir,
        progress=False,
        log=None,
    )
    assert (run_dir / REPORT_NAME).read_text().split("<h2>The run")[0] == before.split("<h2>The run")[0]


def test_the_report_of_a_folder_without_results_still_opens(tmp_path):
    page = _parse(write_html_report(tmp_path))
    assert page.links == [] and "h1" in page.tags


def test_protocol_note_names_what_differs_from_the_paper():
    quick = get_profile("quick").to_dict()
    note = protocol_note(quick)
    assert note is not None and note.startswith("The quick profile is a plumbing check")
    assert "cut at 600 steps (300 s)" in note and "10 episodes per cell" in note and "1 pipeline seed" in note
    assert protocol_note(get_profile("full").to_dict()) is None


def test_the_stage_table_shows_the_device_a_stage_recorded(tmp_path):
    from mmots.eval.report import _stage_device

    stage = tmp_path / "stages" / "dt-0123"
    (stage / "model").mkdir(parents=True)
    (stage / "stage.json").write_text(json.dumps({"artefact": "model"}))
    assert _stage_device(stage) == ""  # no manifest yet
    (stage / "model" / "manifest.json").write_text(json.dumps({"device": "cpu"}))
    assert _stage_device(stage) == "cpu"


def test_the_screenshot_check_tells_a_blank_page_and_missing_figures_from_a_drawn_page(
    tmp_path, load_benchmark
):
    import numpy as np

    shot = load_benchmark("report_screenshot")
    blank = tmp_path / "blank.png"
    Image.new("RGB", (400, 300), "white").save(blank)
    assert shot.check_png(blank, blank)["ok"] is False
    text_only = np.full((300, 400, 3), 255, np.uint8)
    text_only[::6, ::2] = 30  # dark ink, no colour: the page drew, its figures did not
    text_only[290:, :200] = (0, 0, 238)  # a line of blue links (alt texts of images that did not load)
    Image.fromarray(text_only).save(tmp_path / "text.png")
    stats = shot.check_png(tmp_path / "text.png", tmp_path / "text.png")
    assert stats["checks"]["grey_std"] and stats["checks"]["ink_fraction"]
    assert not stats["checks"]["images_drawn"] and not stats["ok"]  # as drawn with images disabled
    drawn = text_only.copy()
    drawn[100:200, 100:300] = (31, 119, 180)  # a block of matplotlib's first colour: a figure
    Image.fromarray(drawn).save(tmp_path / "drawn.png")
    assert shot.check_png(tmp_path / "drawn.png", tmp_path / "text.png")["ok"] is True


@pytest.mark.slow
def test_the_report_renders_in_headless_chromium(tmp_path, load_benchmark):
    shot = load_benchmark("report_screenshot")
    if shot.find_chromium() is None:
        pytest.skip(
            "no Chromium on this machine: apt-get install chromium (as .ci/run does), or set $CHROMIUM"
        )
    assert shot.main(["--out", str(tmp_path)]) == 0
    record = json.loads((tmp_path / "report_screenshot.json").read_text())
    assert record["ok"], record
    assert record["height"] > 1500  # the whole page: table, four figures, the animation, the run
    with Image.open(tmp_path / "report_screenshot.png") as png:
        assert png.size == (record["width"], record["height"])
    assert record["checks"]["figures_loaded"] and len(record["figures"]) >= 4  # every figure decoded
    assert all(f["ok"] for f in record["figures"]) and record["missing_links"] == []

    # the same page with one figure gone: Chromium loads every other one, the check names the missing one
    run = tmp_path / "broken"
    shutil.copytree(tmp_path / "run", run)
    gone = next(f["src"] for f in record["figures"] if f["src"].endswith(".png"))
    (run / gone).unlink()
    assert shot.main(["--run", str(run), "--out", str(tmp_path / "shot_broken")]) == 1
    broken = json.loads((tmp_path / "shot_broken" / "report_screenshot.json").read_text())
    assert not broken["checks"]["figures_loaded"] and gone in broken["missing_links"]
    assert [f["src"] for f in broken["figures"] if not f["ok"]] == [gone]

    # a blank page fails
    blank = tmp_path / "blank"
    blank.mkdir()
    (blank / "report.html").write_text("<!doctype html><html><head></head><body></body></html>")
    assert shot.main(["--run", str(blank), "--out", str(tmp_path / "shot_blank")]) == 1
