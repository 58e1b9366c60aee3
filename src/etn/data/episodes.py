"""The on-disk format of demonstrations: one lossless ``.npz`` file per episode.

Dataset folder
--------------
A dataset is a folder of episode files for ONE task and ONE split::

    demos/block-insertion-train/
        000000-seed0.npz
        000001-seed2.npz
        000002-seed6.npz      # seed 4 was tried and failed (reward <= 0.99), so it is missing
        ledger.json           # written by the generator: task, split, next seed, failed seeds

Episode files are named ``{index:06d}-seed{seed}.npz``. Episode ``i`` of the
folder is the i-th file in that order (sorted by index). The generator writes
indices 0, 1, 2, ... in seed order, so the names sort like the seeds.

Names starting with ``.`` are ignored: writers go through ``etn.io``'s atomic
writer, which creates a hidden ``.<name>.*.tmp`` next to the final file and
``os.replace``-s it into place, so a killed writer leaves at most a hidden temp
file (never a partial episode), which :func:`clean_temp_files` removes. Any
other file in the folder (a ``.txt``, a stray ``.npz``, a sub-folder) is a
:class:`DatasetError` naming it.

Episode file (``np.savez_compressed``, loaded with ``allow_pickle=False``)
-------------------------------------------------------------------------
=========  =======================  ==============================================
key        dtype, shape             meaning
=========  =======================  ==============================================
color      uint8 (N, 320, 160, 3)   colour heightmaps: the observation before each
                                    action, then (if recorded) the final observation
depth      float32 (N, 320, 160)    heights above the table in metres (same steps)
pick       float64 (T, 3)           world (x, y, theta) of each pick
place      float64 (T, 3)           world (x, y, theta) of each place
rewards    float32 (T,)             reward returned by each step (NaN: not recorded)
seed       int64 ()                 the seed passed to ``reset`` (imported episodes:
                                    a number unique in the folder)
meta       str ()                   JSON object, see below
goal_color uint8 (320, 160, 3)      goal-conditioned tasks only: the goal image o_g
goal_depth float32 (320, 160)       (fixed for the episode; format version 2)
state      float32 (N, S, 8)        optional (format version 3): the ground-truth
                                    state (``etn.state``) at every observation, what
                                    the GT-state agents train on; ``etn demos`` stores
                                    it for every task with a state layout
=========  =======================  ==============================================

N is T + 1 when the final observation (after the last action) was recorded, as in
every ``etn demos`` episode, or T when it was not (demonstrations imported from
elsewhere often lack it; ``Episode.has_final_obs``). Training uses observations
0..T-1 only.

``meta`` holds: ``format_version`` (``FORMAT_VERSION``), ``task``, ``split``,
``seed``, ``bounds`` (3x2 list, metres), ``pixel_size`` (metres),
``renderer``, ``etn_version``, ``total_reward`` (sum of ``rewards``),
``n_steps`` (T), and any extra keys a writer adds (``Episode.extra``), among them
``source``: where the demonstrations come from (:func:`source_of`): ``"oracle"``
(``SIMULATOR_SOURCE``) for ``etn demos`` in etn's simulator, the
``EpisodeWriter``'s ``source`` (``"imported"`` by default) for everything else.

Observation ``t`` in an :class:`Episode` (``ep.obs(t)``) is the same dict the
environment returns: ``{"color", "depth", "pixel_size", "bounds"}`` (with ``goal`` and
``state`` when stored, as the policies take them); action
``t`` (``ep.action(t)``) is ``{"pick": (x, y, theta), "place": (x, y, theta)}``.
docs/DATA.md describes the format for people bringing their own demonstrations.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import zipfile
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from etn.geometry import BOUNDS, PIXEL_SIZE
from etn.io import atomic_write_npz, clean_temp_files  # clean_temp_files: part of this module's API

__all__ = [
    "FORMAT_VERSION",
    "DatasetError",
    "Episode",
    "EpisodeDir",
    "save_episode",
    "load_episode",
    "episode_filename",
    "parse_filename",
    "clean_temp_files",
    "etn_version",
    "SIMULATOR_SOURCE",
    "source_of",
]

#: Bumped whenever the file layout changes (2: optional goal images, 3: optional ground-truth
#: states); older versions still read.
FORMAT_VERSION = 3
READABLE_VERSIONS = (1, 2, 3)
#: Arrays every episode file holds; goal-conditioned episodes also hold ``GOAL_KEYS``, and
#: episodes with ground-truth states ``STATE_KEY``.
KEYS = frozenset({"color", "depth", "pick", "place", "rewards", "seed", "meta"})
GOAL_KEYS = frozenset({"goal_color", "goal_depth"})
STATE_KEY = "state"
#: Keys ``meta`` must hold.
META_KEYS = ("format_version", "task", "split", "seed", "bounds", "pixel_size", "renderer",
             "etn_version", "total_reward", "n_steps")

#: ``meta["source"]`` of the episodes ``etn demos`` makes: the oracle in etn's own simulator.
SIMULATOR_SOURCE = "oracle"

_NAME_RE = re.compile(r"^(\d{6,})-seed(\d+)\.npz$")
#: Files in a dataset folder that are not episodes but belong there.
LEDGER_NAME = "ledger.json"
_KNOWN_NAMES = frozenset({LEDGER_NAME})


class DatasetError(ValueError):
    """A dataset folder or episode file is unreadable, foreign or inconsistent.

    ``path`` is the offending file (or folder); the message names it too.
    """

    def __init__(self, path: os.PathLike | str, problem: str):
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


def etn_version() -> str:
    """The etn version stored with every episode and ledger.

    Read from the installed package's metadata (``importlib.metadata.version("etn")``);
    from a source tree that was never installed (no metadata), ``etn.__version__``.
    """
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("etn")
    except PackageNotFoundError:
        from etn import __version__

        return __version__


def source_of(meta: dict) -> str:
    """Where an episode's demonstrations come from, by its metadata (``Episode.meta()``).

    ``SIMULATOR_SOURCE`` (``"oracle"``) for ``etn demos`` in etn's simulator, anything else
    (``EpisodeWriter``'s ``source``, ``"imported"`` by default) for demonstrations made
    elsewhere. Episodes without the key predate it, when only ``etn demos`` wrote datasets.
    """
    return str(meta.get("source", SIMULATOR_SOURCE))


def episode_filename(index: int, seed: int) -> str:
    """``000012-seed24.npz`` for episode index 12 of seed 24."""
    if index < 0 or seed < 0:
        raise ValueError(f"index and seed must be >= 0, got {index}, {seed}")
    return f"{int(index):06d}-seed{int(seed)}.npz"


def parse_filename(name: str) -> tuple[int, int] | None:
    """``(index, seed)`` of an episode file name, or ``None`` if it is not one."""
    m = _NAME_RE.match(name)
    if m is None:
        return None
    return int(m.group(1)), int(m.group(2))


# --------------------------------------------------------------------------- episode
@dataclasses.dataclass
class Episode:
    """One demonstration: T actions and the T+1 observations around them (or T, see below).

    ``color[t]``/``depth[t]`` is the observation the action ``pick[t]``,
    ``place[t]`` was chosen from; ``rewards[t]`` is what that step returned (NaN if
    not recorded); index T, if present, is the final observation (``has_final_obs``).
    """

    color: np.ndarray  # uint8 (N, H, W, 3), N = T + 1 or T
    depth: np.ndarray  # float32 (N, H, W)
    pick: np.ndarray  # float64 (T, 3)
    place: np.ndarray  # float64 (T, 3)
    rewards: np.ndarray  # float32 (T,)
    seed: int
    task: str
    split: str
    bounds: np.ndarray = dataclasses.field(default_factory=lambda: BOUNDS.copy())
    pixel_size: float = PIXEL_SIZE
    renderer: str = "unknown"
    etn_version: str = dataclasses.field(default_factory=etn_version)
    format_version: int = FORMAT_VERSION
    extra: dict = dataclasses.field(default_factory=dict)
    goal_color: np.ndarray | None = None  # uint8 (H, W, 3), goal-conditioned tasks only
    goal_depth: np.ndarray | None = None  # float32 (H, W)
    state: np.ndarray | None = None  # float32 (N, S, 8), the ground-truth state (etn.state) per observation

    def __post_init__(self) -> None:
        self.color = np.asarray(self.color)
        if self.goal_color is not None:
            self.goal_color, self.goal_depth = np.asarray(self.goal_color), np.asarray(self.goal_depth)
        self.depth = np.asarray(self.depth)
        if self.state is not None:
            self.state = np.asarray(self.state)
        self.pick = np.asarray(self.pick, dtype=np.float64).reshape(-1, 3)
        self.place = np.asarray(self.place, dtype=np.float64).reshape(-1, 3)
        self.rewards = np.asarray(self.rewards, dtype=np.float32).reshape(-1)
        self.bounds = np.asarray(self.bounds, dtype=np.float64)
        self.seed = int(self.seed)
        self.pixel_size = float(self.pixel_size)

    # -- derived
    @property
    def n_steps(self) -> int:
        """Number of actions T."""
        return int(self.pick.shape[0])

    @property
    def n_obs(self) -> int:
        """Number of observations: T + 1 with the final observation, T without."""
        return int(self.color.shape[0]) if self.color.ndim else 0

    @property
    def has_final_obs(self) -> bool:
        """True if the observation after the last action was recorded (index T)."""
        return self.n_obs == self.n_steps + 1

    def __len__(self) -> int:
        return self.n_steps

    @property
    def total_reward(self) -> float:
        return float(np.sum(self.rewards, dtype=np.float64))

    @property
    def has_goal(self) -> bool:
        """True for goal-conditioned episodes (a goal image is stored)."""
        return self.goal_color is not None

    @property
    def has_state(self) -> bool:
        """True when the ground-truth state of every observation is stored (format 3)."""
        return self.state is not None

    def obs(self, t: int) -> dict:
        """Observation ``t`` (0..n_obs-1) as a policy takes it: the environment's observation,
        with ``goal`` (the goal image) and ``state`` (the ground-truth state) when stored."""
        obs = {"color": self.color[t], "depth": self.depth[t], "pixel_size": self.pixel_size, "bounds": self.bounds}
        if self.has_goal:
            obs["goal"] = {"color": self.goal_color, "depth": self.goal_depth}
        if self.has_state:
            obs["state"] = self.state[t]
        return obs

    def action(self, t: int) -> dict:
        """Action ``t`` (0..T-1) as ``{"pick": (x, y, theta), "place": (x, y, theta)}``."""
        return {"pick": tuple(float(a) for a in self.pick[t]),
                "place": tuple(float(a) for a in self.place[t])}

    def meta(self) -> dict:
        """The JSON metadata stored with the episode."""
        meta = dict(self.extra)
        meta.update(
            format_version=int(self.format_version), task=str(self.task), split=str(self.split),
            seed=self.seed, bounds=self.bounds.tolist(), pixel_size=self.pixel_size,
            renderer=str(self.renderer), etn_version=str(self.etn_version),
            total_reward=self.total_reward, n_steps=self.n_steps,
        )
        return meta

    @property
    def metadata(self) -> dict:
        """Alias of :meth:`meta` (the stored JSON metadata as a dict)."""
        return self.meta()

    def validate(self) -> None:
        """Raise ``ValueError`` if shapes or dtypes are inconsistent."""
        t = self.n_steps
        problems = []
        if self.color.dtype != np.uint8 or self.color.ndim != 4 or self.color.shape[-1] != 3:
            problems.append(f"color must be uint8 (T+1, H, W, 3), got {self.color.dtype} {self.color.shape}")
        if self.depth.dtype != np.float32 or self.depth.ndim != 3:
            problems.append(f"depth must be float32 (T+1, H, W), got {self.depth.dtype} {self.depth.shape}")
        if not problems:
            n_color, n_depth = self.color.shape[0], self.depth.shape[0]
            if n_color != n_depth or n_color not in (t, t + 1) or n_color == 0:
                problems.append(f"{t} actions need {t + 1} observations (or {t} without the final one), "
                                f"got color {n_color}, depth {n_depth}")
            if self.color.shape[1:3] != self.depth.shape[1:3]:
                problems.append(f"color {self.color.shape[1:3]} and depth {self.depth.shape[1:3]} differ in size")
        if self.place.shape != self.pick.shape:
            problems.append(f"pick {self.pick.shape} and place {self.place.shape} differ")
        if self.rewards.shape != (t,):
            problems.append(f"rewards must have shape ({t},), got {self.rewards.shape}")
        if self.bounds.shape != (3, 2):
            problems.append(f"bounds must have shape (3, 2), got {self.bounds.shape}")
        if self.seed < 0:
            problems.append(f"seed must be >= 0, got {self.seed}")
        if (self.goal_color is None) != (self.goal_depth is None):
            problems.append("a goal image needs both goal_color and goal_depth")
        elif self.goal_color is not None and self.color.ndim == 4:
            h, w = self.color.shape[1:3]
            if self.goal_color.dtype != np.uint8 or self.goal_color.shape != (h, w, 3):
                problems.append(f"goal_color must be uint8 ({h}, {w}, 3), got {self.goal_color.dtype} "
                                f"{self.goal_color.shape}")
            if self.goal_depth.dtype != np.float32 or self.goal_depth.shape != (h, w):
                problems.append(f"goal_depth must be float32 ({h}, {w}), got {self.goal_depth.dtype} "
                                f"{self.goal_depth.shape}")
        if self.state is not None:
            from etn.state import N_FEATURES

            if (self.state.dtype != np.float32 or self.state.ndim != 3 or self.state.shape[2] != N_FEATURES
                    or self.state.shape[0] != self.n_obs):
                problems.append(f"state must be float32 ({self.n_obs}, S, {N_FEATURES}) (one per observation), "
                                f"got {self.state.dtype} {self.state.shape}")
        if problems:
            raise ValueError("invalid episode: " + "; ".join(problems))


# --------------------------------------------------------------------------- files
def save_episode(path: os.PathLike | str, ep: Episode) -> Path:
    """Validate ``ep`` and write it to ``path`` atomically (``etn.io.atomic_write_npz``).

    Either the complete file appears at ``path`` or nothing does (a killed
    writer leaves only a hidden ``.<name>.*.tmp``). Returns ``path``.

    Raises:
        ValueError: ``path`` does not end in ``.npz``, or ``ep`` is inconsistent.
    """
    ep.validate()
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"episode files end in .npz, got {path}")
    atomic_write_npz(path, {
        "color": np.ascontiguousarray(ep.color, dtype=np.uint8),
        "depth": np.ascontiguousarray(ep.depth, dtype=np.float32),
        "pick": np.asarray(ep.pick, dtype=np.float64),
        "place": np.asarray(ep.place, dtype=np.float64),
        "rewards": np.asarray(ep.rewards, dtype=np.float32),
        "seed": np.asarray(ep.seed, dtype=np.int64),
        "meta": np.asarray(json.dumps(ep.meta(), sort_keys=True)),
        **({} if not ep.has_goal else {"goal_color": np.ascontiguousarray(ep.goal_color, dtype=np.uint8),
                                       "goal_depth": np.ascontiguousarray(ep.goal_depth, dtype=np.float32)}),
        **({} if not ep.has_state else {STATE_KEY: np.ascontiguousarray(ep.state, dtype=np.float32)}),
    })
    return path


def _open_npz(path: Path):
    try:
        npz = np.load(path, allow_pickle=False)
        if not hasattr(npz, "files"):
            raise DatasetError(path, "a single .npy array, not an etn episode file (.npz archive)")
        return npz
    except (FileNotFoundError, DatasetError):
        raise
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as err:
        size = path.stat().st_size if path.exists() else 0
        raise DatasetError(path, f"not a readable episode file ({size} bytes; corrupt or truncated?): "
                                 f"{type(err).__name__}: {err}") from err


def _read_meta(path: Path, npz) -> dict:
    keys = set(npz.files)
    if keys - {STATE_KEY} not in (KEYS, KEYS | GOAL_KEYS):
        missing = sorted(KEYS - keys) or sorted(GOAL_KEYS - keys)  # a goal image needs both arrays
        unexpected = sorted(keys - KEYS - GOAL_KEYS - {STATE_KEY})
        raise DatasetError(path, f"not an etn episode file: missing arrays {missing}, unexpected {unexpected}")
    try:
        meta = json.loads(str(npz["meta"][()]))
    except Exception as err:
        raise DatasetError(path, f"unreadable metadata: {type(err).__name__}: {err}") from err
    if not isinstance(meta, dict):
        raise DatasetError(path, "metadata is not a JSON object")
    missing = [k for k in META_KEYS if k not in meta]
    if missing:
        raise DatasetError(path, f"metadata lacks {missing}")
    if meta["format_version"] not in READABLE_VERSIONS:
        raise DatasetError(path, f"format version {meta['format_version']}, this etn reads "
                                 f"{', '.join(map(str, READABLE_VERSIONS))}")
    return meta


def read_meta(path: os.PathLike | str) -> dict:
    """The metadata of one episode file without loading its images."""
    path = Path(path)
    npz = _open_npz(path)
    try:
        return _read_meta(path, npz)
    except DatasetError:
        raise
    except Exception as err:
        raise DatasetError(path, f"corrupt episode file: {type(err).__name__}: {err}") from err
    finally:
        npz.close()


def load_episode(path: os.PathLike | str) -> Episode:
    """Read one episode file; any problem is a :class:`DatasetError` naming the file."""
    path = Path(path)
    npz = _open_npz(path)
    try:
        meta = _read_meta(path, npz)
        arrays = {k: npz[k] for k in ("color", "depth", "pick", "place", "rewards", "seed")}
        goal = {k: npz[k] for k in GOAL_KEYS} if GOAL_KEYS <= set(npz.files) else {}
        state = npz[STATE_KEY] if STATE_KEY in npz.files else None
    except DatasetError:
        raise
    except Exception as err:  # CRC errors, truncated members, zlib errors ...
        raise DatasetError(path, f"corrupt episode file: {type(err).__name__}: {err}") from err
    finally:
        npz.close()
    extra = {k: v for k, v in meta.items() if k not in META_KEYS}
    try:
        ep = Episode(
            color=arrays["color"], depth=arrays["depth"], pick=arrays["pick"], place=arrays["place"],
            rewards=arrays["rewards"], seed=int(arrays["seed"]), task=meta["task"], split=meta["split"],
            bounds=np.asarray(meta["bounds"], dtype=np.float64), pixel_size=meta["pixel_size"],
            renderer=meta["renderer"], etn_version=meta["etn_version"],
            format_version=meta["format_version"], extra=extra,
            goal_color=goal.get("goal_color"), goal_depth=goal.get("goal_depth"), state=state,
        )
        ep.validate()
    except (ValueError, TypeError) as err:
        raise DatasetError(path, str(err)) from err
    if ep.seed != int(meta["seed"]) or ep.n_steps != int(meta["n_steps"]):
        raise DatasetError(path, f"arrays (seed {ep.seed}, {ep.n_steps} steps) disagree with metadata "
                                 f"(seed {meta['seed']}, {meta['n_steps']} steps)")
    parsed = parse_filename(path.name)
    if parsed is not None and parsed[1] != ep.seed:
        raise DatasetError(path, f"file name says seed {parsed[1]}, the file holds seed {ep.seed}")
    return ep


# --------------------------------------------------------------------------- folder
class EpisodeDir:
    """The episodes of one dataset folder, in index order.

    ``EpisodeDir(path)`` lists and checks the folder: every non-hidden entry
    must be an episode file (or the generator's ``ledger.json``), indices and
    seeds must be unique, and every file's metadata must be readable and name
    the same task and split (``task``/``split`` arguments, if given, must
    match too). Images are read only by ``ds[i]``.

    Args:
        path: the folder; it must exist unless ``missing_ok`` (then it is empty).
        task, split: expected task and split, or ``None`` to accept the folder's.
        check: read every file's metadata now (default); ``False`` only lists names.
    """

    def __init__(self, path: os.PathLike | str, task: str | None = None, split: str | None = None,
                 check: bool = True, missing_ok: bool = False):
        self.path = Path(path)
        self._entries: list[tuple[int, int, Path]] = []  # (index, seed, path), sorted by index
        self.task = task
        self.split = split
        if not self.path.exists():
            if missing_ok:
                return
            raise FileNotFoundError(f"no dataset folder {self.path}")
        if not self.path.is_dir():
            raise DatasetError(self.path, "not a folder")
        self._scan()
        if check:
            self.check(task, split)

    def _scan(self) -> None:
        entries, by_seed, by_index = [], {}, {}
        for entry in sorted(self.path.iterdir(), key=lambda p: p.name):
            name = entry.name
            if name.startswith(".") or name in _KNOWN_NAMES:
                continue  # temp files of writers, the lock, the ledger
            parsed = parse_filename(name)
            if parsed is None or not entry.is_file():
                what = "folder" if entry.is_dir() else "file"
                raise DatasetError(entry, f"foreign {what} in dataset folder {self.path} (episode files are "
                                          f"named like 000000-seed0.npz; move it out of the folder)")
            index, seed = parsed
            if seed in by_seed:
                raise DatasetError(entry, f"duplicate seed {seed}: also in {by_seed[seed].name}")
            if index in by_index:
                raise DatasetError(entry, f"duplicate index {index}: also {by_index[index].name}")
            by_seed[seed], by_index[index] = entry, entry
            entries.append((index, seed, entry))
        entries.sort()
        self._entries = entries

    def check(self, task: str | None = None, split: str | None = None) -> None:
        """Read every file's metadata; raise :class:`DatasetError` on the first problem."""
        expected = {"task": task or self.task, "split": split or self.split}
        source = {k: "requested" if v is not None else None for k, v in expected.items()}
        for _index, seed, path in self._entries:
            meta = read_meta(path)
            if int(meta["seed"]) != seed:
                raise DatasetError(path, f"file name says seed {seed}, metadata says {meta['seed']}")
            for key in ("task", "split"):
                if expected[key] is None:
                    expected[key], source[key] = meta[key], f"as in {path.name}"
                elif meta[key] != expected[key]:
                    raise DatasetError(path, f"{key} is {meta[key]!r}, but this dataset's {key} is "
                                             f"{expected[key]!r} ({source[key]})")
        self.task = expected["task"]
        self.split = expected["split"]

    # -- sequence protocol
    def __len__(self) -> int:
        return len(self._entries)

    def __getitem__(self, i: int) -> Episode:
        if not isinstance(i, (int, np.integer)):
            raise TypeError(f"episode index must be an int, got {type(i).__name__}")
        n = len(self._entries)
        if not -n <= i < n:
            raise IndexError(f"episode {i} out of range: {self.path} holds {n} episodes")
        return load_episode(self._entries[int(i)][2])

    def __iter__(self) -> Iterator[Episode]:
        for i in range(len(self)):
            yield self[i]

    def __repr__(self) -> str:
        return f"EpisodeDir({str(self.path)!r}, task={self.task!r}, split={self.split!r}, episodes={len(self)})"

    # -- listing
    def seeds(self) -> list[int]:
        """Seeds of the episodes, in index order."""
        return [seed for _i, seed, _p in self._entries]

    def paths(self) -> list[Path]:
        return [p for _i, _s, p in self._entries]

    def indices(self) -> list[int]:
        return [i for i, _s, _p in self._entries]

    def next_index(self) -> int:
        """Index for the next episode file (one past the highest)."""
        return self._entries[-1][0] + 1 if self._entries else 0

    def meta(self, i: int) -> dict[str, Any]:
        """Metadata of episode ``i`` without loading its images."""
        return read_meta(self._entries[i][2])
