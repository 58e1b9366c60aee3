"""Demonstrations as data: the episode files on disk (``episodes``), writing your own
(``writer.EpisodeWriter``, ``npz_import``) and the training samples drawn from them
(``dataset``, with SE(2) augmentation in ``augment``).

Making episodes in etn's simulator is ``etn.demos`` (it drives the environment); drawing them
is ``etn.viz.show``. ``from etn.data import EpisodeDir, EpisodeWriter`` needs only numpy.
docs/DATA.md describes the format.
"""

from etn.data.episodes import (
    FORMAT_VERSION,
    SIMULATOR_SOURCE,
    DatasetError,
    Episode,
    EpisodeDir,
    load_episode,
    save_episode,
    source_of,
)
from etn.data.npz_import import import_npz
from etn.data.writer import IMPORTED_SOURCE, EpisodeWriter, InvalidEpisode

__all__ = ["FORMAT_VERSION", "SIMULATOR_SOURCE", "IMPORTED_SOURCE", "DatasetError", "Episode", "EpisodeDir",
           "EpisodeWriter", "InvalidEpisode", "import_npz", "load_episode", "save_episode", "source_of"]
