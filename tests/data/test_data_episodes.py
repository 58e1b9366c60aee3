"""The episode file format: lossless round trip, atomic writes, corrupt and foreign files."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from etn.data import episodes as E
from etn.data.episodes import DatasetError, Episode, EpisodeDir, episode_filename, load_episode, save_episode

H, W = 320, 160


def random_episode(seed: int, steps: int = 2, task: str = "block-insertion", split: str = "train",
                   rng_seed: int | None = None) -> Episode:
    rng = np.random.default_rng(seed if rng_seed is None else rng_seed)
    return Episode(
        color=rng.integers(0, 256, size=(steps + 1, H, W, 3), dtype=np.uint8),
        depth=rng.random((steps + 1, H, W), dtype=np.float32) * 0.2,
        pick=rng.normal(size=(steps, 3)),
        place=rng.normal(size=(steps, 3)),
        rewards=rng.random(steps).astype(np.float32),
        seed=seed, task=task, split=split, renderer="tiny", extra={"note": "synthetic"},
    )


def write_dir(folder: Path, seeds, **kwargs) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    return [save_episode(folder / episode_filename(i, s), random_episode(s, **kwargs)) for i, s in enumerate(seeds)]


def assert_same(a: Episode, b: Episode) -> None:
    for key in ("color", "depth", "pick", "place", "rewards", "bounds"):
        x, y = getattr(a, key), getattr(b, key)
        assert x.dtype == y.dtype and x.shape == y.shape, key
        assert np.array_equal(x, y), key  # bit-exact, not approximately
    assert (a.seed, a.task, a.split, a.pixel_size, a.renderer) == (b.seed, b.task, b.split, b.pixel_size, b.renderer)


def test_round_trip_is_lossless(tmp_path):
    ep = random_episode(4, steps=3)
    ep.depth[0, 0, 0] = np.float32(1.0) / np.float32(3.0)  # a value that no rounding survives
    path = save_episode(tmp_path / "000000-seed4.npz", ep)
    back = load_episode(path)
    assert_same(ep, back)
    assert back.color.dtype == np.uint8 and back.color.shape == (4, H, W, 3)
    assert back.depth.dtype == np.float32 and back.pick.dtype == np.float64
    assert back.n_steps == 3 and back.total_reward == pytest.approx(ep.total_reward)
    meta = back.meta()
    assert meta["format_version"] == E.FORMAT_VERSION and meta["n_steps"] == 3
    assert meta["task"] == "block-insertion" and meta["split"] == "train" and meta["renderer"] == "tiny"
    assert meta["etn_version"] and meta["note"] == "synthetic"
    assert back.metadata["bounds"] == ep.bounds.tolist()
    obs, act = back.obs(0), back.action(2)
    assert obs["color"].shape == (H, W, 3) and obs["bounds"].shape == (3, 2)
    assert act["place"] == tuple(ep.place[2])
    # the file holds exactly the documented arrays
    with np.load(path, allow_pickle=False) as npz:
        assert set(npz.files) == set(E.KEYS)


def test_zero_step_episode_round_trips(tmp_path):
    ep = random_episode(0, steps=0)
    assert_same(ep, load_episode(save_episode(tmp_path / "000000-seed0.npz", ep)))


def test_invalid_episode_is_refused(tmp_path):
    ep = random_episode(0, steps=2)
    ep.color = ep.color[:2]  # one observation short
    with pytest.raises(ValueError, match="observations"):
        save_episode(tmp_path / "000000-seed0.npz", ep)
    assert list(tmp_path.iterdir()) == []


def test_episode_dir_order_and_seeds(tmp_path):
    write_dir(tmp_path, [0, 2, 6, 8])
    ds = EpisodeDir(tmp_path)
    assert len(ds) == 4 and ds.seeds() == [0, 2, 6, 8]
    assert ds.task == "block-insertion" and ds.split == "train" and ds.next_index() == 4
    assert ds[2].seed == 6 and ds[-1].seed == 8
    assert_same(ds[1], random_episode(2))
    with pytest.raises(IndexError):
        ds[4]
    assert [ep.seed for ep in ds] == [0, 2, 6, 8]
    assert EpisodeDir(tmp_path / "nothing", missing_ok=True).seeds() == []
    with pytest.raises(FileNotFoundError):
        EpisodeDir(tmp_path / "nothing")


def test_mixed_task_or_split_is_an_error(tmp_path):
    write_dir(tmp_path, [0, 2])
    save_episode(tmp_path / episode_filename(2, 4), random_episode(4, split="test"))
    with pytest.raises(DatasetError, match=r"000002-seed4\.npz.*split is 'test'"):
        EpisodeDir(tmp_path)
    other = tmp_path / "other"
    write_dir(other, [0])
    with pytest.raises(DatasetError, match="task is 'block-insertion'.*'towers-of-hanoi'"):
        EpisodeDir(other, task="towers-of-hanoi")


@pytest.mark.parametrize("kind", ["truncated", "random", "other-keys", "txt", "bad-name-npz", "bit-flip",
                                  "name-seed-mismatch", "duplicate-seed", "folder", "npy"])
def test_corrupt_and_foreign_files_name_the_file(tmp_path, kind):
    write_dir(tmp_path, [0, 2])
    rng = np.random.default_rng(0)
    bad = None
    if kind == "truncated":
        bad = tmp_path / episode_filename(2, 4)
        save_episode(bad, random_episode(4))
        data = bad.read_bytes()
        bad.write_bytes(data[: len(data) // 2])
    elif kind == "random":
        bad = tmp_path / episode_filename(2, 4)
        bad.write_bytes(rng.integers(0, 256, 5000, dtype=np.uint8).tobytes())
    elif kind == "other-keys":
        bad = tmp_path / episode_filename(2, 4)
        with open(bad, "wb") as f:
            np.savez_compressed(f, images=np.zeros(3), labels=np.ones(2))
    elif kind == "npy":
        bad = tmp_path / episode_filename(2, 4)
        with open(bad, "wb") as f:
            np.save(f, np.zeros(3))
    elif kind == "txt":
        bad = tmp_path / "notes.txt"
        bad.write_text("hello")
    elif kind == "bad-name-npz":
        bad = tmp_path / "episode_7.npz"
        save_episode(bad, random_episode(7))
    elif kind == "name-seed-mismatch":
        bad = tmp_path / episode_filename(2, 10)
        save_episode(bad, random_episode(12))
    elif kind == "duplicate-seed":
        bad = tmp_path / episode_filename(5, 2)
        save_episode(bad, random_episode(2))
    elif kind == "folder":
        bad = tmp_path / "sub"
        bad.mkdir()
    elif kind == "bit-flip":
        # a stored (uncompressed-size-preserving) corruption inside the color member: the
        # folder still lists, but loading the episode fails on the CRC/zlib check
        bad = tmp_path / episode_filename(2, 4)
        save_episode(bad, random_episode(4))
        with zipfile.ZipFile(bad) as z:
            info = z.getinfo("color.npy")
        data = bytearray(bad.read_bytes())
        start = info.header_offset + 30 + len(info.filename) + len(info.extra) + 64
        for k in range(start, start + 256):
            data[k] ^= 0xFF
        bad.write_bytes(bytes(data))
        ds = EpisodeDir(tmp_path)
        with pytest.raises(DatasetError) as err:
            ds[2]
        assert bad.name in str(err.value) and err.value.path == bad
        return
    with pytest.raises(DatasetError) as err:
        EpisodeDir(tmp_path)
    assert bad.name in str(err.value), str(err.value)
    assert err.value.path.name == bad.name
    assert isinstance(err.value, ValueError)
    if bad.suffix == ".npz" and kind != "duplicate-seed" and kind != "bad-name-npz":
        with pytest.raises(DatasetError, match=bad.name.replace(".", r"\.")):
            load_episode(bad)


def test_failed_write_leaves_nothing(tmp_path, monkeypatch):
    write_dir(tmp_path, [0])

    def exploding_savez(file, **arrays):
        file.write(b"PK\x03\x04 half an episode")  # something reaches the disk, then the writer dies
        raise KeyboardInterrupt("killed mid-way")

    monkeypatch.setattr(E.np, "savez_compressed", exploding_savez)
    with pytest.raises(KeyboardInterrupt):
        save_episode(tmp_path / episode_filename(1, 2), random_episode(2))
    monkeypatch.undo()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["000000-seed0.npz"]
    assert EpisodeDir(tmp_path).seeds() == [0]


def test_temp_files_are_ignored_and_cleaned(tmp_path):
    write_dir(tmp_path, [0])
    stale = tmp_path / ".000001-seed2.npz.12345.tmp"
    stale.write_bytes(b"PK\x03\x04partial")
    assert EpisodeDir(tmp_path).seeds() == [0]
    assert E.clean_temp_files(tmp_path) == [stale]
    assert not stale.exists()


_KILL_WRITER = textwrap.dedent("""
    import sys, numpy as np
    from etn.data.episodes import Episode, save_episode
    steps = 40
    rng = np.random.default_rng(0)
    ep = Episode(color=rng.integers(0, 256, (steps + 1, 320, 160, 3), dtype=np.uint8),
                 depth=rng.random((steps + 1, 320, 160), dtype=np.float32),
                 pick=np.zeros((steps, 3)), place=np.zeros((steps, 3)), rewards=np.zeros(steps),
                 seed=2, task="block-insertion", split="train")
    print("writing", flush=True)
    save_episode(sys.argv[1], ep)
    print("done", flush=True)
