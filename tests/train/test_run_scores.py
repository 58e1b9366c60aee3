"""Mean rewards are float sums of partial credits: equal scores must compare equal."""

from etn.run import append_metrics, best_step, score

HANOI_FULL = sum([1 / 7] * 7)  # seven partial credits of towers-of-hanoi


def test_seven_sevenths_is_a_full_score():
    assert HANOI_FULL < 1.0  # the float sum falls short of 1 ...
    assert score(HANOI_FULL) == score(1.0)  # ... and is the same score
    assert score(0.9) < score(HANOI_FULL)


def test_best_step_ties_float_sums_to_the_earliest_step(tmp_path):
    for step, reward in ((250, 0.4), (500, HANOI_FULL), (750, 1.0), (1000, 0.9)):
        append_metrics(tmp_path, {"step": step, "eval/mean_reward": reward, "eval/solved": 0.0})
    assert best_step(tmp_path) == 500  # a plain > would have picked 750


def test_stop_at_is_reached_by_a_float_sum_of_full_credit(tmp_path):
    from etn.config import TrainConfig
    from etn.train import _reached_stop

    for step, reward in ((250, 0.4), (500, HANOI_FULL), (750, 1.0)):
        append_metrics(tmp_path, {"step": step, "eval/mean_reward": reward, "eval/solved": 0.0})
    config = TrainConfig(task="towers-of-hanoi", data=str(tmp_path), out=str(tmp_path), stop_at=1.0)
    assert _reached_stop(tmp_path, config) == 500  # a plain >= would have gone on to 750
