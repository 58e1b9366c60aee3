"""A picture of one stored episode: colour and height maps per step with the actions on them.

Each observation is drawn as a pair (colour | height in grey) in the heightmap frame:
rows run along world +y (downwards on the page), columns along world +x. The
pick is a circle (with a tick for the tool yaw); the place is an arrow from the
place point along the place yaw theta, with a dashed line from the pick. The
world direction (cos theta, sin theta) is (column, row) on the page, so a
counter-clockwise world yaw turns clockwise as displayed (the image is a mirror
of the world; see ``etn.geometry``).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from etn.data.episodes import Episode, EpisodeDir, load_episode
from etn.geometry import world_to_pixel

__all__ = ["show_episode", "render_episode", "draw_action", "world_ticks", "save_figure"]

PICK_COLOR = "#ffd400"
PLACE_COLOR = "#00e5ff"
ARROW_M = 0.07  # length of the yaw arrow in metres
TICK_M = 0.025


def _outline(width=2.5):
    from matplotlib import patheffects

    return [patheffects.withStroke(linewidth=width, foreground="black")]


def draw_action(ax, pick, place, bounds, ps: float) -> None:
    """Draw a pick (circle + yaw tick) and a place (arrow along its yaw) on heightmap axes."""
    from matplotlib.patches import Circle, FancyArrowPatch

    px, py, pth = pick
    qx, qy, qth = place
    pu, pv = world_to_pixel((px, py), bounds, ps)
    qu, qv = world_to_pixel((qx, qy), bounds, ps)
    # page coordinates: x = column v, y = row u; world (cos, sin) -> (dv, du)
    ax.plot([pv, qv], [pu, qu], ls=(0, (3, 2)), lw=1.0, color="white", alpha=0.8)
    ax.add_patch(Circle((pv, pu), radius=6, fill=False, lw=1.8, ec=PICK_COLOR, path_effects=_outline(3.5)))
    tick = TICK_M / ps
    ax.plot([pv, pv + tick * math.cos(pth)], [pu, pu + tick * math.sin(pth)], lw=1.5, color=PICK_COLOR,
            path_effects=_outline(3.0), solid_capstyle="round")
    length = ARROW_M / ps
    arrow = FancyArrowPatch((qv, qu), (qv + length * math.cos(qth), qu + length * math.sin(qth)),
                            arrowstyle="-|>,head_length=6,head_width=3.5", lw=2.0, color=PLACE_COLOR,
                            path_effects=_outline(3.5), shrinkA=0, shrinkB=0)
    ax.add_patch(arrow)
    ax.plot([qv], [qu], marker="s", ms=4.5, mfc=PLACE_COLOR, mec="black", mew=0.8)


def world_ticks(ax, bounds, ps: float, show_y: bool) -> None:
    """Label heightmap axes in world metres (columns: x, rows: y)."""
    (x0, x1), (y0, y1) = bounds[0], bounds[1]
    xs = np.arange(math.ceil(x0 * 10) / 10, x1 + 1e-9, 0.1)
    ys = np.arange(math.ceil(y0 * 5) / 5, y1 + 1e-9, 0.2)
    ax.set_xticks([(x - x0) / ps - 0.5 for x in xs], [f"{x:.1f}" for x in xs], fontsize=6)
    if show_y:
        ax.set_yticks([(y - y0) / ps - 0.5 for y in ys], [f"{y:+.1f}" for y in ys], fontsize=6)
        ax.set_ylabel("y (m)", fontsize=7, labelpad=1)
    else:
        ax.set_yticks([])
    ax.set_xlabel("x (m)", fontsize=7, labelpad=1)
    ax.tick_params(length=2, pad=1)


def render_episode(ep: Episode, index: int | None = None, max_obs: int | None = None, cells_per_row: int = 4):
    """A matplotlib Figure of ``ep`` (Agg canvas; no display needed). A goal-conditioned
    episode's goal image comes first, beside the observations."""
    from matplotlib.figure import Figure
    from matplotlib.gridspec import GridSpec

    n_obs = ep.n_obs  # T + 1, or T for an imported episode without its final observation
    shown = list(range(n_obs)) if max_obs is None or max_obs >= n_obs else \
        list(range(max_obs - 1)) + [n_obs - 1]
    cells = ([None] if ep.has_goal else []) + shown  # None: the goal image
    n_cells = len(cells)
    per_row = max(1, min(cells_per_row, n_cells))
    rows = math.ceil(n_cells / per_row)
    h, w = ep.depth.shape[1:3]
    panel_w = 1.75
    panel_h = panel_w * h / w
    gap, bar = 0.2, 0.09
    widths = []
    for c in range(per_row):
        widths += [1.0, 1.0] + ([gap] if c < per_row - 1 else [])
    widths += [0.12, bar]
    top_in, bottom_in, row_extra = 0.75, 0.35, 0.75
    fig_w = panel_w * sum(widths) + 1.0
    fig_h = rows * (panel_h + row_extra) + top_in + bottom_in
    fig = Figure(figsize=(fig_w, fig_h), dpi=120, facecolor="white")
    gs = GridSpec(rows, len(widths), figure=fig, width_ratios=widths, wspace=0.06, hspace=row_extra / panel_h,
                  left=0.5 / fig_w, right=1 - 0.62 / fig_w, top=1 - top_in / fig_h, bottom=bottom_in / fig_h)
    vmax = max(0.02, float(np.percentile(ep.depth, 99.9)))
    depth_im = None
    for k, t in enumerate(cells):
        r, c = divmod(k, per_row)
        col0 = 3 * c
        ax_c = fig.add_subplot(gs[r, col0])
        ax_d = fig.add_subplot(gs[r, col0 + 1])
        color, depth = (ep.goal_color, ep.goal_depth) if t is None else (ep.color[t], ep.depth[t])
        ax_c.imshow(color, interpolation="nearest")
        depth_im = ax_d.imshow(depth, cmap="gray", vmin=0.0, vmax=vmax, interpolation="nearest")
        for ax in (ax_c, ax_d):
            ax.set_xlim(-0.5, w - 0.5)
            ax.set_ylim(h - 0.5, -0.5)
            for spine in ax.spines.values():
                spine.set_linewidth(0.5)
        world_ticks(ax_c, ep.bounds, ep.pixel_size, show_y=(c == 0))
        ax_d.set_xticks([])
        ax_d.set_yticks([])
        ax_c.set_title("colour", fontsize=7, pad=2, color="0.35")
        ax_d.set_title("height", fontsize=7, pad=2, color="0.35")
        if t is None:
            head, foot = "goal image", "the arrangement to reach"
        elif t < ep.n_steps:
            for ax in (ax_c, ax_d):
                draw_action(ax, ep.pick[t], ep.place[t], ep.bounds, ep.pixel_size)
            head = f"step {t + 1}/{ep.n_steps}   reward {ep.rewards[t]:+.2f}"
            px, py, pth = ep.pick[t]
            qx, qy, qth = ep.place[t]
            foot = (f"pick ({px:.3f}, {py:+.3f}) θ {math.degrees(pth):+.0f}°\n"
                    f"place ({qx:.3f}, {qy:+.3f}) θ {math.degrees(qth):+.0f}°")
        else:
            head = f"final   total {ep.total_reward:.2f}"
            foot = "after the last action" if ep.n_steps else "no action"
        box_c, box_d = ax_c.get_position(), ax_d.get_position()
        centre = (box_c.x0 + box_d.x1) / 2
        fig.text(centre, box_c.y1 + 0.16 / fig_h + 0.12 / fig_h, head, ha="center", va="bottom", fontsize=9,
                 fontweight="bold")
        fig.text(centre, box_c.y0 - 0.3 / fig_h, foot, ha="center", va="top", fontsize=6.5, color="0.2",
                 linespacing=1.3)
    cax = fig.add_subplot(gs[0, len(widths) - 1])
    cb = fig.colorbar(depth_im, cax=cax)
    cb.set_label("height above table (m)", fontsize=7)
    cb.ax.tick_params(labelsize=6)
    where = f"episode {index}, " if index is not None else ""
    title = (f"{ep.task} ({ep.split})   {where}seed {ep.seed}   {ep.n_steps} step{'s' * (ep.n_steps != 1)}   "
             f"total reward {ep.total_reward:.2f}")
    fig.suptitle(title, fontsize=11, fontweight="bold", y=1 - 0.12 / fig_h, va="top")
    fig.text(0.5, 1 - 0.42 / fig_h,
             "○ pick (tick: tool yaw)    ▪→ place (arrow: place yaw θ)    rows = world y (down), columns = world x",
             ha="center", va="top", fontsize=7, color="0.3")
    if len(shown) < n_obs:
        fig.text(0.5, 0.1 / fig_h, f"showing {len(shown)} of {n_obs} observations", ha="center", fontsize=7)
    return fig


