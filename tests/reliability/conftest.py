"""A tiny trained run (two checkpoints) and its demonstrations, shared by the fault-injection tests."""

import shutil

import pytest


@pytest.fixture(scope="session")
def demos_dir(tmp_path_factory):
    from etn.demos import generate

    out = tmp_path_factory.mktemp("rel-demos") / "block-insertion-train"
    generate("block-insertion", "train", 1, out, progress=False)
    return out


@pytest.fixture(scope="session")
def trained_run(demos_dir, tmp_path_factory):
    """A pristine run folder with checkpoints at steps 1 and 2 (copy it before damaging it)."""
    import torch

    from etn.config import TrainConfig
    from etn.train import train

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("rel-runs") / "run"
    train(TrainConfig(task="block-insertion", data=str(demos_dir), out=str(out), steps=2, save_every=1),
          progress=False)
    torch.set_num_threads(n)
    return out


@pytest.fixture
def run_copy(trained_run, tmp_path):
    """A fresh copy of the trained run for one test to damage."""
    dst = tmp_path / "run"
    shutil.copytree(trained_run, dst)
    return dst
