"""Training samples from stored demonstrations, with SE(2) augmentation and batching.

Every step of every used episode is one sample: the observation before the
action and the action's pick and place poses. Observations are kept in memory
as uint8 colour and float32 heights (about 0.4 MB per sample), so sampling never
touches the disk.

A batch is a dict of tensors:

* ``color`` uint8 (B, H, W, 3) and ``depth`` float32 (B, H, W): the heightmaps;
* ``pick_uv`` / ``place_uv`` int64 (B, 2): (row, col) cells of the pick and place;
* ``pick_xy`` / ``place_xy`` float32 (B, 2): their world (x, y) in metres (not snapped to a cell);
* ``pick_theta`` / ``place_theta`` float32 (B,): world yaws in radians;
* ``state`` float32 (B, S, 8), when every used episode stores it (``has_state``): the
  ground-truth state (``etn.state``) of the observation;
* ``goal_color`` / ``goal_depth``, for goal-conditioned datasets: the episode's goal image.

A batch drawn with ``images=False`` (what the GT-state agents train on) has no ``color``,
``depth`` or goal images: the same transform moves the poses and the state, but no image is
warped (a block-insertion sample: 0.3 ms instead of 3-5 ms).

Augmentation (``etn.data.augment``) applies one random SE(2) motion of the table to the
whole sample: the images (and the goal image) are warped, and the pick and place poses and
the ground-truth state's objects (positions and yaws) are moved by the same transform.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from etn import geometry
from etn.data.augment import background_fill, random_transform, transform_state
from etn.data.episodes import SIMULATOR_SOURCE, EpisodeDir, source_of


class DemoDataset:
    """The first ``n_episodes`` episodes of a demonstration folder as training samples.

    ``sources`` lists where the used episodes come from (``etn.data.episodes.source_of``);
    ``from_simulator`` is True when all of them are ``etn demos`` episodes of etn's simulator.
    """

    def __init__(self, path: str | Path, n_episodes: int | None = None, augment: bool = True):
        episodes = EpisodeDir(path)
        if len(episodes) == 0:
            raise ValueError(f"no episodes in {path}")
        n = len(episodes) if n_episodes is None else int(n_episodes)
        if n < 1:
            raise ValueError(f"number of demonstrations must be at least 1, got {n}")
        if n > len(episodes):
            raise ValueError(f"{path} holds {len(episodes)} episodes, but {n} were requested")
        colors, depths, picks, places = [], [], [], []
        goal_colors, goal_depths, owners, states = [], [], [], []
        self.metadata = None
        sources = set()
        for i in range(n):
            ep = episodes[i]
            self.metadata = self.metadata or ep.metadata
            sources.add(source_of(ep.metadata))
            steps = len(ep.pick)
            colors.append(ep.color[:steps])
            depths.append(ep.depth[:steps])
            picks.append(ep.pick)
            places.append(ep.place)
            owners.append(np.full(steps, i))
            states.append(ep.state[:steps] if ep.has_state else None)
            if ep.has_goal:
                goal_colors.append(ep.goal_color)
                goal_depths.append(ep.goal_depth)
        if goal_colors and len(goal_colors) != n:
            raise ValueError(f"{path}: {len(goal_colors)} of the first {n} episodes have a goal image; "
                             "a dataset is goal-conditioned in all its episodes or in none")
        #: goal-conditioned datasets: the goal image of every sample's episode (else None)
        self.has_goal = bool(goal_colors)
        self.goal_color = torch.from_numpy(np.stack(goal_colors)) if goal_colors else None  # (E, H, W, 3)
        self.goal_depth = torch.from_numpy(np.stack(goal_depths).astype(np.float32)) if goal_colors else None
        #: the ground-truth state of every sample, when all used episodes store it (else None)
        self.has_state = all(st is not None for st in states)
        #: how many of the used episodes lack a stored state (GT-state training names it)
        self.episodes_without_state = sum(st is None for st in states)
        if self.has_state and len({st.shape[1] for st in states}) > 1:
            raise ValueError(f"{path}: the episodes' ground-truth states have different slot counts "
                             f"{sorted({st.shape[1] for st in states})} (made by different etn versions?)")
        self.state = np.concatenate(states).astype(np.float32) if self.has_state else None  # (N, S, 8)
        self._episode_of = np.concatenate(owners)
        self.n_episodes = n
        self.sources = sorted(sources)
        self.from_simulator = self.sources == [SIMULATOR_SOURCE]
        self.color = torch.from_numpy(np.concatenate(colors))  # (N, H, W, 3) uint8
        self.depth = torch.from_numpy(np.concatenate(depths).astype(np.float32))  # (N, H, W)
        self.pick = np.concatenate(picks).astype(np.float64)  # (N, 3) world x, y, theta
        self.place = np.concatenate(places).astype(np.float64)
        self.augment = augment
        self._fills: dict[int, list[float]] = {}  # background_fill per sample, computed once
        self.bounds = np.asarray(self.metadata.get("bounds", geometry.BOUNDS), dtype=np.float64)
        self.pixel_size = float(self.metadata.get("pixel_size", geometry.PIXEL_SIZE))

    def __len__(self) -> int:
        return len(self.pick)

    def _pixel(self, xy) -> tuple[int, int]:
        return geometry.world_to_pixel(xy, self.bounds, self.pixel_size)

    def sample(self, index: int, rng: np.random.Generator, images: bool = True) -> dict:
        """Sample ``index``, augmented with a fresh random SE(2) transform if enabled; without
        its images (and with the same poses and state) when ``images`` is False."""
        color, depth = self.color[index], self.depth[index]
        goal = None
        if self.has_goal and images:
            e = int(self._episode_of[index])
            goal = (self.goal_color[e], self.goal_depth[e])
        pick_uv, place_uv = self._pixel(self.pick[index][:2]), self._pixel(self.place[index][:2])
        pick_xy, place_xy = tuple(self.pick[index][:2]), tuple(self.place[index][:2])
        pick_theta, place_theta = float(self.pick[index][2]), float(self.place[index][2])
        state = None if self.state is None else self.state[index]
        if self.augment:
            h, w = depth.shape
            t = random_transform((h, w), [pick_uv, place_uv], rng)
            if images:
                # the goal image turns and shifts with the scene (o_t and o_g in one frame)
                planes = [color.permute(2, 0, 1).float(), depth[None]]
                if goal is not None:
                    planes += [goal[0].permute(2, 0, 1).float(), goal[1][None]]
                if index not in self._fills:  # the same every time the sample is drawn
                    self._fills[index] = background_fill(color) + ([] if goal is None else background_fill(goal[0]))
                image = t.warp(torch.cat(planes, dim=0), fill=self._fills[index])
                color = image[:3].round().clamp(0, 255).to(torch.uint8).permute(1, 2, 0)
                depth = image[3]
                if goal is not None:
                    goal = (image[4:7].round().clamp(0, 255).to(torch.uint8).permute(1, 2, 0), image[7])
            pick_uv = tuple(int(round(c)) for c in t.apply_to_pixel(pick_uv))
            place_uv = tuple(int(round(c)) for c in t.apply_to_pixel(place_uv))
            pick_xy = t.apply_to_world(pick_xy, self.bounds, self.pixel_size)
            place_xy = t.apply_to_world(place_xy, self.bounds, self.pixel_size)
            if state is not None:
                state = transform_state(state, t, self.bounds, self.pixel_size)
            pick_theta = geometry.wrap_angle(pick_theta + t.world_yaw)
            place_theta = geometry.wrap_angle(place_theta + t.world_yaw)
        return {
            **({"color": color, "depth": depth} if images else {}),
            **({} if goal is None else {"goal_color": goal[0], "goal_depth": goal[1]}),
            **({} if state is None else {"state": torch.from_numpy(np.array(state, dtype=np.float32))}),
            "pick_uv": torch.tensor(pick_uv, dtype=torch.long),
            "place_uv": torch.tensor(place_uv, dtype=torch.long),
            "pick_xy": torch.tensor(pick_xy, dtype=torch.float32),
            "place_xy": torch.tensor(place_xy, dtype=torch.float32),
            "pick_theta": torch.tensor(pick_theta, dtype=torch.float32),
            "place_theta": torch.tensor(place_theta, dtype=torch.float32),
        }

    def batch(self, batch_size: int, rng: np.random.Generator, part: tuple[int, int] = (0, 1),
              images: bool = True) -> dict:
        """Part ``part = (r, n)`` of a batch of ``batch_size`` samples drawn uniformly with replacement
        (without images when ``images`` is False: the same draws, transforms, poses and states).

        ``rng`` draws every sample's index and the seed of its own augmentation generator,
        for the whole batch, whatever the part: the r-th of n equal parts (what data-parallel
        rank r of n trains on) is exactly samples ``r*b .. r*b+b-1`` (``b = batch_size / n``)
        of the whole batch (``part=(0, 1)``, the default), and ``rng`` ends in the same state
        in every part. So the batches of a run do not depend on how many processes share
        them, and each process augments only its own samples.

        Raises:
            ValueError: ``batch_size`` is not a multiple of n, or r is not in [0, n).
        """
        rank, parts = int(part[0]), int(part[1])
        if parts < 1 or not 0 <= rank < parts:
            raise ValueError(f"batch part must be (rank, parts) with 0 <= rank < parts, got {part}")
        if batch_size % parts:
            raise ValueError(f"a batch of {batch_size} samples does not split into {parts} equal parts "
                             f"(one per process): use a batch size that is a multiple of {parts}")
        indices = rng.integers(0, len(self), size=batch_size)
        seeds = rng.integers(0, np.iinfo(np.int64).max, size=batch_size)
        b = batch_size // parts
        samples = [self.sample(int(indices[j]), np.random.default_rng(int(seeds[j])), images)
                   for j in range(rank * b, (rank + 1) * b)]
        return {key: torch.stack([s[key] for s in samples]) for key in samples[0]}
