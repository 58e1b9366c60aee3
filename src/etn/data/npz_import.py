"""``etn import npz``: a folder of per-episode ``.npz`` files -> an etn dataset, through ``EpisodeWriter``.

Source folder: every ``*.npz`` file directly inside it is one episode, taken in sorted name
order; anything else (an ``index.json``, a README, sub-folders, hidden files) is skipped and
counted. An episode file holds exactly these arrays (read with ``np.load(allow_pickle=False)``,
so pickled object arrays are refused):

=======  ==========================  ==================================================
key      dtype, shape                meaning
=======  ==========================  ==================================================
color    uint8 (T, H, W, 3)          colour heightmap before each action (T + 1 with the
                                     observation after the last action)
depth    float (T, H, W)             heights above the table in metres (same steps)
pick     float (T, 3)                world (x, y, theta) of each pick, metres / radians
place    float (T, 3)                world (x, y, theta) of each place
reward   float (T,), optional        reward of each step (absent: not recorded, NaN)
=======  ==========================  ==================================================

(H, W) = (320, 160) on etn's workspace (``etn.geometry``); the writer checks every step.
Episode ``i`` of the dataset is the i-th source file; its metadata records the file's name
(``imported_from``) and ``source`` (``"imported"`` unless given). The destination must be a new
or empty folder; a malformed file is a :class:`DatasetError` naming it and the problem, and
the episodes written before it are removed, so a failed import leaves nothing behind.
"""

from __future__ import annotations

import os
import time
import zipfile
from pathlib import Path

import numpy as np

from etn.data.episodes import DatasetError
from etn.data.writer import IMPORTED_SOURCE, EpisodeWriter, InvalidEpisode

__all__ = ["REQUIRED_KEYS", "OPTIONAL_KEYS", "episode_files", "read_npz_episode", "import_npz"]

#: Arrays every source episode file must hold, and the one it may hold besides.
REQUIRED_KEYS = ("color", "depth", "pick", "place")
OPTIONAL_KEYS = ("reward",)


def episode_files(src: os.PathLike | str) -> tuple[list[Path], list[Path]]:
    """(episode files, skipped entries) of a source folder, each sorted by name.

    Episode files are the non-hidden regular files ending in ``.npz`` directly in ``src``.
    """
    src = Path(src)
    episodes, skipped = [], []
    for entry in sorted(src.iterdir(), key=lambda p: p.name):
        is_episode = entry.suffix == ".npz" and not entry.name.startswith(".") and entry.is_file()
        (episodes if is_episode else skipped).append(entry)
    return episodes, skipped


def read_npz_episode(path: os.PathLike | str) -> dict[str, np.ndarray]:
    """The arrays of one source episode file (``REQUIRED_KEYS`` and any of ``OPTIONAL_KEYS``).

    Raises :class:`DatasetError` naming the file: not an ``.npz`` archive, missing or unexpected
    arrays, a pickled object array, or a corrupt member. Shapes and values are the writer's to check.
    """
    path = Path(path)
    try:
        if not zipfile.is_zipfile(path):
            with open(path, "rb") as f:
                single = f.read(6) == b"\x93NUMPY"
            raise DatasetError(path, "a single .npy array, not an .npz archive of named arrays" if single else
                                     "not an .npz archive (np.savez writes a zip of named arrays)")
        npz = np.load(path, allow_pickle=False)
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as err:
        if isinstance(err, DatasetError):
            raise
        raise DatasetError(path, f"not a readable .npz archive: {type(err).__name__}: {err}") from None
    with npz:
        keys = set(npz.files)
        missing = [k for k in REQUIRED_KEYS if k not in keys]
        unexpected = sorted(keys - set(REQUIRED_KEYS) - set(OPTIONAL_KEYS))
        if missing or unexpected:
            wrong = "; ".join(([f"missing arrays {missing}"] if missing else [])
                              + ([f"unexpected arrays {unexpected}"] if unexpected else []))
            raise DatasetError(path, f"{wrong}: an episode file holds {list(REQUIRED_KEYS)} and optionally "
                                     f"{list(OPTIONAL_KEYS)}")
        arrays = {}
        for key in sorted(keys, key=lambda k: (REQUIRED_KEYS + OPTIONAL_KEYS).index(k)):
            try:
                arrays[key] = npz[key]
            except ValueError as err:
                if "allow_pickle" in str(err):
                    raise DatasetError(path, f"array {key!r} is a pickled object array; only plain numeric "
                                             f"arrays are read (np.load with allow_pickle=False)") from None
                raise DatasetError(path, f"array {key!r} is unreadable: {err}") from None
            except Exception as err:  # CRC errors, truncated members, zlib errors ...
                raise DatasetError(path, f"array {key!r} is corrupt: {type(err).__name__}: {err}") from None
    return arrays


def import_npz(src: os.PathLike | str, dst: os.PathLike | str, task: str, split: str = "train", *,
               source: str = IMPORTED_SOURCE, progress: bool = True) -> dict:
    """Convert the episode files of folder ``src`` into the etn dataset ``dst`` (see the module docstring).

    ``progress``: a tqdm bar on stderr while it is a terminal.

    Returns a flat summary, e.g. ``{"src": "raw", "out": "data/mine", "episodes": 2, "steps": 5,
    "skipped": 1, "source": "imported", "seconds": 0.4}`` (``skipped``: entries of ``src`` that are
    not episode files).

    Raises:
        DatasetError: ``src`` is not a folder or holds no episode files, ``dst`` is not new or
            empty, or a source file is malformed (the message names the file); nothing is left in
            ``dst`` then.
        ValueError: a bad task, split or source name.
    """
    src, dst = Path(src), Path(dst)
    start = time.perf_counter()
    if not src.is_dir():
        raise DatasetError(src, "no such folder" if not src.exists() else "not a folder")
    if dst.exists() and dst.resolve() == src.resolve():
        raise DatasetError(dst, "the destination must be another folder than the source")
    files, skipped = episode_files(src)
    if not files:
        raise DatasetError(src, f"no .npz episode files (skipped {len(skipped)} other entries)")
    if dst.exists() and dst.is_dir() and any(not p.name.startswith(".") for p in dst.iterdir()):
        raise DatasetError(dst, "already holds files; import into a new or empty folder")
    steps = 0
    bar = None
    if progress:
        from tqdm.auto import tqdm

        # disable=None: no bar when stderr is not a terminal (a log keeps only the summary or the error)
        bar = tqdm(total=len(files), unit="episode", desc=f"import {src.name}", dynamic_ncols=True, disable=None)
    try:
        with EpisodeWriter(dst, task, split, source=source) as writer:
            for path in files:
                arrays = read_npz_episode(path)
                try:
                    writer.add_episode(arrays["color"], arrays["depth"], arrays["pick"], arrays["place"],
                                       arrays.get("reward"), meta={"imported_from": path.name})
                except InvalidEpisode as err:
                    raise DatasetError(path, err.detail) from None
                steps += len(arrays["pick"])
                if bar is not None:
                    bar.update(1)
            episodes = writer.episodes
    finally:
        if bar is not None:
            bar.close()
    return {"src": str(src), "out": str(dst), "episodes": episodes, "steps": steps, "skipped": len(skipped),
            "source": source, "seconds": time.perf_counter() - start}
