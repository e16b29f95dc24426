"""SIGINT/SIGTERM as a stop flag, and as an interruption of a long wait."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from vehicles.signals import StopFlag, StopRequested


def test_a_signal_sets_the_flag_and_later_ones_cannot_cut_the_shutdown_short():
    before = signal.getsignal(signal.SIGTERM)
    with StopFlag():
        pass
    assert signal.getsignal(signal.SIGTERM) is before  # no stop: the old handler is back
    try:
        with StopFlag() as stop:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.01)
            assert stop.requested
        os.kill(os.getpid(), signal.SIGTERM)  # a second one while closing: only the flag
        time.sleep(0.01)
    finally:
        signal.signal(signal.SIGTERM, before)


def test_a_signal_ends_a_wait_that_is_interrupting_and_only_that():
    with StopFlag() as stop:
        with pytest.raises(StopRequested, match="SIGINT"):
            with stop.interrupting():
                os.kill(os.getpid(), signal.SIGINT)
                threading.Event().wait(60.0)  # a wait nothing ends but the signal
        assert stop.requested
        with pytest.raises(StopRequested):  # asked already: the next wait does not start
            with stop.interrupting():
                pass
    with StopFlag() as stop:
        with stop.interrupting():
            pass
        os.kill(os.getpid(), signal.SIGINT)  # outside: just the flag
        time.sleep(0.01)
        assert stop.requested
