"""Shared fixtures: one real block-insertion demonstration, made once per test session."""

import pytest


@pytest.fixture(scope="session")
def bi_demos(tmp_path_factory):
    from etn.demos import generate

    out = tmp_path_factory.mktemp("demos") / "block-insertion-train"
    generate("block-insertion", "train", 1, out, progress=False)
    return out