def show_episode(path: os.PathLike | str, index: int = 0, out_png: os.PathLike | str = "episode.png",
                 max_obs: int | None = None) -> dict:
    """Draw episode ``index`` of dataset folder ``path`` (or the episode file ``path``) to ``out_png``.

    Returns a flat dict (no ``out`` key; the caller knows it), e.g.
    ``{"task": "block-insertion", "index": 0, "seed": 0, "steps": 1, "total_reward": 1.0,
    "width": 880, "height": 560}`` (picture size in pixels); as one line:
    ``task=block-insertion index=0 seed=0 steps=1 total_reward=1 width=880 height=560``.

    Raises ``IndexError`` for an index out of range, ``FileNotFoundError`` for a missing folder,
    :class:`etn.data.episodes.DatasetError` (a ``ValueError``) for a broken dataset.
    """
    path = Path(path)
    ep = load_episode_at(path, index)
    fig = render_episode(ep, index=index if not path.is_file() else None, max_obs=max_obs)
    width, height = save_figure(fig, out_png, path.parent if path.is_file() else path)
    return {"task": ep.task, "index": int(index), "seed": ep.seed, "steps": ep.n_steps,
            "total_reward": ep.total_reward, "width": int(width), "height": int(height)}


def load_episode_at(path: os.PathLike | str, index: int = 0) -> Episode:
    """Episode ``index`` of dataset folder ``path``, or the episode file ``path``."""
    path = Path(path)
    return load_episode(path) if path.is_file() else EpisodeDir(path)[index]


def save_figure(fig, out_png: os.PathLike | str, dataset: Path) -> tuple[int, int]:
    """Write ``fig`` as PNG (never into the ``dataset`` folder); returns (width, height) in pixels."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    out_png = Path(out_png)
    if out_png.resolve().parent == Path(dataset).resolve():
        raise ValueError(f"{out_png}: write the picture outside the dataset folder {dataset} "
                         f"(a dataset folder holds only episode files)")
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, format="png")
    return canvas.get_width_height()
