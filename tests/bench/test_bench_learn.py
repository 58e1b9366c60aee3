"""bench learn: a tiny cell runs end to end, and a finished cell is not trained again."""

import json
import re
from pathlib import Path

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


def test_a_place_border_other_than_the_default_is_its_own_cell_and_record(tmp_path):
    import json

    (default,) = learn.grid(["block-insertion"], [1], ["equivariant"], 10, 5, 1, root=tmp_path)
    (other,) = learn.grid(["block-insertion"], [1], ["equivariant"], 10, 5, 1, root=tmp_path,
                          place_border="input")
    assert other.place_border == "input" and default.place_border == "features"
    assert other.out == default.out + "-border-input"
    cell = learn.LearnCell("block-insertion", "equivariant", 1, 10, 1.0, 1.0, 10, 1.0, 5.0, None)
    old, new = learn.cell_record(default, cell, 1), learn.cell_record(other, cell, 1)
    assert "place_border" not in old and new["place_border"] == "input"
    path = tmp_path / "cells.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in (old, new)))
    assert len(report.load_records(path)) == 2  # neither replaces the other


def test_each_agent_trains_at_its_own_rate_unless_the_command_sets_one_and_other_rates_get_their_own_folders(tmp_path):
    eq, split = learn.grid(["goal-four-blocks"], [1], ["equivariant-goal-stack", "transporter-goal-split"], 10, 5, 1,
                           root=tmp_path)
    assert (eq.lr, split.lr) == (1e-3, 3e-4)
    assert split.out.endswith("-s0-lr0.0003") and eq.out.endswith("-s0")  # the folders of runs made with --lr
    same = learn.grid(["goal-four-blocks"], [1], ["equivariant-goal-stack", "transporter-goal-split"], 10, 5, 1,
                      root=tmp_path, lr=3e-4)
    assert [c.lr for c in same] == [3e-4, 3e-4] and same[1].out == split.out and same[0].out == eq.out + "-lr0.0003"


def test_the_unet_head_is_in_the_records_of_equivariant_cells_and_an_older_run_is_not_taken_for_a_cell(tmp_path):
    from etn.config import TrainConfig
    from etn.run import config_path

    eq, tr = learn.grid(["block-insertion"], [1], ["equivariant", "transporter"], 10, 5, 1, root=tmp_path)
    (relu,) = learn.grid(["block-insertion"], [1], ["equivariant"], 10, 5, 1, root=tmp_path, unet_head_input="relu")
    assert relu.out == eq.out + "-head-relu"
    cell = learn.LearnCell("block-insertion", "equivariant", 1, 10, 1.0, 1.0, 10, 1.0, 5.0, None)
    assert learn.cell_record(eq, cell, 1)["unet_head_input"] == "leaky"
    assert learn.cell_record(relu, cell, 1)["unet_head_input"] == "relu"
    assert "unet_head_input" not in learn.cell_record(tr, cell, 1)  # the Transporter has no equivariant U-Net
    # a run folder saved before the field (its networks read the relu) is refused, not reported as this cell
    config_path(Path(eq.out)).parent.mkdir(parents=True)
    old = {k: v for k, v in eq.to_dict().items() if k != "unet_head_input"}
    config_path(Path(eq.out)).write_text(json.dumps(old))
    assert TrainConfig.load(config_path(Path(eq.out))).unet_head_input == "relu"
    with pytest.raises(ValueError, match="unet_head_input \\(saved 'relu', now 'leaky'\\)"):
        learn.finished_cell(eq, 1)
