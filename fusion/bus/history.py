"""A restarted participant's catch-up: what it missed, from the run's recorder.

``coopnav/record/history`` is answered by the recorder of a run (:mod:`gcs.log.history`) with
every scan and look for targets and every ground-station event it has recorded, in the order
it took them: the order a participant handles them in. A participant that rejoins the lockstep
clock gets, with its join, each stream's cumulative count (:mod:`fusion.clock.protocol`);
:func:`take_history` keeps the first that many of each key it asks for, in order, which is
exactly what it would have handled had it not stopped: a fusion node the scans and looks
(:func:`is_scan_key`), so that it has the map an uninterrupted node has; a ground station its
predecessor's events (the mission's start and the goals reached). The recorder may be a round
behind the join: :func:`fetch_history` asks again until it has them all.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable, Mapping
from typing import Any

from fusion.bus.session import Bus, query
from fusion.bus.schemas import EVENTS_KEY  # the ground station's events, kept too

log = logging.getLogger(__name__)

HISTORY_KEY = "coopnav/record/history"
#: the scans and looks kept: ``coopnav/<vehicle>/obstacles`` and ``coopnav/<vehicle>/targets``
SCAN_KINDS = ("obstacles", "targets")
#: ``coopnav/<name>/...`` names that are no vehicle (the fused map and tracks, SITL truth)
NOT_VEHICLES = frozenset({"map", "truth", "gcs", "clock", "record"})


class HistoryError(Exception):
    """The recorder's history could not be had, or is not what was asked (one line)."""


def is_scan_key(key: str) -> bool:
    """Whether ``key`` is a vehicle's scans or looks for targets."""
    parts = key.split("/")
    return len(parts) == 3 and parts[0] == "coopnav" and parts[2] in SCAN_KINDS and \
        parts[1] not in NOT_VEHICLES


def is_history_key(key: str) -> bool:
    """Whether the recorder keeps the messages of ``key`` for a restarted participant."""
    return key == EVENTS_KEY or is_scan_key(key)


def take_history(payload: bytes, counts: Mapping[str, int],
                 keep: Callable[[str], bool] = is_scan_key
                 ) -> list[tuple[str, dict[str, Any]]] | None:
    """The (key, payload) of the first ``counts[key]`` messages of each key that ``keep``
    takes in ``payload`` (the recorder's reply), in order; None when the reply holds fewer
    than that of some key (the recorder is behind).

    Raises:
        HistoryError: a reply that is not the recorder's JSON.
    """
    try:
        obj = json.loads(payload)
        messages = obj["messages"]
        items = [(str(m["key"]), m["payload"]) for m in messages]
    except (ValueError, TypeError, KeyError) as exc:
        raise HistoryError(f"{HISTORY_KEY}: the reply is not the recorder's history "
                           f"({exc})") from None
    wanted = {k: n for k, n in counts.items() if keep(k) and is_history_key(k) and n > 0}
    taken: dict[str, int] = {}
    out = []
    for key, obj in items:
        if taken.get(key, 0) < wanted.get(key, 0):
            taken[key] = taken.get(key, 0) + 1
            out.append((key, obj))
    if any(taken.get(k, 0) < n for k, n in wanted.items()):
        return None
    return out


def fetch_history(bus: Bus, counts: Mapping[str, int], keep: Callable[[str], bool] = is_scan_key,
                  timeout_wall_s: float = 60.0, retry_wall_s: float = 0.2
                  ) -> list[tuple[str, dict[str, Any]]]:
    """What :func:`take_history` keeps of the recorder's reply on ``bus``, asked again every ``retry_wall_s`` until it holds ``counts``.

    Raises:
        HistoryError: no complete answer within ``timeout_wall_s`` wall seconds.
    """
    deadline = time.monotonic() + timeout_wall_s
    if not any(keep(k) and is_history_key(k) and n > 0 for k, n in counts.items()):
        return []
    short = "no answer"
    while time.monotonic() < deadline:
        for payload in query(bus, HISTORY_KEY, max(deadline - time.monotonic(), 0.1)):
            got = take_history(payload, counts, keep)
            if got is not None:
                return got
            short = "an answer short of the scans counted"
        time.sleep(retry_wall_s)  # the recorder takes the last round's scans a round late
    raise HistoryError(f"{HISTORY_KEY}: {short} within {timeout_wall_s:g} s (is the recorder "
                       "of the run there?)")
