"""Pictures of the arena: ``rgb_array`` frames (Pillow) and the paper's Fig. 6-style trajectory plot (matplotlib)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mmots.envs.config import ArenaConfig

PURSUER_COLOURS = ["#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf"]
EVADER_COLOUR = "#d62728"


def _hex(c: str) -> tuple[int, int, int]:
    return int(c[1:3], 16), int(c[3:5], 16), int(c[5:7], 16)


def render_frame(
    cfg: ArenaConfig,
    obstacles: Sequence[Mapping[str, Any]],
    pos: np.ndarray,
    heading: np.ndarray,
    alive: np.ndarray,
    n_pursuers: int,
    trail: np.ndarray | None = None,
) -> np.ndarray:
    """One ``uint8 [H, W, 3]`` frame: obstacles grey, pursuers coloured, the evader red, trails thin."""
    from PIL import Image, ImageDraw

    width, height = cfg.render_size
    sx, sy = width / cfg.site_width, height / cfg.site_height

    def px(x: float, y: float) -> tuple[float, float]:
        return (x + cfg.half_width) * sx, (cfg.half_height - y) * sy

    img = Image.new("RGB", (width, height), (250, 250, 250))
    draw = ImageDraw.Draw(img)
    for o in obstacles:
        if o["type"] == "circle":
            (x, y), r = o["center"], o["radius"]
            x0, y0 = px(x - r, y + r)
            x1, y1 = px(x + r, y - r)
            draw.ellipse([x0, y0, x1, y1], fill=(120, 120, 120))
        else:
            draw.polygon([px(*v) for v in o["vertices"]], fill=(120, 120, 120))
    draw.rectangle([0, 0, width - 1, height - 1], outline=(0, 0, 0), width=2)
    colours = [_hex(PURSUER_COLOURS[i % len(PURSUER_COLOURS)]) for i in range(n_pursuers)]
    colours += [_hex(EVADER_COLOUR)] * (len(pos) - n_pursuers)
    if trail is not None and len(trail) > 1:
        for i in range(len(pos)):
            draw.line([px(*p) for p in trail[:, i]], fill=colours[i], width=1)
    r_px = max(3.0, 3.0 * cfg.uav_radius * sx)
    for i, (p, psi) in enumerate(zip(pos, heading)):
        cx, cy = px(*p)
        fill = colours[i] if alive[i] else (0, 0, 0)
        draw.ellipse([cx - r_px, cy - r_px, cx + r_px, cy + r_px], fill=fill)
        draw.line([cx, cy, cx + 3 * r_px * np.cos(psi), cy - 3 * r_px * np.sin(psi)], fill=fill, width=2)
    return np.asarray(img, dtype=np.uint8)


def track_extent(
    cfg: ArenaConfig, paths: Mapping[str, np.ndarray], margin_m: float = 25.0, min_span_m: float = 80.0
) -> tuple[tuple[float, float], tuple[float, float]]:
    """``((x0, x1), (y0, y1))`` (m): the box around every track of ``paths`` plus ``margin_m`` on each side,
    at least ``min_span_m`` wide and high, kept inside the site (and its walls)."""
    xy = np.concatenate([np.asarray(v, dtype=np.float64).reshape(-1, 2) for v in paths.values()])
    lo, hi = xy.min(axis=0) - margin_m, xy.max(axis=0) + margin_m
    grow = np.maximum(min_span_m - (hi - lo), 0.0) / 2
    lo, hi = lo - grow, hi + grow
    site_lo = np.array([-cfg.half_width - 5.0, -cfg.half_height - 5.0])
    site_hi = -site_lo
    lo, hi = np.maximum(lo, site_lo), np.minimum(hi, site_hi)
    return (float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1]))


def draw_trajectories(
    ax: Any,
    cfg: ArenaConfig,
    obstacles: Sequence[Mapping[str, Any]],
    paths: Mapping[str, np.ndarray],
    *,
    zoom_margin_m: float | None = None,
    legend: bool = True,
    ends: bool = True,
) -> None:
    """Draw the site, its obstacles and ``paths[agent] = positions [T, 2]`` (m) on a matplotlib ``ax``.

    Starts are circles, ends crosses (``ends``), both in the legend; ``zoom_margin_m`` limits the axes to
    :func:`track_extent` (else the whole site). The legend sits outside the axes, right of the tracks.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Polygon, Rectangle

    ax.add_patch(
        Rectangle(
            (-cfg.half_width, -cfg.half_height),
            cfg.site_width,
            cfg.site_height,
            fill=False,
            lw=2,
            color="black",
        )
    )
    for o in obstacles:
        if o["type"] == "circle":
            ax.add_patch(Circle(o["center"], o["radius"], color="0.55"))
        else:
            ax.add_patch(Polygon(o["vertices"], closed=True, color="0.55"))
    k = 0
    for agent, xy in paths.items():
        xy = np.asarray(xy)
        if agent.startswith("evader"):
            colour, style = EVADER_COLOUR, "--"
        else:
            colour, style = PURSUER_COLOURS[k % len(PURSUER_COLOURS)], "-"
            k += 1
        ax.plot(xy[:, 0], xy[:, 1], style, color=colour, lw=1.5, label=agent)
        ax.plot(xy[0, 0], xy[0, 1], "o", color=colour, ms=6)
        if ends:
            ax.plot(xy[-1, 0], xy[-1, 1], "x", color=colour, ms=8, mew=2)
    if zoom_margin_m is None:
        ax.set_xlim(-cfg.half_width - 5, cfg.half_width + 5)
        ax.set_ylim(-cfg.half_height - 5, cfg.half_height + 5)
    else:
        (x0, x1), (y0, y1) = track_extent(cfg, paths, zoom_margin_m)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if legend:
        handles, _ = ax.get_legend_handles_labels()
        handles.append(Line2D([], [], ls="", marker="o", color="0.3", ms=6, label="start"))
        if ends:
            handles.append(Line2D([], [], ls="", marker="x", color="0.3", ms=8, mew=2, label="end"))
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, borderaxespad=0)


def plot_trajectories(
    cfg: ArenaConfig,
    obstacles: Sequence[Mapping[str, Any]],
    paths: Mapping[str, np.ndarray],
    path: str | Path,
    title: str | None = None,
    captured_at: int | None = None,
    zoom_margin_m: float | None = None,
) -> Path:
    """A Fig. 6-style trajectory plot saved as a PNG (:func:`draw_trajectories`).

    ``paths[agent] = positions [T, 2]`` (m). Starts are marked with circles and ends with crosses.
    ``zoom_margin_m`` (m): show only the tracks' box plus this margin instead of the whole site.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if zoom_margin_m is None:
        width, height = cfg.site_width, cfg.site_height
    else:
        (x0, x1), (y0, y1) = track_extent(cfg, paths, zoom_margin_m)
        width, height = x1 - x0, y1 - y0
    aspect = min(max(height / width, 0.35), 1.6)
    fig, ax = plt.subplots(figsize=(7.0, 7.0 * aspect + 0.6))
    draw_trajectories(ax, cfg, obstacles, paths, zoom_margin_m=zoom_margin_m)
    if title is None:
        steps = max(len(np.asarray(v)) for v in paths.values()) - 1
        title = f"Trajectories ({steps} steps" + (", captured)" if captured_at is not None else ")")
    ax.set_title(title)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out
