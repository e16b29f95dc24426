"""What a restarted ground station takes over from the one before it.

A ground station that dies mid-mission and is started again (``coopnav gcs --rejoin``, which
``coopnav run`` does) knows nothing of the mission but the scenario. It learns the rest where
a ground station can: from the vehicles (their heartbeats, and each one's mission and
MISSION_CURRENT, downloaded), from the fused map the fusion node puts out, and from its
predecessor's events, which the run's recorder kept (:mod:`fusion.bus.history`): when the mission
started and which goals were reached when. :func:`recovered_from` reads those events; the
mission manager takes the mission over with them (:meth:`~gcs.station.manager.MissionManager.
take_over`): it replans from where the UGV is, on the map as it is, and flies on.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Recovered:
    """The mission as the predecessor's events tell it: when it started (simulated s; None:
    it had not), the goals reached (index, mission time s) in order, and whether it had
    ended."""

    start_s: float | None = None
    goals: tuple[tuple[int, float], ...] = ()
    ended: bool = False


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value):
        return None
    return float(value)


def recovered_from(events: Iterable[dict[str, Any]]) -> Recovered:
    """The :class:`Recovered` mission of a predecessor's event payloads (``coopnav/gcs/events``,
    in the order it put them out). Events that are not well formed are passed over: what is
    recovered is what the well-formed ones say."""
    start_s = None
    goals: list[tuple[int, float]] = []
    ended = False
    for event in events:
        if not isinstance(event, dict):
            continue
        kind = event.get("kind")
        data = event.get("data") if isinstance(event.get("data"), dict) else {}
        if kind == "start" and start_s is None:
            start_s = _number(event.get("stamp_s"))
        elif kind == "goal":
            goal, at_s = data.get("goal"), _number(data.get("mission_time_s"))
            if isinstance(goal, int) and not isinstance(goal, bool) and at_s is not None \
                    and goal == len(goals) + 1:  # the goals are reached in order
                goals.append((goal - 1, at_s))
        elif kind == "end":
            ended = True
    return Recovered(start_s, tuple(goals), ended)
