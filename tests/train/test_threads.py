"""The thread governor (etn.threads): its rule, its reading of /proc (Linux), and a real busy neighbour."""

import subprocess
import sys
import time

import pytest
import torch

from etn import threads
from etn.threads import ThreadGovernor

@pytest.fixture
def keep_threads():
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)
    threads.set_governor(None)


def test_rule_leaves_the_cores_others_use():
    gov = ThreadGovernor(max_threads=4, cores=4)
    assert [gov.threads_for(x) for x in (0.0, 0.4, 0.6, 1.0, 1.6, 2.9, 3.5, 9.0)] == [4, 4, 3, 3, 2, 1, 1, 1]
    assert ThreadGovernor(max_threads=2, cores=8).threads_for(0.0) == 2  # never above max_threads
    with pytest.raises(ValueError, match="interval_s"):
        ThreadGovernor(interval_s=0)


def test_own_ticks_count_this_process():
    assert not threads.passive_waits_needed()  # /proc is readable here, so the governor is on
    before, t0 = threads._own_ticks(), time.process_time()
    x = 0
    while time.process_time() - t0 < 0.5:  # burn half a second of CPU in this thread
        x += 1
    gained = (threads._own_ticks() - before) / threads.os.sysconf("SC_CLK_TCK")
    assert 0.3 < gained < 1.5
    assert threads._machine_busy_ticks() > 0


def test_steps_down_while_another_process_is_busy(keep_threads):
    torch.set_num_threads(2)
    gov = ThreadGovernor(max_threads=2, cores=2, interval_s=0.5)
    spinner = subprocess.Popen([sys.executable, "-c", "import time\nt = time.time()\nwhile time.time() - t < 3: pass"])
    try:
        time.sleep(0.2)
        gov._last = gov._sample()  # the window starts with the neighbour running
        time.sleep(0.8)
        assert gov.adapt() == 1
        assert torch.get_num_threads() == 1
        assert gov.others is not None and gov.others > 0.6
        assert gov.changes == 1
    finally:
        spinner.kill()
        spinner.wait()


def test_adapt_between_windows_only_reads_the_clock(keep_threads):
    torch.set_num_threads(2)
    gov = ThreadGovernor(max_threads=2, cores=2, interval_s=60)
    last = gov._last
    assert gov.adapt() == 2 and gov._last is last and gov.others is None


def test_module_adapt_without_governor_changes_nothing(keep_threads):
    torch.set_num_threads(1)
    threads.set_governor(None)
    threads.adapt()
    assert torch.get_num_threads() == 1


def test_the_commands_govern_unless_threads_are_fixed(keep_threads):
    from etn.cli import _threads

    torch.set_num_threads(2)
    _threads(None)  # etn train / evaluate / quickstart without --threads
    assert isinstance(threads.governor(), ThreadGovernor) and threads.governor().enabled
    torch.set_num_threads(1)  # as a governor leaves it while another job runs
    _threads(None)  # the next command in the same process
    assert threads.governor().max_threads == 2
    _threads(1)  # --threads 1: fixed, nobody changes it
    assert threads.governor() is None and torch.get_num_threads() == 1
