"""Bring your own demonstrations: EpisodeWriter, `etn import npz`, provenance, load_policy(checkpoint=...)."""

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from etn import geometry
from etn.data import DatasetError, EpisodeDir, EpisodeWriter, InvalidEpisode, load_episode, save_episode
from etn.data.dataset import DemoDataset
from etn.data.episodes import Episode
from etn.io import FolderLocked

H, W = geometry.HEIGHTMAP_SHAPE
PICKS = [(0.40, -0.10, 0.3), (0.62, 0.25, -1.2)]
PLACES = [(0.55, 0.20, -1.0), (0.31, -0.41, 2.5)]


def _obs(seed):
    rng = np.random.default_rng(seed)
    return (rng.integers(0, 256, (H, W, 3), dtype=np.uint8),
            rng.uniform(0.0, 0.05, (H, W)).astype(np.float32))


def _etn(*args, cwd=None):
    """The console entry point in a subprocess, as a user runs it."""
    return subprocess.run([sys.executable, "-c", "from etn.cli import main; main()", *args],
                          capture_output=True, text=True, cwd=cwd)


def _episode_files(folder):
    return sorted(p.name for p in folder.iterdir() if p.suffix == ".npz") if folder.exists() else []


# --------------------------------------------------------------------------- writer
def test_the_writer_round_trips_into_demo_dataset(tmp_path):
    folder = tmp_path / "mine"
    with EpisodeWriter(folder, task="block-insertion", source="ur5-teleop") as writer:
        for t in range(2):  # one episode step by step, with its final observation
            writer.add(*_obs(t), PICKS[t], PLACES[t], reward=0.5)
        writer.end_episode(*_obs(9))
        colors, depths = zip(*(_obs(10 + t) for t in range(2)))  # one at once, without it
        writer.add_episode(np.stack(colors), np.stack(depths).astype(np.float64), PICKS, PLACES)
    eps = EpisodeDir(folder, task="block-insertion", split="train")
    assert len(eps) == 2 and eps.seeds() == [0, 1]
    first, second = eps[0], eps[1]
    assert first.has_final_obs and not second.has_final_obs and second.n_obs == second.n_steps == 2
    assert first.total_reward == 1.0 and np.isnan(second.rewards).all()  # not recorded
    assert eps.meta(0)["source"] == "ur5-teleop" and second.depth.dtype == np.float32

    ds = DemoDataset(folder, augment=False)
    assert len(ds) == 4 and ds.sources == ["ur5-teleop"] and not ds.from_simulator
    for i, (pick, place, seed) in enumerate(zip(PICKS * 2, PLACES * 2, [0, 1, 10, 11])):
        s = ds.sample(i, np.random.default_rng(0))
        assert tuple(s["pick_uv"].tolist()) == geometry.world_to_pixel(pick[:2])
        assert tuple(s["place_uv"].tolist()) == geometry.world_to_pixel(place[:2])
        assert float(s["pick_theta"]) == pytest.approx(pick[2]) and float(s["place_theta"]) == pytest.approx(place[2])
        color, depth = _obs(seed)
        assert np.array_equal(s["color"].numpy(), color) and np.array_equal(s["depth"].numpy(), depth)


def test_show_and_doctor_read_an_imported_episode_without_its_final_observation(tmp_path):
    from etn.doctor import diagnose
    from etn.viz.show import show_episode

    with EpisodeWriter(tmp_path / "mine", task="block-insertion") as writer:
        writer.add(*_obs(0), PICKS[0], PLACES[0])
    assert show_episode(tmp_path / "mine", 0, tmp_path / "ep.png")["steps"] == 1
    assert (tmp_path / "ep.png").stat().st_size > 0
    diag = diagnose(tmp_path / "mine")
    assert diag.ok and diag.checked == 1, diag.line()


def _bad_depth(value):
    depth = _obs(0)[1]
    depth[5, 7] = value
    return depth


