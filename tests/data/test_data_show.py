"""The episode picture: a PNG of sane size, from a folder or a single file."""

from __future__ import annotations

import math

import numpy as np
import pytest

from etn.data.episodes import Episode, episode_filename, save_episode
from etn.viz.show import show_episode
from etn.geometry import world_to_pixel


def _episode(steps=2):
    color = np.full((steps + 1, 320, 160, 3), 50, np.uint8)
    depth = np.zeros((steps + 1, 320, 160), np.float32)
    u, v = world_to_pixel((0.4, -0.2))
    color[0, u - 10:u + 10, v - 10:v + 10] = (200, 40, 40)
    depth[0, u - 10:u + 10, v - 10:v + 10] = 0.04
    pick = [[0.4, -0.2, 0.0]] * steps
    place = [[0.6, 0.25, math.radians(30 * (k + 1))] for k in range(steps)]
    return Episode(color=color, depth=depth, pick=pick, place=place, rewards=[1.0 / steps] * steps, seed=6,
                   task="block-insertion", split="train")


@pytest.mark.parametrize("steps", [1, 6])
def test_show_writes_a_png(tmp_path, steps):
    from PIL import Image

    folder = tmp_path / "demos"
    folder.mkdir()
    save_episode(folder / episode_filename(0, 6), _episode(steps))
    out = tmp_path / "pics" / "ep.png"
    info = show_episode(folder, 0, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with Image.open(out) as im:
        w, h = im.size
    assert (w, h) == (info["width"], info["height"])
    assert 600 <= w <= 3000 and 400 <= h <= 3000, (w, h)
    assert info["seed"] == 6 and info["steps"] == steps and "out" not in info
    # the picture is not blank: the red block and the markers are there
    pixels = np.asarray(Image.open(out).convert("RGB"))
    assert pixels.std() > 20
    # a single episode file works too; an index out of range is an IndexError
    info2 = show_episode(folder / episode_filename(0, 6), 0, tmp_path / "one.png")
    assert info2["steps"] == steps
    with pytest.raises(IndexError):
        show_episode(folder, 3, tmp_path / "no.png")
    with pytest.raises(ValueError, match="outside the dataset folder"):
        show_episode(folder, 0, folder / "inside.png")


def test_a_goal_episode_shows_its_goal_image_beside_the_observations(tmp_path):
    from etn.viz.show import render_episode

    ep = _episode(2)
    plain = render_episode(ep)
    ep.goal_color, ep.goal_depth = ep.color[0].copy(), ep.depth[0].copy()
    goal = render_episode(ep)
    titles = [t.get_text() for t in goal.texts]
    assert "goal image" in titles and "goal image" not in [t.get_text() for t in plain.texts]
    assert len(goal.axes) == len(plain.axes) + 2  # its colour and height panels
