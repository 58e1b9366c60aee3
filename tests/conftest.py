"""Fixtures shared by the whole suite.

Under ``pytest -n N`` (pytest-xdist, the README's test command) each of the N worker
processes gets one core: torch, and every process a test starts (``etn`` commands,
torchrun ranks, evaluation workers), runs one OpenMP thread unless ``OMP_NUM_THREADS``
says otherwise. N workers with a thread per core each would spin-wait for each other.
"""

import os

if os.environ.get("PYTEST_XDIST_WORKER"):  # set before torch is imported, so children inherit it
    os.environ["OMP_NUM_THREADS"] = os.environ.get("OMP_NUM_THREADS") or "1"
    os.environ["MKL_NUM_THREADS"] = os.environ.get("MKL_NUM_THREADS") or os.environ["OMP_NUM_THREADS"]

import pytest  # noqa: E402
import torch  # noqa: E402

if os.environ.get("PYTEST_XDIST_WORKER"):
    torch.set_num_threads(int(os.environ["OMP_NUM_THREADS"]))


@pytest.fixture(scope="module")
def one_thread():
    """Run a module's tiny-tensor tests with one intra-op thread.

    They gain nothing from threads, and on a loaded machine OpenMP's spin-waiting
    made them ~10x slower with 2 threads than with 1.
    """
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