@pytest.mark.parametrize("change, message", [
    ({"color": np.zeros((W, H, 3), np.uint8)}, r"'color' must have shape \(320, 160, 3\), got \(160, 320, 3\)"),
    ({"depth": np.zeros((H, W, 1), np.float32)}, r"'depth' must have shape \(320, 160\)"),
    ({"color": np.zeros((H, W, 3), np.float32)}, r"'color' must be uint8 \(0-255\), got float32; these look like 0-1"),
    ({"depth": np.zeros((H, W), np.uint16)}, r"'depth' must be float heights above the table in metres, got uint16"),
    ({"depth": _bad_depth(np.nan)}, r"'depth' has 1 NaN or infinite values"),
    ({"depth": np.full((H, W), 12.0, np.float32)}, r"'depth' reaches 12 m, above the workspace top .*camera"),
    ({"pick": (0.9, 0.0, 0.0)}, r"pick \(x, y\) = \(0.9, 0\) m is outside the workspace x \[0.25, 0.75\)"),
    ({"place": (400.0, 100.0, 0.0)}, r"place .* outside the workspace .* not millimetres or pixels"),
    ({"pick": (0.4, np.nan, 0.0)}, r"pick \[0.4, nan, 0.0\] is not finite"),
    ({"place": (0.4, 0.0, 90.0)}, r"place theta 90 .* radians, not degrees"),
    ({"reward": float("inf")}, r"reward inf is not finite"),
])
def test_each_invalid_step_is_named_and_leaves_no_episode_file(tmp_path, change, message):
    folder = tmp_path / "mine"
    color, depth = _obs(0)
    step = {"color": color, "depth": depth, "pick": PICKS[0], "place": PLACES[0], "reward": None, **change}
    writer = EpisodeWriter(folder, task="block-insertion")
    with pytest.raises(InvalidEpisode, match=message) as info:
        writer.add(**step)
    assert str(info.value).startswith(f"{folder}: episode 0: step 0: ") and "\n" not in str(info.value)
    writer.close()  # the refused step was never added: nothing to write
    assert _episode_files(folder) == []


def test_a_with_block_that_raises_removes_what_it_wrote(tmp_path):
    folder = tmp_path / "mine"
    colors, depths = zip(*(_obs(t) for t in range(2)))
    with pytest.raises(InvalidEpisode, match=r"episode 1: step 1: pick .* outside the workspace"):
        with EpisodeWriter(folder, task="block-insertion") as writer:
            writer.add_episode(np.stack(colors), np.stack(depths), PICKS, PLACES)  # fine: episode 0 written
            assert _episode_files(folder) == ["000000-seed0.npz"]
            writer.add_episode(np.stack(colors), np.stack(depths), [PICKS[0], (0.1, 0.0, 0.0)], PLACES)
    assert not folder.exists()  # the writer made it, so it takes it away again


def test_the_writer_checks_the_folder_and_holds_its_lock(tmp_path):
    folder = tmp_path / "mine"
    with EpisodeWriter(folder, task="block-insertion") as writer:
        writer.add(*_obs(0), PICKS[0], PLACES[0])
        with pytest.raises(FolderLocked, match="another episode writer"):
            EpisodeWriter(folder, task="block-insertion")
    with pytest.raises(DatasetError, match="task is 'block-insertion'"):
        EpisodeWriter(folder, task="align-box-corner")
    with pytest.raises(DatasetError, match="source is 'imported', this writer's is 'ur5'"):
        EpisodeWriter(folder, task="block-insertion", source="ur5")
    with pytest.raises(ValueError, match="reserved for `etn demos`"):
        EpisodeWriter(tmp_path / "other", task="block-insertion", source="oracle")
    with pytest.raises(ValueError, match="not a whole number of"):
        EpisodeWriter(tmp_path / "other", task="block-insertion", pixel_size=0.003)
    with EpisodeWriter(folder, task="block-insertion") as writer:  # same task, split and source: appends
        writer.add(*_obs(1), PICKS[1], PLACES[1])
    assert _episode_files(folder) == ["000000-seed0.npz", "000001-seed1.npz"]
    assert not (tmp_path / "other").exists()


