"""Learn records and the report built from them: published values, last-one-wins, bad files, the chart."""

import json

import pytest
from typer.testing import CliRunner

from etn.bench import report
from etn.bench.paper import paper_value
from etn.cli import app


def _record(**kw):
    base = dict(task="towers-of-hanoi", agent="equivariant", demos=10, steps=1000, batch_size=1, lr=1e-3,
                size="lite", seed=0, test_reward=100.0, test_episodes=100, best_step=750,
                validation={"250": 17.1, "500": 48.6, "750": 100, "1000": 100}, commit="abc1234",
                unet_head_input="leaky")
    return {**base, **kw}


def test_published_values_by_task_agent_and_demos():
    assert paper_value("towers-of-hanoi", "transporter", 10) == 83.9
    assert paper_value("sweeping-piles", "equivariant", 1) == 97.9
    assert paper_value("block-insertion", "gt-state-mlp", 10) == 52.0  # Zeng et al.'s row
    assert paper_value("stack-block-pyramid-gripper", "transporter-gripper", 10) == 63.3
    assert paper_value("goal-four-blocks", "equivariant-goal-stack", 100) == 93.6
    assert paper_value("block-insertion", "equivariant-c8", 1) is None  # no published row
    assert paper_value("goal-four-blocks", "equivariant-goal-stack", 1000) is None  # no such column
    assert paper_value("no-such-task", "equivariant", 1) is None


def test_append_and_load_keep_the_last_measurement(tmp_path):
    path = tmp_path / "results" / "cells.jsonl"
    report.append_record(path, _record(test_reward=90.0, commit="old"))
    report.append_record(path, _record(agent="transporter", test_reward=7.7, best_step=1000))
    report.append_record(path, _record(test_reward=100.0, commit="new"))  # the same cell, measured again
    records = report.load_records(path)
    assert [(r["agent"], r["test_reward"], r["commit"]) for r in records] == [
        ("transporter", 7.7, "abc1234"), ("equivariant", 100.0, "new")]
    assert report.has_record(path, _record(commit="new")) and not report.has_record(path, _record(test_reward=1.0))
    # an older record without the settings fields still loads
    old = {k: v for k, v in _record(task="block-insertion").items() if k not in ("lr", "size", "seed")}
    report.append_record(path, old)
    assert report.load_records(path)[-1]["lr"] is None
    with pytest.raises(ValueError, match="needs best_step"):
        report.append_record(path, {k: v for k, v in _record().items() if k != "best_step"})


def test_bad_lines_are_named_and_a_cut_last_line_is_skipped(tmp_path, capsys):
    path = tmp_path / "cells.jsonl"
    good = json.dumps(_record())
    path.write_text(good + "\n" + good[:40])  # a crash cut the last write short
    assert len(report.load_records(path)) == 1
    assert "incomplete last line" in capsys.readouterr().err
    path.write_text(good + "\n{broken\n" + good + "\n")
    with pytest.raises(ValueError, match=r"cells.jsonl:2: not a JSON line"):
        report.load_records(path)
    path.write_text(json.dumps({"task": "block-insertion"}) + "\n")
    with pytest.raises(ValueError, match=r":1: a learn record needs the fields"):
        report.load_records(path)


def test_markdown_puts_the_published_value_beside_ours(tmp_path):
    records = [_record(), _record(agent="transporter", test_reward=7.7, best_step=1000),
               _record(task="block-insertion", agent="equivariant-c4", demos=1, test_reward=95.0)]
    table = report.markdown(records).splitlines()
    assert len(table) == 2 + 3
    assert table[2].startswith("| block-insertion | 1 | equivariant-c4 | 95.0 @750 |  |  |")  # 1 demo first
    toh_eq = next(line for line in table if "| towers-of-hanoi | 10 | equivariant |" in line)
    assert "| 95.7 (Huang et al.) | 104% | 17.1 / 48.6 / 100 / 100 |" in toh_eq
    assert "| 83.9 (Huang et al.) | 9% |" in next(line for line in table if "| transporter |" in line)


def test_markdown_names_the_settings_that_tell_two_measurements_of_a_cell_apart():
    records = [_record(), _record(seed=1, unet_head_input=None), _record(unet_head_input="sum", commit="def5678"),
               _record(place_border="input"), _record(agent="transporter", unet_head_input=None)]
    rows = {line.split(" | ")[2] for line in report.markdown(records).splitlines()[2:]}
    # the defaults say nothing; a record of an equivariant agent from before the head setting is relu
    assert rows == {"equivariant", "equivariant (seed 1, relu head)", "equivariant (sum head)",
                    "equivariant (border input)", "transporter"}
    # a setting the agent's networks never see is not named
    assert report.settings_note(_record(agent="transporter", unet_head_input=None, place_border="input")) == ""


def test_cli_report_prints_the_table_and_draws_the_chart(tmp_path):
    path = tmp_path / "cells.jsonl"
    for r in (_record(), _record(agent="transporter", test_reward=7.7), _record(task="block-insertion", demos=1)):
        report.append_record(path, r)
    png = tmp_path / "docs" / "table1.png"
    curves = tmp_path / "docs" / "curves.png"
    result = CliRunner().invoke(app, ["bench", "report", str(path), "--demos", "10", "--plot", str(png),
                                      "--curves", str(curves)])
    assert result.exit_code == 0, result.output
    assert "| towers-of-hanoi | 10 | transporter | 7.7 @750 |" in result.output
    assert "block-insertion" not in result.output  # --demos 10 left the 1-demo record out
    assert "records=2" in result.output
    assert png.read_bytes()[:8] == curves.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="no learn records with a validation curve"):
        report.plot_curves([_record(validation=None)], tmp_path / "none.png")

    (tmp_path / "bad.jsonl").write_text("not json\n\n")
    bad = CliRunner().invoke(app, ["bench", "report", str(tmp_path / "bad.jsonl")])
    assert bad.exit_code == 2 and "bad.jsonl:1: not a JSON line" in bad.output
    none = CliRunner().invoke(app, ["bench", "report", str(path), "--tasks", "sweeping-piles"])
    assert none.exit_code == 2 and "no records match" in none.output
    missing = CliRunner().invoke(app, ["bench", "report", str(tmp_path / "nope.jsonl")])
    assert missing.exit_code == 2 and "cannot read learn records" in missing.output
