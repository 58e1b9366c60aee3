"""Fixtures shared by the whole suite."""

import pytest
import torch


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
