"""SIGINT/SIGTERM as a stop flag, and as an interruption of a long wait."""

from __future__ import annotations

import signal
import threading

import pytest

from vehicles.signals import StopFlag, StopRequested


def _to_this_thread(sig: int) -> None:
    """Send ``sig`` to this (the main) thread: its handler has run when this returns (a signal
    to the process could go to any of its threads, zenoh's among them, and be handled later)."""
    signal.pthread_kill(threading.get_ident(), sig)


def test_a_signal_sets_the_flag_and_later_ones_cannot_cut_the_shutdown_short():
    before = signal.getsignal(signal.SIGTERM)
    with StopFlag():
        pass
    assert signal.getsignal(signal.SIGTERM) is before  # no stop: the old handler is back
    try:
        with StopFlag() as stop:
            _to_this_thread(signal.SIGTERM)
            assert stop.requested
        _to_this_thread(signal.SIGTERM)  # a second one while closing: only the flag
    finally:
        signal.signal(signal.SIGTERM, before)


def test_a_signal_ends_a_wait_that_is_interrupting_and_only_that():
    with StopFlag() as stop:
        with pytest.raises(StopRequested, match="SIGINT"):
            with stop.interrupting():
                _to_this_thread(signal.SIGINT)
                threading.Event().wait(60.0)  # a wait nothing ends but the signal
        assert stop.requested
        with pytest.raises(StopRequested):  # asked already: the next wait does not start
            with stop.interrupting():
                pass
    with StopFlag() as stop:
        with stop.interrupting():
            pass
        _to_this_thread(signal.SIGINT)  # outside: just the flag
        assert stop.requested
