"""Write demonstrations made anywhere (a real robot, another simulator, a teleoperation log)
into an etn dataset folder, checked on the way in.

::

    import etn.data

    with etn.data.EpisodeWriter("data/my-demos", task="block-insertion", source="ur5-teleop") as writer:
        for demo in my_demos:
            for color, depth, pick, place in demo:          # one step: the observation, then the action
                writer.add(color, depth, pick, place)
            writer.end_episode()                          # one episode file per demonstration

The folder is an ordinary etn dataset (``etn.data.episodes``: one ``{index:06d}-seed{seed}.npz``
per episode), so ``etn train --data``, ``DemoDataset``, ``etn show`` and ``etn doctor`` read it.
docs/DATA.md describes the format.

What each step must be (the observation and action conventions of ``etn.geometry``):

* ``color``: uint8 (H, W, 3), 0-255; ``depth``: float (H, W), heights above the table top in
  metres (stored as float32), finite, each in [``geometry.MIN_HEIGHT``, z-max +
  ``geometry.HEIGHT_MARGIN``]. (H, W) = ``geometry.heightmap_shape(bounds, pixel_size)``:
  (320, 160) for etn's workspace; rows run along world y, columns along world x.
* ``pick``, ``place``: world (x, y, theta), metres and radians; finite, (x, y) inside the
  bounds' x and y ranges (so inside the heightmap), |theta| <= 2 pi.
* ``reward``: a finite number, or ``None`` when not recorded (stored as NaN).

Anything else is a :class:`InvalidEpisode` (a ``DatasetError``, so a ``ValueError``) that names
the episode, the step and the problem, raised before anything of that episode is written.

Provenance: every episode's metadata holds ``source`` (``"imported"`` unless the writer is given
another name; ``"oracle"`` is reserved for ``etn demos``), so ``etn train`` can tell data from
etn's simulator from data made elsewhere (``etn.data.episodes.source_of``).

Safety: the writer holds the folder's lock (``etn.io.folder_lock``) from construction to
``close()``; each episode file is written atomically; a ``with`` block that raises removes the
episodes it wrote (and the folder, if the writer created it), so a failed import leaves the
folder as it was. A folder that already holds episodes is appended to if they have the same
task, split, source and workspace, and refused otherwise.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
from pathlib import Path

import numpy as np

from etn import geometry
from etn.data.episodes import (
    LEDGER_NAME,
    META_KEYS,
    SIMULATOR_SOURCE,
    DatasetError,
    Episode,
    EpisodeDir,
    clean_temp_files,
    episode_filename,
    save_episode,
    source_of,
)
from etn.io import LOCK_NAME, folder_lock

__all__ = ["IMPORTED_SOURCE", "EpisodeWriter", "InvalidEpisode"]

#: The default ``source`` of episodes written by :class:`EpisodeWriter`.
IMPORTED_SOURCE = "imported"
#: Task, split and source names: letters, digits, ``.``, ``_`` and ``-``.
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
#: Metadata keys the writer sets itself (a caller's ``meta`` may not).
_RESERVED_META = frozenset(META_KEYS) | {"source"}


class InvalidEpisode(DatasetError):
    """An episode given to :class:`EpisodeWriter` is invalid; nothing of it was written.

    ``path`` is the dataset folder, ``index`` the file index the episode would have had,
    ``detail`` the problem with its step (``"step 2: 'depth' has 3 NaN or infinite values"``),
    which an importer can attach to its own source file instead.
    """

    def __init__(self, folder: os.PathLike | str, index: int, detail: str):
        self.index = int(index)
        self.detail = detail
        super().__init__(folder, f"episode {index}: {detail}")


def _name(value, what: str) -> str:
    if not isinstance(value, str) or not _NAME_RE.match(value):
        raise ValueError(f"{what} must be a name of letters, digits, '.', '_' or '-', got {value!r}")
    return value


class EpisodeWriter:
    """Writes validated episodes into the dataset folder ``folder`` (created if missing).

    Args:
        folder: the dataset folder; one task, one split, one source.
        task: the task name stored with every episode. ``etn train TASK`` needs one of etn's
            task names (``etn tasks``): the task decides the end effector and the scenes of
            its periodic validation.
        split: ``"train"`` (default) or another split name (``"test"``).
        source: where the demonstrations come from (default ``"imported"``); stored as
            ``meta["source"]``. ``"oracle"`` is reserved for ``etn demos``.
        renderer: what made the heightmaps (a camera, a projection script), stored as
            ``meta["renderer"]``.
        bounds: the workspace ``[[x0, x1], [y0, y1], [z0, z1]]`` in metres (default
            ``geometry.BOUNDS``) and ``pixel_size`` the cell edge in metres (default
            ``geometry.PIXEL_SIZE``): they set (H, W), and the x/y extents must be whole
            numbers of cells. ``etn train`` and the policy use etn's own workspace, so only
            those defaults can be trained on today.

    Raises:
        ValueError: a bad name, bounds or pixel size.
        DatasetError: ``folder`` is a file, holds an ``etn demos`` dataset, foreign files, or
            episodes of another task, split, source or workspace.
        etn.io.FolderLocked: another process writes to ``folder``.
    """

    def __init__(self, folder: os.PathLike | str, task: str, split: str = "train", *,
                 source: str = IMPORTED_SOURCE, renderer: str = "unknown",
                 bounds=geometry.BOUNDS, pixel_size: float = geometry.PIXEL_SIZE):
        self.folder = Path(folder)
        self.task = _name(task, "task")
        self.split = _name(split, "split")
        self.source = _name(source, "source")
        if self.source == SIMULATOR_SOURCE:
            raise ValueError(f"source {SIMULATOR_SOURCE!r} is reserved for `etn demos` (demonstrations made in "
                             f"etn's simulator); name where these come from, e.g. 'ur5-teleop'")
        if not isinstance(renderer, str):
            raise ValueError(f"renderer must be a str, got {type(renderer).__name__}")
        self.renderer = renderer
        bounds = geometry.as_bounds(bounds, "bounds")
        pixel_size = geometry.as_pixel_size(pixel_size, "pixel_size")
        # etn's exact constants when they agree to float32 precision (as `etn demos` stores them)
        self.bounds = geometry.BOUNDS.copy() if np.allclose(bounds, geometry.BOUNDS, rtol=0, atol=1e-6) else bounds
        self.pixel_size = geometry.PIXEL_SIZE if abs(pixel_size - geometry.PIXEL_SIZE) < 1e-9 else pixel_size
        #: (H, W) of every heightmap.
        self.shape = geometry.check_grid(self.bounds, self.pixel_size, "bounds")
        if self.folder.exists() and not self.folder.is_dir():
            raise DatasetError(self.folder, "not a folder")
        self._created = not self.folder.exists()
        self._written: list[Path] = []
        self._steps: list[tuple] = []
        self._closed = False
        self._lock = contextlib.ExitStack()
        self.folder.mkdir(parents=True, exist_ok=True)
        try:
            self._lock.enter_context(folder_lock(self.folder, "episode writer"))
            clean_temp_files(self.folder)
            self._index, self._seeds = self._check_folder()
        except BaseException:
            self._lock.close()
            self._closed = True
            self._remove_created_folder()
            raise

    def _check_folder(self) -> tuple[int, set[int]]:
        """(next file index, seeds in use) of the locked folder, after checking it can take our episodes."""
        if (self.folder / LEDGER_NAME).exists():
            raise DatasetError(self.folder, "holds an `etn demos` dataset (ledger.json); write these "
                                            "demonstrations to another folder")
        existing = EpisodeDir(self.folder, task=self.task, split=self.split)
        for i, path in enumerate(existing.paths()):
            meta = existing.meta(i)
            if source_of(meta) != self.source:
                raise DatasetError(path, f"source is {source_of(meta)!r}, this writer's is {self.source!r}; "
                                         f"a dataset folder holds one source")
            if not (np.allclose(meta["bounds"], self.bounds, rtol=0, atol=1e-9)
                    and math.isclose(meta["pixel_size"], self.pixel_size, rel_tol=1e-9)):
                raise DatasetError(path, f"workspace {meta['bounds']} at {meta['pixel_size']} m differs from "
                                         f"this writer's {self.bounds.tolist()} at {self.pixel_size} m")
        return existing.next_index(), set(existing.seeds())

    # ------------------------------------------------------------------ writing
    def add(self, color, depth, pick, place, reward: float | None = None) -> None:
        """Append one step to the current episode: the observation, then the action taken from it.

        ``color`` uint8 (H, W, 3); ``depth`` float (H, W) heights above the table in metres;
        ``pick``/``place`` world (x, y, theta) in metres and radians; ``reward`` a number or
        ``None`` (not recorded). Checked now (:class:`InvalidEpisode` naming the step); the
        episode is written by :meth:`end_episode`.
        """
        self._check_open()
        t = len(self._steps)
        try:
            step = (*self._observation(color, depth), self._pose(pick, "pick"), self._pose(place, "place"),
                    self._reward(reward))
        except ValueError as err:
            raise InvalidEpisode(self.folder, self._index, f"step {t}: {err}") from None
        self._steps.append(step)

    def end_episode(self, final_color=None, final_depth=None, *, seed: int | None = None,
                    meta: dict | None = None) -> Path:
        """Write the steps added since the last episode as one episode file; returns its path.

        ``final_color``/``final_depth``: the observation after the last action, if recorded
        (both or neither). ``seed``: a number >= 0 unique in the folder (default: one past the
        highest in use). ``meta``: extra JSON-serialisable metadata stored with the episode.
        """
        self._check_open()
        if not self._steps:
            raise ValueError(f"{self.folder}: end_episode() without any add() since the last episode")
        colors, depths, picks, places, rewards = (list(x) for x in zip(*self._steps))
        if (final_color is None) != (final_depth is None):
            raise InvalidEpisode(self.folder, self._index, "final observation: give both final_color and "
                                                           "final_depth, or neither")
        if final_color is not None:
            try:
                color, depth = self._observation(final_color, final_depth)
            except ValueError as err:
                raise InvalidEpisode(self.folder, self._index, f"final observation: {err}") from None
            colors.append(color)
            depths.append(depth)
        path = self._write(np.stack(colors), np.stack(depths), np.stack(picks), np.stack(places),
                           np.asarray(rewards, dtype=np.float32), seed, meta)
        self._steps = []
        return path

    def add_episode(self, color, depth, pick, place, reward=None, *, seed: int | None = None,
                    meta: dict | None = None) -> Path:
        """Check and write a whole episode of T steps at once; returns its path.

        ``color`` uint8 (T, H, W, 3) and ``depth`` float (T, H, W), or T + 1 of each with the
        final observation; ``pick``/``place`` (T, 3) world (x, y, theta); ``reward`` (T,) or
        ``None``. ``seed``, ``meta``: as for :meth:`end_episode`.
        """
        self._check_open()
        if self._steps:
            raise ValueError(f"{self.folder}: {len(self._steps)} steps added with add() are pending; "
                             f"call end_episode() before add_episode()")
        try:
            arrays = self._episode_arrays(color, depth, pick, place, reward)
        except ValueError as err:
            raise InvalidEpisode(self.folder, self._index, str(err)) from None
        return self._write(*arrays, seed, meta)

    def _episode_arrays(self, color, depth, pick, place, reward):
        picks, places = (self._poses(a, name) for a, name in ((pick, "pick"), (place, "place")))
        if picks.shape != places.shape:
            raise ValueError(f"pick {picks.shape} and place {places.shape} must have the same shape (T, 3)")
        t = len(picks)
        if t == 0:
            raise ValueError("an episode needs at least one step (pick and place are empty)")
        color, depth = np.asarray(color), np.asarray(depth)
        h, w = self.shape
        if color.ndim != 4 or depth.ndim != 3:
            raise ValueError(f"color must be (T, {h}, {w}, 3) and depth (T, {h}, {w}) for a whole episode, "
                             f"got {color.shape} and {depth.shape}")
        n = color.shape[0]
        if n != depth.shape[0] or n not in (t, t + 1):
            raise ValueError(f"{t} actions need {t} observations (or {t + 1} with the final one), got color {n}, "
                             f"depth {depth.shape[0]}")
        colors, depths = [], []
        for s in range(n):
            try:
                c, d = self._observation(color[s], depth[s])
            except ValueError as err:
                raise ValueError(f"{'final observation' if s == t else f'step {s}'}: {err}") from None
            colors.append(c)
            depths.append(d)
        for s in range(t):
            for name, poses in (("pick", picks), ("place", places)):
                try:
                    self._pose(poses[s], name)
                except ValueError as err:
                    raise ValueError(f"step {s}: {err}") from None
        if reward is None:
            rewards = np.full(t, np.nan, dtype=np.float32)
        else:
            r = np.asarray(reward)
            if r.shape != (t,):
                raise ValueError(f"reward must have shape ({t},) (one per step), got {r.shape}")
            rewards = np.empty(t, dtype=np.float32)
            for s in range(t):
                try:
                    rewards[s] = self._reward(r[s])
                except ValueError as err:
                    raise ValueError(f"step {s}: {err}") from None
        return np.stack(colors), np.stack(depths), picks, places, rewards

    def _write(self, color, depth, pick, place, rewards, seed, meta) -> Path:
        index = self._index
        if seed is None:
            seed = max(self._seeds, default=-1) + 1
        elif isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise InvalidEpisode(self.folder, index, f"seed must be an int >= 0, got {seed!r}")
        seed = int(seed)
        if seed in self._seeds:
            raise InvalidEpisode(self.folder, index, f"seed {seed} is already used in the folder")
        extra = self._meta(meta, index)
        ep = Episode(color=color, depth=depth, pick=pick, place=place, rewards=rewards, seed=seed, task=self.task,
                     split=self.split, bounds=self.bounds, pixel_size=self.pixel_size, renderer=self.renderer,
                     extra={**extra, "source": self.source})
        path = save_episode(self.folder / episode_filename(index, seed), ep)
        self._written.append(path)
        self._seeds.add(seed)
        self._index += 1
        return path

    def _meta(self, meta, index: int) -> dict:
        if meta is None:
            return {}
        if not isinstance(meta, dict):
            raise InvalidEpisode(self.folder, index, f"meta must be a dict, got {type(meta).__name__}")
        reserved = sorted(set(meta) & _RESERVED_META)
        if reserved:
            raise InvalidEpisode(self.folder, index, f"meta keys {reserved} are set by the writer")
        try:
            return json.loads(json.dumps(meta, allow_nan=False))
        except (TypeError, ValueError) as err:
            raise InvalidEpisode(self.folder, index, f"meta is not JSON-serialisable: {err}") from None

    # ------------------------------------------------------------------ checks (ValueError: the problem)
    def _observation(self, color, depth) -> tuple[np.ndarray, np.ndarray]:
        """(color uint8, depth float32) copies of one valid observation."""
        color, depth = np.asarray(color), np.asarray(depth)
        h, w = self.shape
        if color.shape != (h, w, 3):
            hint = ""
            if color.shape[:2] == (w, h):
                hint = " (transposed? rows run along world y, columns along world x)"
            elif color.shape[:2] == (h, w):
                hint = " (3 channels: RGB)"
            raise ValueError(f"'color' must have shape {(h, w, 3)}, got {color.shape}{hint}")
        if color.dtype != np.uint8:
            hint = ""
            if np.issubdtype(color.dtype, np.floating) and np.all(np.isfinite(color)) and color.max() <= 1.0:
                hint = "; these look like 0-1 floats: use (255 * color).round().astype(np.uint8)"
            raise ValueError(f"'color' must be uint8 (0-255), got {color.dtype}{hint}")
        if depth.shape != (h, w):
            hint = " (transposed? rows run along world y, columns along world x)" if depth.shape == (w, h) else ""
            raise ValueError(f"'depth' must have shape {(h, w)}, got {depth.shape}{hint}")
        if not np.issubdtype(depth.dtype, np.floating):
            raise ValueError(f"'depth' must be float heights above the table in metres, got {depth.dtype} "
                             f"(a raw depth image? see docs/DATA.md for making heightmaps)")
        bad = int(np.sum(~np.isfinite(depth)))
        if bad:
            raise ValueError(f"'depth' has {bad} NaN or infinite values (fill the cells the camera did not see)")
        geometry.check_heights(depth, float(self.bounds[2, 1]), "'depth'")
        return np.array(color, dtype=np.uint8, copy=True), np.array(depth, dtype=np.float32, copy=True)

    def _pose(self, value, what: str) -> np.ndarray:
        """One valid (x, y, theta) as a float64 (3,) array."""
        try:
            if isinstance(value, (str, bytes)):
                raise TypeError
            pose = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{what} must be 3 numbers (x, y, theta), got {value!r}") from None
        if pose.shape != (3,):
            raise ValueError(f"{what} must be 3 numbers (x, y, theta), got shape {pose.shape}")
        if not np.all(np.isfinite(pose)):
            raise ValueError(f"{what} {pose.tolist()} is not finite")
        x, y, theta = (float(a) for a in pose)
        u, v = geometry.world_to_pixel((x, y), self.bounds, self.pixel_size)
        h, w = self.shape
        if not (0 <= u < h and 0 <= v < w):
            (x0, x1), (y0, y1) = self.bounds[0], self.bounds[1]
            hint = "; actions are world metres, not millimetres or pixels" if max(abs(x), abs(y)) > 10 else ""
            raise ValueError(f"{what} (x, y) = ({x:.4g}, {y:.4g}) m is outside the workspace x [{x0:g}, {x1:g}), "
                             f"y [{y0:g}, {y1:g}) m{hint}")
        if abs(theta) > 2 * math.pi + 1e-9:
            raise ValueError(f"{what} theta {theta:.4g} is not within [-2 pi, 2 pi]: angles are radians, not degrees")
        return pose

    def _poses(self, value, what: str) -> np.ndarray:
        """(T, 3) float64 poses of a whole episode (each checked by ``_episode_arrays``)."""
        try:
            if isinstance(value, (str, bytes)):
                raise TypeError
            poses = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{what} must be a (T, 3) array of (x, y, theta), got {type(value).__name__}") from None
        if poses.ndim != 2 or poses.shape[1] != 3:
            raise ValueError(f"{what} must have shape (T, 3) (x, y, theta per step), got {poses.shape}")
        return poses

    @staticmethod
    def _reward(value) -> float:
        if value is None:
            return math.nan
        try:
            if isinstance(value, (str, bytes)) or np.ndim(value) != 0:
                raise TypeError
            r = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"reward must be a number or None, got {value!r}") from None
        if not math.isfinite(r):
            raise ValueError(f"reward {r} is not finite (use None for a reward that was not recorded)")
        return r

    # ------------------------------------------------------------------ lifetime
    @property
    def paths(self) -> list[Path]:
        """The episode files this writer wrote, in order."""
        return list(self._written)

    @property
    def episodes(self) -> int:
        """Number of episodes this writer wrote."""
        return len(self._written)

    @property
    def pending_steps(self) -> int:
        """Steps added with :meth:`add` that :meth:`end_episode` has not written yet."""
        return len(self._steps)

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"{self.folder}: the episode writer is closed")

    def close(self) -> None:
        """Write the pending steps (if any) as a last episode, then release the folder's lock."""
        if self._closed:
            return
        try:
            if self._steps:
                self.end_episode()
        finally:
            self._lock.close()
            self._closed = True

    def abort(self) -> None:
        """Drop the pending steps, delete the episodes this writer wrote (and the folder, if the
        writer created it), and release the lock: the folder is left as the writer found it."""
        if self._closed:
            return
        self._steps = []
        try:
            for path in reversed(self._written):
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()
            self._written = []
        finally:
            self._lock.close()
            self._closed = True
        self._remove_created_folder()

    def _remove_created_folder(self) -> None:
        if not self._created:
            return
        with contextlib.suppress(OSError):
            (self.folder / LOCK_NAME).unlink(missing_ok=True)
            self.folder.rmdir()  # only if empty

    def __enter__(self) -> EpisodeWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def __repr__(self) -> str:
        state = "closed" if self._closed else "open"
        return (f"EpisodeWriter({str(self.folder)!r}, task={self.task!r}, split={self.split!r}, "
                f"source={self.source!r}, written={self.episodes}, {state})")
