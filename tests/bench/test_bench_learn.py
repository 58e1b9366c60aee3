"""bench learn: a tiny cell runs end to end, and a finished cell is not trained again."""

import pytest

from etn.bench import learn


@pytest.mark.usefixtures("one_thread")
def test_tiny_cell_then_cached_rerun(tmp_path, monkeypatch, capsys):
    kwargs = dict(tasks=["block-insertion"], demos=[1], agents=["equivariant"], steps=2, eval_every=2,
                  eval_episodes=1, test_episodes=1, root=tmp_path, device="cpu")
    (cell,) = learn.run(**kwargs)
    assert (cell.task, cell.agent, cell.demos, cell.steps) == ("block-insertion", "equivariant", 1, 2)
    assert cell.best_step == 2 and 0.0 <= cell.test_reward <= 1.0 and cell.seconds > 0
    assert "block-insertion" in capsys.readouterr().out  # the table

    def no_training(*args, **kwargs):
        raise AssertionError("a finished cell was trained again")

    monkeypatch.setattr("etn.train.train", no_training)
    (again,) = learn.run(**kwargs)
    assert again == cell
    # A different number of test episodes is a different measurement: not taken from the cache.
    with pytest.raises(AssertionError, match="trained again"):
        learn.run(**{**kwargs, "test_episodes": 2})
