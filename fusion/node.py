"""``coopnav fusion``: the fusion node.

Subscribes every vehicle's scans (``coopnav/*/obstacles``) and looks for targets
(``coopnav/*/targets``), applies each scan once to the fused obstacle map and each look once to
the target tracker (:class:`~fusion.fuser.Fuser`: duplicates by vehicle, sensor and sequence
number are ignored; late ones are still applied), and each round publishes the map on
``coopnav/map/obstacles`` when it has changed, then the tracks on ``coopnav/map/targets``, each
at most ``rate_hz`` times a simulated second (the tracks from the first look on). On the
lockstep clock of ``coopnav run`` a round takes exactly the messages sent in earlier rounds, by
key (both subscriptions are told the master before ready); on the wall clock (the default) they
are taken as they come. A malformed payload is dropped, counted and logged; the node keeps
running. Its own outputs, and the SITL truth on ``coopnav/truth/targets``, match the
subscriptions and are passed over. SIGINT and SIGTERM close the zenoh session cleanly.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from vehicles.clock import round_start_s
from vehicles.signals import StopFlag, freeze_heap, process_age_s
from fusion.bus.session import Bus
from fusion.bus.config import BusConfig
from fusion.clock.participant import LockstepClock, ParticipantClock
from fusion.clock.wall import WallClock, vehicle_clock
from fusion.fuser import Fuser
from fusion.bus.history import fetch_history
from fusion.mapping.kernels import warm_up
from fusion.mapping.policy import Policy
from fusion.bus.schemas import (MAP_KEY, TARGETS_KEY_PATTERN, TRACKS_KEY, TRUTH_TARGETS_KEY,
                                SchemaError)
from fusion.bus.codecs import detections_from_json, scan_from_json

log = logging.getLogger(__name__)

SCANS_KEY = "coopnav/*/obstacles"
#: the participant's name on the lockstep clock
CLOCK_NAME = "fusion"
#: simulated seconds between rounds on the wall clock
WALL_PERIOD_S = 0.1


@dataclass(frozen=True)
class FusionOptions:
    policy: Policy = Policy.KALMAN
    rate_hz: float = 1.0
    bus: BusConfig = BusConfig()
    speedup: float = 1.0
    epoch_wall_s: float | None = None
    #: on the lockstep clock of a run, else on the wall clock
    lockstep: bool = False
    #: on the lockstep clock, a node restarted in a run: it rejoins the clock and catches up
    #: on the scans it missed from the run's recorder (:mod:`fusion.bus.history`)
    rejoin: bool = False
    #: on the vehicles' own time (``--clock vehicle``), heard on the bus
    vehicle_time: bool = False


class ScanInbox:
    """Scans and looks for targets from the bus into the fuser; bad ones counted."""

    def __init__(self, fuser: Fuser) -> None:
        self.fuser = fuser
        self.malformed = 0

    def on_message(self, key: str, obj: dict[str, Any]) -> None:
        """A payload on ``coopnav/*/obstacles``."""
        if key == MAP_KEY:
            return  # our own output matches coopnav/*/obstacles too
        self._take(key, obj, scan_from_json, self.fuser.apply)

    def on_targets(self, key: str, obj: dict[str, Any]) -> None:
        """A payload on ``coopnav/*/targets``."""
        if key in (TRACKS_KEY, TRUTH_TARGETS_KEY):
            return  # our own output, and the SITL truth the node never reads
        self._take(key, obj, detections_from_json, self.fuser.apply_targets)

    def _take(self, key: str, obj: dict[str, Any], decode: Callable[[Any], Any],
              apply: Callable[[Any], None]) -> None:
        try:
            record = decode(obj)
        except SchemaError as exc:
            self.malformed += 1
            log.warning("dropped a payload on %s: %s", key, exc)
            return
        apply(record)


def run_fusion(opts: FusionOptions) -> int:
    """Run the node until SIGINT/SIGTERM; returns the exit status."""
    fuser = Fuser(opts.policy, 1.0 / opts.rate_hz)
    warm_up()  # the kernels' one-time load, before the first map is due
    inbox = ScanInbox(fuser)
    with Bus(opts.bus) as bus, open_clock(opts, bus) as clock, StopFlag() as stop:
        clock.subscribe(SCANS_KEY, inbox.on_message)
        clock.subscribe(TARGETS_KEY_PATTERN, inbox.on_targets)
        freeze_heap()
        log.info("fusion (%s) publishing %s and %s at %g Hz at most", opts.policy.value,
                 MAP_KEY, TRACKS_KEY, opts.rate_hz)
        log.info("%s ready in %.2f s", "fusion", process_age_s())
        clock.ready()
        while not stop.requested:
            before = clock.now_s
            t_s = clock.advance(lambda: stop.requested)  # the scans of the round applied
            if t_s is None:
                break
            if before is None and opts.rejoin:
                catch_up(bus, clock, inbox)
            t_work = round_start_s(isinstance(clock, LockstepClock), before, t_s)
            if t_work is not None and fuser.due(t_work):
                bus.publish(MAP_KEY, fuser.take_map(t_work, malformed_total(bus, inbox)))
            if t_work is not None and fuser.tracks_due(t_work):
                bus.publish(TRACKS_KEY, fuser.take_tracks(t_work, malformed_total(bus, inbox)))
            clock.done(t_s)
        fmap, tracker = fuser.map, fuser.tracker
        log.info("fusion stopped: %d scans, %d points, %d target looks, %d detections, "
                 "%d malformed payloads", fmap.scans_applied, fmap.points_applied,
                 tracker.scans_applied, tracker.detections_applied, malformed_total(bus, inbox))
    return 0


def catch_up(bus: Bus, clock: ParticipantClock, inbox: ScanInbox) -> None:
    """A rejoined node's first round: the scans and looks its join counted, from the
    recorder, applied in the order the node would have applied them."""
    counts = clock.join_totals if isinstance(clock, LockstepClock) else None
    if counts is None:
        return
    missed = fetch_history(bus, counts)
    for key, obj in missed:
        if key.endswith("/obstacles"):
            inbox.on_message(key, obj)
        else:
            inbox.on_targets(key, obj)
    log.info("fusion rejoined at t=%.1f s: %d scans and looks missed, applied", clock.now_s,
             len(missed))


def open_clock(opts: FusionOptions, bus: Bus) -> ParticipantClock:
    if opts.lockstep:
        return LockstepClock(bus, CLOCK_NAME, opts.rejoin)
    if opts.vehicle_time:
        return vehicle_clock(bus, opts.speedup, WALL_PERIOD_S)[0]
    return WallClock(bus, opts.speedup, opts.epoch_wall_s, WALL_PERIOD_S)


def malformed_total(bus: Bus, inbox: ScanInbox) -> int:
    return inbox.malformed + sum(bus.malformed.values())
