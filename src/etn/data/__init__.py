"""Demonstrations as data: the episode files on disk (``episodes``) and the training
samples drawn from them (``dataset``, with SE(2) augmentation in ``augment``).

Making episodes is ``etn.demos`` (it drives the environment); drawing them is
``etn.viz.show``. ``from etn.data import EpisodeDir, load_episode`` needs only numpy.
"""

from etn.data.episodes import (
    FORMAT_VERSION,
    DatasetError,
    Episode,
    EpisodeDir,
    load_episode,
    save_episode,
)

__all__ = ["FORMAT_VERSION", "DatasetError", "Episode", "EpisodeDir", "load_episode", "save_episode"]
