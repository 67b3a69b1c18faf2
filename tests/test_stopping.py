"""madrep.stopping: the first signal finishes the update and checkpoints, the clock checkpoints on time."""
import os
import signal

import pytest

from madrep.stopping import GracefulStop, Stopped


def test_first_signal_checkpoints_that_step_and_raises_with_the_exit_code():
    saved = []
    with pytest.raises(Stopped) as e:
        with GracefulStop(every_s=0) as stop:
            for step in range(1, 10):
                if step == 4:
                    os.kill(os.getpid(), signal.SIGTERM)
                stop.raise_if_requested(step, 9, saved.append)
    assert saved == [4]
    assert (e.value.step, e.value.total, e.value.exit_code) == (4, 9, 143)
    assert str(e.value) == "stopped at step 4 of 9; continue with --resume"
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # handlers restored on the way out


def test_second_signal_exits_at_once():
    with pytest.raises(SystemExit) as e:
        with GracefulStop() as stop:
            os.kill(os.getpid(), signal.SIGINT)
            assert stop.requested
            os.kill(os.getpid(), signal.SIGINT)
    assert e.value.code == 130


def test_checkpoints_fall_due_on_the_clock_and_at_the_end():
    now = [0.0]
    stop = GracefulStop(every_s=60, clock=lambda: now[0])
    with stop:
        due = []
        for t in (10, 59, 61, 100, 125):
            now[0] = float(t)
            due.append(stop.checkpoint_due())
        assert due == [False, False, True, False, True]
        assert stop.checkpoint_due(final=True)
