"""bench converge: a tiny grid runs end to end, stops at each listed step, caches its points, plots."""

import json

import pytest

from etn.bench import converge
from etn.checkpoint import list_checkpoints


@pytest.mark.usefixtures("one_thread")
def test_tiny_grid_checkpoints_each_step_caches_and_plots(tmp_path, monkeypatch, capsys):
    kwargs = dict(tasks=["block-insertion"], demos=[1], agents=["equivariant"], steps=[2, 1], seeds=[0],
                  test_episodes=1, root=tmp_path, device="cpu", progress=False)
    points = converge.run(**kwargs)
    assert [(p.step, p.seed, p.episodes) for p in points] == [(1, 0, 1), (2, 0, 1)]
    assert all(0.0 <= p.reward <= 1.0 for p in points)
    assert points[1].train_seconds > points[0].train_seconds > 0
    run = converge.run_dir(tmp_path, "block-insertion", "equivariant", 1, 0)
    assert [s for s, _ in list_checkpoints(run)] == [1, 2]  # one checkpoint per listed step
    assert set(json.loads((run / converge.POINTS_FILE).read_text())) == {"1", "2"}
    assert "block-insertion" in capsys.readouterr().out  # the table

    def no_training(*args, **kwargs):
        raise AssertionError("a finished point was trained again")

    monkeypatch.setattr("etn.train.train", no_training)
    assert converge.run(**kwargs) == points
    # the stored points belong to the leaky head's networks: asked for the relu head, they are refused, not reused
    with pytest.raises(ValueError, match="unet_head_input \\(saved 'leaky', now 'relu'\\)"):
        converge.run(**kwargs, unet_head_input="relu")

    assert converge.stored_points(tmp_path) == points  # read back without training
    # the points outlive the run folder as records, with the commit that measured them
    records = tmp_path / "points.jsonl"
    assert converge.record_points(records, points) == 2 and converge.record_points(records, points) == 0
    back = converge.load_point_records(records)
    assert [(p.step, p.reward, p.commit, p.lr) for p in back] == [
        (p.step, round(100 * p.reward, 1) / 100, p.commit, 1e-3) for p in points]  # the agent's default rate
    summary = converge.summarize(points)
    assert set(summary[("block-insertion", 1, "equivariant")]) == {1, 2}
    png = converge.plot(points, tmp_path / "fig" / "converge.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # --up-to narrows what is shown, never what --stored --record keeps
    from etn.cli import main

    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(["bench", "converge", "--stored", "--root", str(tmp_path), "--up-to", "1",
              "--record", str(tmp_path / "all.jsonl")])
    assert exit_info.value.code == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert "block-insertion/equivariant/1@1=" in last and "@2=" not in last
    assert sorted(p.step for p in converge.load_point_records(tmp_path / "all.jsonl")) == [1, 2]


def test_summary_mean_and_std_over_seeds():
    pts = [converge.ConvergePoint("t", 1, "a", seed, 10, r, r, 4, 1.0) for seed, r in ((0, 0.5), (1, 1.0))]
    (mean, std, n, seconds), = converge.summarize(pts)[("t", 1, "a")].values()
    assert (mean, std, n, seconds) == (0.75, 0.25, 2, 1.0)


def test_plot_draws_each_agent_in_one_colour_in_every_panel(tmp_path, monkeypatch):
    figures = []
    monkeypatch.setattr("etn.viz.plots.save_png", lambda fig, out: figures.append(fig) or out)

    def point(task, agent):
        return converge.ConvergePoint(task, 10, agent, 0, 250, 0.5, 0.5, 20, 1.0)

    # the second panel holds one agent fewer, so drawing order alone would shift its colours
    converge.plot([point("a-task", "x"), point("a-task", "y"), point("a-task", "z"),
                   point("b-task", "x"), point("b-task", "z")], tmp_path / "f.png")
    (fig,) = figures
    colours = [{line.get_label().split()[0]: line.get_color() for line in ax.get_lines()} for ax in fig.axes]
    assert set(colours[0]) == {"x", "y", "z"} and set(colours[1]) == {"x", "z"}
    assert colours[1]["z"] == colours[0]["z"] and colours[1]["x"] == colours[0]["x"]
    assert len(set(colours[0].values())) == 3


def test_bad_steps_are_refused(tmp_path):
    with pytest.raises(ValueError, match="positive"):
        converge.run(["block-insertion"], [1], ["equivariant"], [0, 10], [0], root=tmp_path)


def test_best_points_take_the_earliest_best_step_and_the_fixed_step(capsys):
    def point(agent, seed, step, reward):
        return converge.ConvergePoint("block-insertion", 1, agent, seed, step, reward, reward, 10, 1.0)

    pts = [point("equivariant", 0, 250, 0.5), point("equivariant", 0, 500, 0.9), point("equivariant", 0, 750, 0.9),
           point("equivariant", 0, 1000, 0.7), point("equivariant-c4", 0, 250, 1.0),
           point("equivariant-c4", 1, 250, 0.6), point("equivariant-c4", 0, 500, 0.8),
           point("equivariant-c4", 1, 500, 0.9)]
    best = {b.agent: b for b in converge.best_points(pts)}
    # ties go to the earliest step; the fixed step defaults to the largest evaluated
    assert (best["equivariant"].best, best["equivariant"].best_step) == (0.9, 500)
    assert (best["equivariant"].at_step, best["equivariant"].at) == (1000, 0.7)
    # seeds are averaged before the best is taken: C4 is 0.8 at 250 and 0.85 at 500
    assert (best["equivariant-c4"].best_step, best["equivariant-c4"].at_step) == (500, 500)
    assert best["equivariant-c4"].best == pytest.approx(0.85)
    # a float sum of full partial credit ties with 1.0, so the earlier step keeps the tie
    sums = [point("equivariant", 0, 250, sum([1 / 7] * 7)), point("equivariant", 0, 500, 1.0)]
    assert converge.best_points(sums)[0].best_step == 250
    fixed = {b.agent: b for b in converge.best_points(pts, at_step=1000)}
    assert fixed["equivariant-c4"].at is None  # not evaluated there
    converge.print_best_table(pts, at_step=1000)
    out = capsys.readouterr().out
    assert "100 / 1k / 100" in out  # the paper's C6 block-insertion, 1 demo, beside ours


def test_group_size_values_are_the_papers_table():
    from etn.bench.paper import group_size_value

    assert group_size_value("manipulating-rope", "equivariant-c8", 10) == (79.9, 5000, 43.2)
    assert group_size_value("block-insertion", "equivariant-c4", 1) == (100.0, 4000, 92.0)
    assert group_size_value("block-insertion", "transporter", 1) is None


def test_point_records_filter_by_commit_and_keep_one_line_per_seed_and_step(tmp_path, capsys):
    from etn.cli import main

    def point(seed, step, reward, commit):
        return converge.ConvergePoint("sweeping-piles", 10, "equivariant", seed, step, reward, reward, 20, 1.0, commit)

    path = tmp_path / "points.jsonl"
    converge.record_points(path, [point(0, 10, 0.5, "aaa"), point(1, 10, 0.7, "aaa"), point(0, 10, 0.9, "bbb")])
    old = path.read_text() + json.dumps({"task": "sweeping-piles", "demos": 10, "agent": "equivariant", "seed": 2,
                                         "step": 10, "reward": 30.0, "episodes": 20, "train_seconds": 1.0,
                                         "commit": "aaa"}) + "\n"  # an older line: no "solved"
    path.write_text(old)
    assert sorted(p.reward for p in converge.load_point_records(path, commits=["aaa"])) == [0.3, 0.5, 0.7]
    # without a commit filter, seed 0 at step 10 counts once (the last line: bbb)
    everything = converge.load_point_records(path)
    assert sorted((p.seed, p.reward) for p in everything) == [(0, 0.9), (1, 0.7), (2, 0.3)]
    assert converge.load_point_records(path, agents=["transporter"]) == []

    with pytest.raises(SystemExit) as exit_info:
        main(["bench", "converge", "--from", str(path), "--tasks", "sweeping-piles", "--demos", "10",
              "--agents", "equivariant", "--commits", "aaa"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip().splitlines()[-1].endswith("sweeping-piles/equivariant/10@10=50")
    with pytest.raises(SystemExit) as exit_info:
        main(["bench", "converge", "--from", str(path), "--tasks", "block-insertion"])
    assert exit_info.value.code == 2 and "holds no points" in capsys.readouterr().err
    path.write_text('{"task": "sweeping-piles"}\n')
    with pytest.raises(ValueError, match="points.jsonl:1: a convergence point needs"):
        converge.load_point_records(path)


def test_point_records_carry_the_unet_head_and_never_mix_two_in_a_curve(tmp_path):
    def point(agent, seed, head, reward=0.5):
        return converge.ConvergePoint("block-insertion", 1, agent, seed, 10, reward, reward, 50, 1.0, "aaa", head)

    path = tmp_path / "points.jsonl"
    added = converge.record_points(path, [point("equivariant", 0, "leaky", 1.0), point("equivariant", 0, "sum", 0.7),
                                          point("transporter", 0, None)])
    assert added == 2 + 1  # the same seed and step under two heads are two points
    lines = [json.loads(line) for line in path.read_text().splitlines()]
    assert [line.get("unet_head_input") for line in lines] == ["leaky", "sum", None]
    # a line of an equivariant agent from before the field was measured with the relu head
    path.write_text(path.read_text() + json.dumps({"task": "block-insertion", "demos": 1, "agent": "equivariant",
                                                   "seed": 1, "step": 10, "reward": 20.0, "episodes": 50,
                                                   "train_seconds": 1.0, "commit": "aaa"}) + "\n")
    assert converge.record_points(path, [point("equivariant", 1, "relu")]) == 0  # already held
    relu = converge.load_point_records(path, heads=["relu"])
    assert sorted((p.agent, p.seed, p.unet_head_input) for p in relu) == [("equivariant", 1, "relu"),
                                                                           ("transporter", 0, None)]
    leaky = converge.load_point_records(path, agents=["equivariant"], heads=["leaky"])
    assert [(p.seed, p.reward) for p in leaky] == [(0, 1.0)]
    with pytest.raises(ValueError, match="heads leaky, relu, sum; choose one"):
        converge.load_point_records(path, agents=["equivariant"])


def test_runs_at_another_rate_get_their_own_folder_and_an_older_folder_at_another_rate_is_refused(tmp_path):
    from etn.config import TrainConfig
    from etn.run import config_path

    default = converge.run_dir(tmp_path, "block-insertion", "equivariant", 1, 0)
    assert default.name == "block-insertion-equivariant-1demos-s0"  # the folders of runs at the default rate
    assert converge.run_dir(tmp_path, "block-insertion", "equivariant", 1, 0, 3e-4).name == default.name + "-lr0.0003"
    # a folder made before rates were in the names, trained with --lr 3e-4: its points are not this rate's
    default.mkdir(parents=True)
    TrainConfig(task="block-insertion", data="d", out=str(default), lr=3e-4).save(config_path(default))
    with pytest.raises(ValueError, match="trained at lr 0.0003, not 0.001"):
        converge.run(["block-insertion"], [1], ["equivariant"], [1], [0], test_episodes=1, root=tmp_path,
                     device="cpu", progress=False)


def test_a_recorded_curve_trained_at_two_rates_is_refused(tmp_path):
    records = tmp_path / "points.jsonl"
    at = [converge.ConvergePoint("block-insertion", 1, "transporter", seed, 10, 0.5, 0.5, 4, 1.0, "abc", None, lr)
          for seed, lr in ((0, 1e-3), (1, 3e-4))]
    converge.record_points(records, at)
    with pytest.raises(ValueError, match="trained at the Adam rates 0.0003, 0.001"):
        converge.load_point_records(records)
    # one --root whose two folders hold the same curve at two rates: --stored refuses it too
    from etn.config import TrainConfig
    from etn.run import config_path

    for seed, lr in ((0, 1e-3), (1, 3e-4)):
        out = converge.run_dir(tmp_path / "root", "block-insertion", "transporter", 1, seed, lr)
        out.mkdir(parents=True)
        TrainConfig(task="block-insertion", data="d", out=str(out), agent="transporter", demos=1, seed=seed,
                    lr=lr).save(config_path(out))
        (out / converge.POINTS_FILE).write_text(json.dumps(
            {"10": {"reward": 0.5, "solved": 0.5, "episodes": 4, "train_seconds": 1.0}}))
    with pytest.raises(ValueError, match="root: the points of block-insertion / 1 demos / transporter were trained"):
        converge.stored_points(tmp_path / "root")
    # an older line without a rate is not a conflict; it and the new line of the same point count once
    old = tmp_path / "old.jsonl"
    converge.record_points(old, [converge.ConvergePoint("block-insertion", 1, "transporter", 0, 10, 0.5, 0.5, 4, 1.0)])
    converge.record_points(old, [at[0]])
    assert [p.lr for p in converge.load_point_records(old)] == [1e-3]


def test_point_records_come_in_the_order_asked_for(tmp_path):
    """The group-size table lists C4, C6, C8 as --agents gives them, whatever order they were recorded in."""
    def point(task, agent, step):
        return converge.ConvergePoint(task, 10, agent, 0, step, 0.5, 0.5, 20, 1.0, "aaa")

    path = tmp_path / "points.jsonl"
    converge.record_points(path, [point("b-task", "equivariant", 500), point("b-task", "equivariant", 250),
                                  point("a-task", "equivariant-c4", 250), point("b-task", "equivariant-c4", 250)])
    got = converge.load_point_records(path, tasks=["a-task", "b-task"], agents=["equivariant-c4", "equivariant"])
    assert [(p.task, p.agent, p.step) for p in got] == [
        ("a-task", "equivariant-c4", 250), ("b-task", "equivariant-c4", 250),
        ("b-task", "equivariant", 250), ("b-task", "equivariant", 500)]
    rows = converge.best_points(got)
    assert [(r.task, r.agent) for r in rows] == [("a-task", "equivariant-c4"), ("b-task", "equivariant-c4"),
                                                 ("b-task", "equivariant")]


def test_up_to_gives_every_curve_one_step_budget(tmp_path, capsys):
    """A curve measured to step 1000 beside one measured to 500: --up-to 500 takes both bests within 500."""
    from etn.cli import main

    def point(agent, step, reward):
        return converge.ConvergePoint("block-insertion", 1, agent, 0, step, reward, reward, 20, 1.0, "aaa")

    path = tmp_path / "points.jsonl"
    converge.record_points(path, [point("equivariant", 500, 0.6), point("equivariant", 1000, 0.9),
                                  point("equivariant-c8", 500, 0.8)])
    kept = converge.points_up_to(converge.load_point_records(path), 500)
    assert {(b.agent, b.best, b.best_step) for b in converge.best_points(kept)} == {
        ("equivariant", 0.6, 500), ("equivariant-c8", 0.8, 500)}
    with pytest.raises(ValueError, match="no points at or before step 250"):
        converge.points_up_to(kept, 250)
    with pytest.raises(SystemExit) as exit_info:
        main(["bench", "converge", "--from", str(path), "--agents", "equivariant,equivariant-c8", "--up-to", "500",
              "--best"])
    assert exit_info.value.code == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert "block-insertion/equivariant/1@500=60" in last and "@1000" not in last
    with pytest.raises(SystemExit) as exit_info:
        main(["bench", "converge", "--up-to", "500", "--root", str(tmp_path / "none")])
    assert exit_info.value.code == 2 and "--up-to only filters" in capsys.readouterr().err
