"""Render a run's ``report.html`` in headless Chromium, save a screenshot and check that it is not blank.

    python benchmarks/report_screenshot.py --out runs/report_shot                 # a tiny scripted run first
    python benchmarks/report_screenshot.py --run runs/quick --out runs/report_shot  # a finished reproduce run
    python benchmarks/report_screenshot.py --run results --out runs/report_shot \\
        --animate dt-team=team:results/models/maidt-team-seed0 --png results/report_screenshot.png

Without ``--run`` it first runs ``reproduce`` on a tiny profile (the scripted pursuer alone, 2 episodes per
cell of 8 m x 2 and 4 pursuers: no training, seconds) into ``OUT/run``, which writes ``OUT/run/report.html``.
With ``--run DIR`` holding a ``report.html`` (what ``mmots reproduce`` writes), that page is rendered where it
is; nothing is written into ``DIR``. A ``DIR`` without one (``results/``: ``publish_run.py`` copies the tables,
``run.json`` and figures, not the page) is copied into ``OUT/report/`` (only the files the page shows or
links) and the page is built there with :func:`mmots.eval.report.write_html_report`; ``--animate KEY=SPEC``
then flies the first protocol episode of the figure cell (8 m, 4 pursuers; the episode length and starts of
``run.json``'s profile) with the policy ``SPEC``, labelled as the pipeline policy ``KEY``, for the page's
animation (Fig. 6 shows the cell's first *successful* episode, so the two are the same episode when the
first one was a capture).

The page is rendered by ``chromium --headless --screenshot`` (the flags below: no sandbox, GPU, network
services or first-run dialogs; a new empty profile directory each time) in a window ``--width`` wide and
``--height`` tall; rows of plain background at the bottom are cropped and the PNG gets a 256-colour
palette. It is rendered a second time with images disabled (``--blink-settings=imagesEnabled=false``: what
a page whose figures fail to load looks like, their alt texts as blue links). The check: the PNG's grey
levels vary (standard deviation >= 20) and at least 5 % of its pixels differ from the page background (the
page drew), and it has at least 5,000 more pixels of saturated colour than the image-less rendering (the
figures drew: text, tables and the note are grey or pale). Then every ``<img>`` of the page must have
loaded and decoded in Chromium (``--dump-dom`` of a copy with a probe script: each image's
``naturalWidth``), and every relative ``src``/``href`` must name a file beside the page. It writes the PNG
(default ``OUT/report_screenshot.png``) and ``OUT/report_screenshot.json`` (the numbers, each figure and
whether it loaded, the page, the Chromium version) and exits 1 when a check
fails, 2 when no Chromium is found (``$CHROMIUM``, else ``chromium``, ``chromium-browser``,
``google-chrome`` on ``PATH``; Debian: ``apt-get install chromium``).
"""

from __future__ import annotations

import argparse
import html
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from html.parser import HTMLParser
from pathlib import Path
from typing import Any
from urllib.parse import unquote

#: Chromium's flags for a machine without a display, a sandbox or a network (each start would otherwise try
#: to reach Google's services)
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
    "--force-device-scale-factor=1",
)
CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")

#: the thresholds of :func:`check_png` (see the module docstring)
MIN_GREY_STD = 20.0
MIN_INK_FRACTION = 0.05
MIN_COLOUR_PIXELS = 5000


def find_chromium() -> str | None:
    """The Chromium executable: ``$CHROMIUM``, else the first of :data:`CHROMIUM_NAMES` on ``PATH``."""
    if os.environ.get("CHROMIUM"):
        return shutil.which(os.environ["CHROMIUM"])
    return next((found for name in CHROMIUM_NAMES if (found := shutil.which(name))), None)


