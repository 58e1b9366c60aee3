"""Demonstrations on disk: the episode format (``episodes``), the oracle generator
(``demos``) and a picture of an episode (``show``).

``from etn.data import EpisodeDir, load_episode`` needs only numpy; the generator
and the pictures import the simulator and matplotlib when called.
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