""")


def test_sigkill_during_write_leaves_no_partial_episode(tmp_path):
    """A real writer process killed with SIGKILL while it writes a big (~50 MB) episode."""
    write_dir(tmp_path, [0])
    target = tmp_path / episode_filename(1, 2)
    env = dict(os.environ)
    src = str(Path(E.__file__).resolve().parents[2])
    env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.Popen([sys.executable, "-c", _KILL_WRITER, str(target)], stdout=subprocess.PIPE,
                            env=env, text=True)
    try:
        assert proc.stdout.readline().strip() == "writing"
        # wait until the temp file exists and is growing, then kill
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            temps = [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
            if temps and temps[0].stat().st_size > 0:
                break
            time.sleep(0.005)
        else:
            pytest.fail("the writer never started its temp file")
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not target.exists()
    names = sorted(p.name for p in tmp_path.iterdir())
    temps = [n for n in names if n.startswith(".") and n.endswith(".tmp")]
    assert len(temps) == 1 and sorted(set(names) - set(temps)) == ["000000-seed0.npz"]
    assert EpisodeDir(tmp_path).seeds() == [0]  # still loads; the temp file is ignored
    E.clean_temp_files(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["000000-seed0.npz"]


def test_meta_is_plain_json(tmp_path):
    path = save_episode(tmp_path / "000000-seed0.npz", random_episode(0))
    with np.load(path, allow_pickle=False) as npz:
        meta = json.loads(str(npz["meta"][()]))
        assert int(npz["seed"]) == 0
    assert meta["seed"] == 0 and meta["pixel_size"] == pytest.approx(0.003125)


def test_etn_version_reads_metadata_else_the_source_version(monkeypatch):
    import importlib.metadata

    import etn

    assert E.etn_version() == importlib.metadata.version("etn")

    def not_installed(name):
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "version", not_installed)
    assert E.etn_version() == etn.__version__