def chromium_version(chromium: str) -> str:
    try:
        done = subprocess.run([chromium, "--version"], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return done.stdout.strip() or "unknown"


def screenshot(
    page: Path,
    png: Path,
    *,
    chromium: str,
    width: int,
    height: int,
    images: bool = True,
    timeout_s: float = 180,
) -> Path:
    """Render ``page`` (a local HTML file) headless into ``png``, ``width`` x ``height`` pixels (``images=False``:
    with images disabled)."""
    png.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="mmots-chromium-") as profile:
        cmd = [
            chromium,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={profile}",
            f"--window-size={width},{height}",
            *([] if images else ["--blink-settings=imagesEnabled=false"]),
            f"--screenshot={png.resolve()}",
            page.resolve().as_uri(),
        ]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
    if not png.is_file():
        tail = "\n".join((done.stderr or "").splitlines()[-5:])
        raise RuntimeError(f"chromium wrote no screenshot (exit {done.returncode}):\n{tail}")
    return png


def crop_and_pack(png: Path, *, margin: int = 24) -> tuple[int, int, bool]:
    """Cut the rows of plain background below the page's last drawn row (keeping ``margin``) and store the PNG
    with a 256-colour palette (a page of text and plots: a third of the size, no visible change). Returns
    the new size and whether the page ended inside the window (``False``: ``--height`` cut it)."""
    import numpy as np
    from PIL import Image

    with Image.open(png) as im:
        rgb = np.asarray(im.convert("RGB"))
    background = rgb[-1, -1]
    drawn = np.flatnonzero(np.any(rgb != background, axis=(1, 2)))
    bottom = min(rgb.shape[0], int(drawn[-1]) + 1 + margin) if drawn.size else rgb.shape[0]
    Image.fromarray(rgb[:bottom]).quantize(colors=256).save(png, optimize=True)
    return rgb.shape[1], bottom, bottom < rgb.shape[0]


def _rgb(png: Path) -> Any:
    import numpy as np
    from PIL import Image

    with Image.open(png) as im:
        return np.asarray(im.convert("RGB")).astype(np.float64)


def colour_pixels(rgb: Any) -> int:
    """Pixels of saturated colour (saturation > 0.5, not dark): plot lines, bars and markers; not text."""
    import numpy as np

    top, low = rgb.max(axis=2), rgb.min(axis=2)
    saturation = np.where(top > 0, (top - low) / np.maximum(top, 1), 0.0)
    return int(np.count_nonzero((saturation > 0.5) & (top > 64)))


def check_png(png: Path, without_images: Path) -> dict[str, Any]:
    """The numbers of the check (``png`` against the same page rendered with images disabled) and whether
    each passed (``ok``: all of them)."""
    import numpy as np

    rgb = _rgb(png)
    grey = rgb.mean(axis=2)
    background = rgb[0, 0]
    ink = float(np.mean(np.abs(rgb - background).max(axis=2) > 16))
    colour, colour_without = colour_pixels(rgb), colour_pixels(_rgb(without_images))
    stats = {
        "width": int(rgb.shape[1]),
        "height": int(rgb.shape[0]),
        "grey_std": round(float(grey.std()), 2),
        "ink_fraction": round(ink, 4),
        "colour_pixels": colour,
        "colour_pixels_without_images": colour_without,
    }
    checks = {
        "grey_std": stats["grey_std"] >= MIN_GREY_STD,
        "ink_fraction": stats["ink_fraction"] >= MIN_INK_FRACTION,
        "images_drawn": colour - colour_without >= MIN_COLOUR_PIXELS,
    }
    return {**stats, "checks": checks, "ok": all(checks.values())}


#: appended to a copy of the page: after the load event it lists every ``<img>`` and whether it decoded
#: (``naturalWidth > 0``) in a ``<pre>`` that ``--dump-dom`` prints
IMAGE_PROBE = (
    '<script>addEventListener("load", () => { const p = document.createElement("pre"); '
    'p.id = "mmots-image-probe"; p.textContent = JSON.stringify([...document.images].map(i => '
    '({src: i.getAttribute("src"), ok: i.complete && i.naturalWidth > 0}))); '
    "document.body.appendChild(p); });</script>"
)


