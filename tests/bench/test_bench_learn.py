"""bench learn: a tiny cell runs end to end, and a finished cell is not trained again."""

import re

import pytest

from etn.bench import learn, report


@pytest.mark.usefixtures("one_thread")
def test_tiny_cell_then_cached_rerun(tmp_path, monkeypatch, capsys):
    record = tmp_path / "cells.jsonl"
    kwargs = dict(tasks=["block-insertion"], demos=[1], agents=["equivariant"], steps=2, eval_every=2,
                  eval_episodes=1, test_episodes=1, root=tmp_path, device="cpu", record=record)
    (cell,) = learn.run(**kwargs)
    assert (cell.task, cell.agent, cell.demos, cell.steps) == ("block-insertion", "equivariant", 1, 2)
    assert cell.best_step == 2 and 0.0 <= cell.test_reward <= 1.0 and cell.seconds > 0
    assert "block-insertion" in capsys.readouterr().out  # the table
    (kept,) = report.load_records(record)  # the cell's record, with its settings and validation curve
    assert (kept["task"], kept["agent"], kept["demos"], kept["steps"], kept["batch_size"]) == (
        "block-insertion", "equivariant", 1, 2, 1)
    assert kept["test_reward"] == round(100 * cell.test_reward, 1) and kept["best_step"] == 2
    assert list(kept["validation"]) == ["2"] and kept["test_episodes"] == 1
    assert kept["commit"] == cell.commit  # the source that trained it, also kept in the cell's folder
    assert cell.commit is None or re.fullmatch(r"[0-9a-f]{4,40}(-dirty)?", cell.commit)

    def no_training(*args, **kwargs):
        raise AssertionError("a finished cell was trained again")

    monkeypatch.setattr("etn.train.train", no_training)
    (again,) = learn.run(**kwargs)
    assert again == cell
    assert len(record.read_text().splitlines()) == 1  # the cached cell is not recorded twice
    # A different number of test episodes is a different measurement: not taken from the cache.
    with pytest.raises(AssertionError, match="trained again"):
        learn.run(**{**kwargs, "test_episodes": 2})
