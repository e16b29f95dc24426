"""Argument types and options shared by every package's command-line shell.

Each package defines its own ``coopnav`` subcommands (``fusion.cli``, ``gcs.station.cli``,
``gcs.log.cli``, ``sitl.vehicle.cli``, ``sitl.run.cli``, ...); the root in :mod:`sitl.cli`
assembles them. The values here are what they share: a bad value is an
:class:`argparse.ArgumentTypeError` naming what was expected, which argparse turns into one line.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any, Callable

from vehicles.secretfiles import SecretFileError, decode_signing_key, read_signing_key_file


class UsageError(Exception):
    """A command-line value that is not what was expected."""


def _within(text: str, convert: Callable[[str], Any], accept: Callable[[Any], bool],
            expected: str, not_a: str | None = None) -> Any:
    """``convert(text)`` if ``accept`` takes it; else the one-line error "expected EXPECTED"
    (``not_a`` when it does not even convert)."""
    try:
        value = convert(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {not_a or expected}, got {text!r}") from None
    if not accept(value):
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
    return value


def positive(text: str) -> float:
    return _within(text, float, lambda v: v > 0, "a number > 0", "a number")


def nonnegative(text: str) -> float:
    return _within(text, float, lambda v: math.isfinite(v) and v >= 0, "a number >= 0",
                   "a number")


def probability(text: str) -> float:
    return _within(text, float, lambda v: 0.0 <= v <= 1.0, "a probability 0..1")


def milliseconds(text: str) -> float:
    return _within(text, float, lambda v: math.isfinite(v) and v >= 0, "milliseconds >= 0")


def sysid(text: str) -> int:
    return _within(text, int, lambda v: 1 <= v <= 254, "an integer 1..254")


def hex_key(text: str) -> bytes:
    """A MAVLink 2 signing key given as 64 hex digits on the command line."""
    try:
        return decode_signing_key(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def signing_key_file(text: str) -> bytes:
    """The MAVLink 2 signing key in the file ``text``: 64 hex digits, in a file only its owner
    may read (see :mod:`vehicles.secretfiles`)."""
    try:
        return read_signing_key_file(Path(text))
    except SecretFileError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def signing_arguments(p: argparse.ArgumentParser) -> None:
    """``--signing-key HEX`` or ``--signing-key-file FILE`` (one of them; both set
    ``signing_key``, the 32-byte key, or None): MAVLink 2 signing of a vehicle link."""
    group = p.add_mutually_exclusive_group()
    group.add_argument("--signing-key", dest="signing_key", type=hex_key, default=None,
                       metavar="HEX",
                       help="MAVLink 2 signing key (64 hex digits): sign what is sent, refuse "
                            "unsigned, wrongly signed and replayed input. A command line is "
                            "visible to every user of the machine (ps, /proc/PID/cmdline): "
                            "prefer --signing-key-file")
    group.add_argument("--signing-key-file", dest="signing_key", type=signing_key_file,
                       default=None, metavar="FILE",
                       help="read the MAVLink 2 signing key from FILE: 64 hex digits, the file "
                            "readable by its owner only (mode 0600)")


def count(text: str) -> int:
    return _within(text, int, lambda v: v >= 1, "an integer >= 1")


def speedups(text: str) -> tuple[float, ...]:
    """Speedups separated by commas; "max" is as fast as the processes go."""
    try:
        values = tuple(math.inf if v.strip().lower() == "max" else float(v)
                       for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers (or max) separated by commas, got "
                                         f"{text!r}") from None
    if not values or any(v <= 0 for v in values):
        raise argparse.ArgumentTypeError(f"expected positive numbers, got {text!r}")
    return values


def speedup(text: str) -> float:
    """A speedup > 0, or "max" (as fast as every process of the run can go)."""
    if text.strip().lower() == "max":
        return math.inf
    return _within(text, float, lambda v: math.isfinite(v) and v > 0, "a number > 0 or max",
                   "a number or max")


def clock_arguments(p: argparse.ArgumentParser) -> None:
    """``--clock``, ``--speedup`` and ``--epoch`` of a process that keeps simulated time."""
    p.add_argument("--clock", choices=["wall", "lockstep", "vehicle"], default="wall",
                   help="wall: simulated time is the wall clock times --speedup from --epoch "
                        "(default, for real vehicles and stock tools); lockstep: a participant "
                        "of coopnav run's lockstep clock on zenoh (coopnav/clock/**); vehicle: "
                        "the vehicles' own time (the rover's time_boot_ms), heard over MAVLink "
                        "or on zenoh (coopnav/clock/vehicle), at any speedup and load")
    p.add_argument("--speedup", type=speedup, default=1.0,
                   help="on the wall clock, simulated seconds per wall second (default 1); on "
                        "the vehicle clock the vehicles' (their time is carried on at it "
                        "between reports); on the lockstep clock the run's (K or max), for the "
                        "record")
    p.add_argument("--epoch", type=float, default=None,
                   help="on the wall clock, the wall time (Unix s) of simulated t=0; "
                        "default: now")