class _Links(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.links: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for name, value in attrs:
            if name in ("src", "href") and value:
                self.links.append(value)


def missing_links(page: Path) -> list[str]:
    """The page's relative ``src``/``href`` targets that are not files next to it (``#...``, ``data:`` and
    absolute URLs are not checked)."""
    parser = _Links()
    parser.feed(page.read_text(encoding="utf-8"))
    local = [u.split("#", 1)[0] for u in parser.links if not re.match(r"^([a-z]+:|#|//)", u)]
    return [u for u in dict.fromkeys(local) if u and not (page.parent / unquote(u)).is_file()]


def figures_loaded(page: Path, *, chromium: str, timeout_s: float = 180) -> list[dict[str, Any]]:
    """Every ``<img>`` of ``page`` as Chromium loaded it: ``[{"src", "ok"}]`` (``ok``: it decoded). The page
    is copied into a scratch folder with a ``<base>`` of its own folder and :data:`IMAGE_PROBE` (nothing is
    written next to it), then printed by ``--dump-dom``."""
    text = page.read_text(encoding="utf-8")
    base = f'<base href="{page.parent.resolve().as_uri()}/">'
    text = (
        re.sub(r"(<head[^>]*>)", lambda m: m.group(1) + base, text, count=1)
        if "<head" in text
        else base + text
    )
    text = text.replace("</body>", IMAGE_PROBE + "</body>") if "</body>" in text else text + IMAGE_PROBE
    with tempfile.TemporaryDirectory(prefix="mmots-chromium-") as scratch:
        probe = Path(scratch) / "page.html"
        probe.write_text(text, encoding="utf-8")
        cmd = [
            chromium,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={Path(scratch) / 'profile'}",
            "--allow-file-access-from-files",
            "--virtual-time-budget=10000",
            "--dump-dom",
            probe.as_uri(),
        ]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
    found = re.search(r'<pre id="mmots-image-probe">(.*?)</pre>', done.stdout, re.S)
    if found is None:
        tail = "\n".join((done.stderr or "").splitlines()[-5:])
        raise RuntimeError(f"chromium printed no image list (exit {done.returncode}):\n{tail}")
    return list(json.loads(html.unescape(found.group(1))))


def tiny_run(out: Path) -> Path:
    """``reproduce`` of the scripted pursuer alone (no training): a run folder with its ``report.html``."""
    from mmots.pipeline import Profile, reproduce

    profile = Profile(
        name="tiny",
        seeds=(0,),
        policies=("scripted",),
        capture_distances_m=(8.0,),
        n_pursuers=(2, 4),
        episodes=2,
        eval_max_steps=120,
        extra_evaders=(),
        extra_policies=(),
        workers=1,
    )
    return reproduce(profile, out, progress=False, log=None).out_dir


def _animation(run: dict[str, Any], key: str, spec: str) -> Any:
    """The figure cell's first protocol episode flown by ``spec``, as a one-cell :class:`GridResult`."""
    from mmots.eval.grid import FIGURE_CELL, Grid, evaluate_grid
    from mmots.eval.protocol import Protocol

    profile = run.get("profile", {})
    protocol = Protocol(
        episodes=1,
        max_steps=int(profile.get("eval_max_steps", 3000)),
        start=profile.get("start", "fig6"),
        arena=dict(profile.get("arena") or {}),
    )
    grid = Grid(capture_distances_m=(FIGURE_CELL[0],), n_pursuers=(FIGURE_CELL[1],), protocol=protocol)
    return evaluate_grid(spec, grid, name=key, progress=False)


def rebuild(run_dir: Path, out: Path, animate: str | None) -> Path:
    """Copy what the page of ``run_dir`` shows into ``out`` and write ``out/report.html`` there."""
    from mmots.eval.report import ANIMATION_NAME, FIGURES, write_html_report

    if out.exists() and any(out.iterdir()):
        raise SystemExit(f"report_screenshot: {out} exists and is not empty; give another --out")
    out.mkdir(parents=True, exist_ok=True)
    names = ["table2.md", "table2.csv", "cells.csv", "run.json", *(name for name, _ in FIGURES)]
    for name in names:
        if (run_dir / name).is_file():
            shutil.copy2(run_dir / name, out / name)
    results, policies = [], []
    if animate:
        key, sep, spec = animate.partition("=")
        if not sep or not key or not spec:
            raise SystemExit(f"report_screenshot: --animate: expected KEY=SPEC, got {animate!r}")
        run = json.loads((out / "run.json").read_text()) if (out / "run.json").is_file() else {}
        result = _animation(run, key, spec)
        first = result.cells[0].outcomes[0]
        said = "a capture" if first.success else "a timeout" if first.timeout else "no capture"
        print(f"animation: {key} ({spec}), the cell's first episode: {said} after {first.steps} steps")
        results, policies = [result], [key]
    page = write_html_report(out, results, policies)
    if animate and not (out / ANIMATION_NAME).is_file():
        raise SystemExit("report_screenshot: the animation was not drawn")
    return page


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, help="folder for the screenshot, its numbers and any rebuilt page")
    p.add_argument("--run", help="a run folder (reproduce's OUT, or results/); default: a tiny scripted run")
    p.add_argument("--png", help="where to write the screenshot (default: OUT/report_screenshot.png)")
    p.add_argument(
        "--animate", help="KEY=SPEC: fly the page's animated episode (a --run without report.html)"
    )
    p.add_argument("--width", type=int, default=1280, help="window width, pixels (default: 1280)")
    p.add_argument("--height", type=int, default=10000, help="window height before cropping (default: 10000)")
    args = p.parse_args(argv)
    if args.width < 200 or args.height < 200:
        p.error("--width and --height must be >= 200 pixels")
    chromium = find_chromium()
    if chromium is None:
        print(
            "report_screenshot: no Chromium found ($CHROMIUM, chromium, chromium-browser, google-chrome); "
            "on Debian: apt-get install chromium",
            file=sys.stderr,
        )
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.run is None:
        page = tiny_run(out / "run") / "report.html"
    elif (Path(args.run) / "report.html").is_file() and not args.animate:
        page = Path(args.run) / "report.html"
    else:
        page = rebuild(Path(args.run), out / "report", args.animate)
    png = Path(args.png) if args.png else out / "report_screenshot.png"
    screenshot(page, png, chromium=chromium, width=args.width, height=args.height)
    *size, whole = crop_and_pack(png)
    if not whole:
        print(f"report_screenshot: the page is taller than --height {args.height}; the screenshot is its top")
    with tempfile.TemporaryDirectory(prefix="mmots-shot-") as scratch:
        bare = Path(scratch) / "without_images.png"
        screenshot(page, bare, chromium=chromium, width=args.width, height=args.height, images=False)
        stats = check_png(png, bare)
    images = figures_loaded(page, chromium=chromium)
    missing = missing_links(page)
    broken = [i["src"] for i in images if not i["ok"]]
    stats["figures"] = images
    stats["missing_links"] = missing
    stats["checks"]["figures_loaded"] = bool(images) and not broken
    stats["checks"]["links_resolve"] = not missing
    stats["ok"] = all(stats["checks"].values())
    for src in broken:
        print(f"report_screenshot: the figure {src} did not load")
    for link in missing:
        print(f"report_screenshot: the link {link} names no file beside the page")
    record = {
        "command": " ".join([Path(sys.argv[0]).as_posix(), *(argv if argv is not None else sys.argv[1:])]),
        "page": str(page),
        "png": str(png),
        "chromium": chromium_version(chromium),
        "window": [args.width, args.height],
        "cropped_to": size,
        "whole_page": whole,
        **stats,
    }
    (out / "report_screenshot.json").write_text(json.dumps(record, indent=2) + "\n")
    verdict = "ok" if stats["ok"] else "FAILED: " + ", ".join(k for k, v in stats["checks"].items() if not v)
    print(
        f"{page} -> {png} ({stats['width']} x {stats['height']} px; grey std {stats['grey_std']}, "
        f"ink {stats['ink_fraction']:.1%}, {stats['colour_pixels']:,} colour pixels, "
        f"{stats['colour_pixels_without_images']:,} with images disabled; "
        f"{sum(i['ok'] for i in images)}/{len(images)} figures loaded): {verdict}"
    )
    print(f"wrote {png} and {out / 'report_screenshot.json'}")
    return 0 if stats["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