def test_other_bounds_set_the_heightmap_shape(tmp_path):
    bounds = [[0.0, 0.2], [-0.1, 0.1], [0.0, 0.1]]  # 20 x 20 cm at 1 cm: (20, 20) heightmaps
    with EpisodeWriter(tmp_path / "small", task="block-insertion", bounds=bounds, pixel_size=0.01) as writer:
        with pytest.raises(InvalidEpisode, match=r"must have shape \(20, 20, 3\)"):
            writer.add(*_obs(0), (0.1, 0.0, 0.0), (0.05, 0.05, 0.0))
        writer.add(np.zeros((20, 20, 3), np.uint8), np.zeros((20, 20), np.float32), (0.1, 0.0, 0.0),
                   (0.19, 0.09, 0.0))
    ep = load_episode(tmp_path / "small" / "000000-seed0.npz")
    assert ep.bounds.tolist() == bounds and ep.pixel_size == 0.01


# --------------------------------------------------------------------------- etn import npz
def _source_episode(path, steps, seed=0, **override):
    rng = np.random.default_rng(seed)
    arrays = {
        "color": rng.integers(0, 256, (steps, H, W, 3), dtype=np.uint8),
        "depth": rng.uniform(0.0, 0.05, (steps, H, W)),  # float64: converted to float32
        "pick": np.array([PICKS[t % 2] for t in range(steps)]),
        "place": np.array([PLACES[t % 2] for t in range(steps)]),
        "reward": np.linspace(0.0, 1.0, steps),
    }
    arrays.update(override)
    np.savez(path, **{k: v for k, v in arrays.items() if v is not None})
    return arrays


def test_import_npz_converts_a_folder_and_skips_what_is_not_an_episode(tmp_path):
    src, dst = tmp_path / "raw", tmp_path / "mine"
    src.mkdir()
    b = _source_episode(src / "b.npz", 2, seed=1)
    a = _source_episode(src / "a.npz", 3, seed=0, reward=None)
    (src / "index.json").write_text(json.dumps({"episodes": ["a.npz", "b.npz"]}))
    proc = _etn("import", "npz", str(src), str(dst), "--task", "block-insertion")
    assert proc.returncode == 0, proc.stderr
    line = proc.stdout.strip().splitlines()[-1]
    assert line.startswith("command=import format=npz task=block-insertion split=train") and \
        " episodes=2 steps=5 skipped=1 source=imported " in line, line
    eps = EpisodeDir(dst, task="block-insertion", split="train")
    assert [eps.meta(i)["imported_from"] for i in range(2)] == ["a.npz", "b.npz"]  # sorted names
    assert np.array_equal(eps[0].color, a["color"]) and np.isnan(eps[0].rewards).all()
    assert np.array_equal(eps[1].pick, b["pick"]) and np.allclose(eps[1].rewards, b["reward"])
    assert not DemoDataset(dst).from_simulator


@pytest.mark.parametrize("bad, message", [
    ({"color": np.array([{"a": 1}, None], dtype=object)}, "array 'color' is a pickled object array"),
    ({"place": None}, r"missing arrays \['place'\]"),
    ({"depth": np.full((2, H, W), 800.0)}, r"step 0: 'depth' reaches 800 m"),
])
def test_import_npz_rejects_a_bad_file_in_one_line_and_leaves_nothing(tmp_path, bad, message):
    src, dst = tmp_path / "raw", tmp_path / "mine"
    src.mkdir()
    _source_episode(src / "a.npz", 2)  # a good file first: written, then taken away again
    _source_episode(src / "b.npz", 2, **bad)
    proc = _etn("import", "npz", str(src), str(dst), "--task", "block-insertion")
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert len(lines) == 1 and lines[0].startswith(f"error: {src / 'b.npz'}: "), proc.stderr
    assert re.search(message, lines[0]), lines[0]
    assert not dst.exists()


