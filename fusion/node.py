"""``coopnav fusion``: the fusion node.

Subscribes every vehicle's scans (``coopnav/*/obstacles``), applies each scan once to the fused
obstacle map (duplicates by vehicle, sensor and sequence number are ignored; late scans are
still applied), and publishes the map on ``coopnav/map/obstacles`` at ``rate_hz`` simulated
hertz. A malformed payload is dropped, counted and logged; the node keeps running. SIGINT and
SIGTERM close the zenoh session cleanly.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from dataclasses import dataclass
from typing import Any

from vehicles.clock import SimClock
from vehicles.sensors import Scan
from vehicles.signals import StopFlag, freeze_heap
from fusion.bus import Bus, BusConfig
from fusion.kernels import warm_up
from fusion.obstacle_map import ObstacleMap, Policy
from fusion.schemas import MAP_KEY, SchemaError, map_to_json, scan_from_json

log = logging.getLogger(__name__)

SCANS_KEY = "coopnav/*/obstacles"


@dataclass(frozen=True)
class FusionOptions:
    policy: Policy = Policy.KALMAN
    rate_hz: float = 2.0
    bus: BusConfig = BusConfig()
    speedup: float = 1.0
    epoch_wall_s: float | None = None


class ScanInbox:
    """Scans decoded on zenoh's threads, handed to the main loop; bad ones counted."""

    def __init__(self) -> None:
        self.queue: queue.Queue[Scan] = queue.Queue()
        self._lock = threading.Lock()
        self.malformed = 0

    def on_message(self, key: str, obj: dict[str, Any]) -> None:
        if key == MAP_KEY:
            return  # our own output matches coopnav/*/obstacles too
        try:
            scan = scan_from_json(obj)
        except SchemaError as exc:
            with self._lock:
                self.malformed += 1
            log.warning("dropped a payload on %s: %s", key, exc)
            return
        self.queue.put(scan)


def run_fusion(opts: FusionOptions) -> int:
    """Run the node until SIGINT/SIGTERM; returns the exit status."""
    fmap = ObstacleMap(opts.policy)
    warm_up()  # the kernels' one-time load, before the first map is due
    freeze_heap()
    clock = SimClock(opts.speedup, opts.epoch_wall_s or time.time())
    inbox = ScanInbox()
    period_s = 1.0 / opts.rate_hz
    with Bus(opts.bus) as bus, StopFlag() as stop:
        bus.subscribe(SCANS_KEY, inbox.on_message)
        log.info("fusion (%s) publishing %s at %g Hz", opts.policy.value, MAP_KEY, opts.rate_hz)
        next_publish_s = clock.now()
        while not stop.requested:
            apply_new_scans(inbox, fmap)
            if clock.now() >= next_publish_s:
                publish_map(bus, fmap, inbox, clock.now())
                next_publish_s += period_s
            time.sleep(min(0.01, max(clock.wall_seconds(next_publish_s - clock.now()), 0.0)))
        log.info("fusion stopped: %d scans, %d points, %d malformed payloads",
                 fmap.scans_applied, fmap.points_applied, malformed_total(bus, inbox))
    return 0


def apply_new_scans(inbox: ScanInbox, fmap: ObstacleMap) -> None:
    while True:
        try:
            scan = inbox.queue.get_nowait()
        except queue.Empty:
            return
        fmap.apply(scan)


def malformed_total(bus: Bus, inbox: ScanInbox) -> int:
    return inbox.malformed + sum(bus.malformed.values())


def publish_map(bus: Bus, fmap: ObstacleMap, inbox: ScanInbox, t_s: float) -> None:
    bus.publish(MAP_KEY, map_to_json(t_s, fmap.policy.value, fmap.scans_applied,
                                     fmap.points_applied, malformed_total(bus, inbox),
                                     fmap.features()))