# --------------------------------------------------------------------------- provenance
def _oracle_dataset(folder):
    folder.mkdir()
    color, depth = _obs(0)
    save_episode(folder / "000000-seed0.npz", Episode(
        color=np.stack([color, color]), depth=np.stack([depth, depth]), pick=[PICKS[0]], place=[PLACES[0]],
        rewards=[1.0], seed=0, task="block-insertion", split="train", extra={"source": "oracle"}))
    return folder


def test_validation_on_imported_data_warns_that_it_rolls_out_in_etns_simulator(tmp_path, capsys):
    from etn.config import TrainConfig
    from etn.train import train, warn_if_validation_elsewhere

    mine = tmp_path / "mine"
    with EpisodeWriter(mine, task="block-insertion") as writer:
        writer.add(*_obs(0), PICKS[0], PLACES[0])
    ours = _oracle_dataset(tmp_path / "ours")

    def config(data, eval_every, **kw):
        return TrainConfig(task="block-insertion", data=str(data), out=str(tmp_path / "run"), eval_every=eval_every,
                           **kw)

    assert warn_if_validation_elsewhere(DemoDataset(mine), config(mine, 5))
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"warning: {mine} holds imported demonstrations") and \
        "rolling them out in etn's simulator" in err[0], err
    assert not warn_if_validation_elsewhere(DemoDataset(mine), config(mine, 0))  # no validation: nothing to say
    assert not warn_if_validation_elsewhere(DemoDataset(ours), config(ours, 5))  # etn demos: validation fits
    assert capsys.readouterr().err == ""
    # `etn train` says it before anything else (here it then stops at the unknown agent, before training;
    # the rate is given, else the config itself would look the agent up and stop first)
    with pytest.raises(ValueError, match="unknown agent"):
        train(config(mine, 5, agent="no-such-agent", lr=1e-3), progress=False)
    assert "warning: " in capsys.readouterr().err and not (tmp_path / "run").exists()


# --------------------------------------------------------------------------- load_policy(checkpoint=...)
@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """Two SGD steps on one imported episode, checkpoints at steps 1 and 2 (no evaluations)."""
    import torch

    from etn.config import TrainConfig
    from etn.train import train

    root = tmp_path_factory.mktemp("byod")
    with EpisodeWriter(root / "data", task="block-insertion") as writer:
        writer.add(*_obs(0), PICKS[0], PLACES[0])
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        train(TrainConfig(task="block-insertion", data=str(root / "data"), out=str(root / "run"), steps=2,
                          save_every=1), progress=False)
    finally:
        torch.set_num_threads(n)
    return root / "run"


def test_load_policy_best_picks_the_best_validation_step(tiny_run, tmp_path):
    import shutil

    import etn
    from etn.checkpoint import CheckpointError
    from etn.policy import resolve_checkpoint
    from etn.run import append_metrics

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    with pytest.raises(CheckpointError, match="no validation evaluations .* --eval-every"):
        etn.load_policy(run, device="cpu", checkpoint="best")
    append_metrics(run, {"step": 1, "eval/mean_reward": 0.8, "eval/solved": 1.0})
    append_metrics(run, {"step": 2, "eval/mean_reward": 0.3, "eval/solved": 0.0})
    assert etn.load_policy(run, device="cpu", checkpoint="best").step == 1
    assert etn.load_policy(run, device="cpu", checkpoint=2).step == 2
    assert resolve_checkpoint(run, "last").name == resolve_checkpoint(run, "2").name == "ckpt-0000002.safetensors"
    with pytest.raises(CheckpointError, match="no checkpoint at step 7"):
        resolve_checkpoint(run, 7)
    append_metrics(run, {"step": 7, "eval/mean_reward": 0.9, "eval/solved": 1.0})
    with pytest.raises(CheckpointError, match="best validation step 7 has no checkpoint"):
        resolve_checkpoint(run, "best")
