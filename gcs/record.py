"""``coopnav record --out FILE.mcap``: the recorder.

Subscribes ``coopnav/**`` and writes every message to an MCAP log (:mod:`gcs.mcaplog`): one
channel per key with the JSON Schema of its kind, the payload's bytes as they were on the bus,
plus the Foxglove channels derived from them (:mod:`gcs.foxglove`) and, at the start, the true
obstacles and goals as a Foxglove scene. Flushes the log four times a simulated second, so a
recorder killed with SIGKILL loses well under the last second; SIGINT and SIGTERM close it
cleanly.
"""

from __future__ import annotations

import logging
import queue
import time
from dataclasses import dataclass
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

from vehicles.clock import SimClock
from vehicles.scenario import Scenario, load_scenario, resolve_scenario
from vehicles.signals import StopFlag, freeze_heap
from fusion.bus import Bus, BusConfig, PayloadError, encode_payload

from gcs import foxglove
from gcs.mcaplog import MAX_TIME_S, LogWriter, bus_schema

log = logging.getLogger(__name__)

RECORD_KEY = "coopnav/**"
#: the least simulated time between two messages of these Foxglove topics (per vehicle): the
#: vehicles' bodies and fields of view are fixed in their own frames and follow /tf, and a
#: fused map a second is as much as a viewer needs; the bus messages are all kept
FOXGLOVE_PERIOD_S = {"/foxglove/vehicles": 5.0, "/foxglove/map": 1.0}


@dataclass(frozen=True)
class RecordOptions:
    out: Path
    bus: BusConfig = BusConfig()
    speedup: float = 1.0
    epoch_wall_s: float | None = None
    scenario: str | None = None
    planner: str = ""
    seed: int | None = None
    #: simulated seconds between flushes of the log
    flush_period_s: float = 0.25


def software_version() -> str:
    try:
        return importlib_metadata.version("coopnav")
    except importlib_metadata.PackageNotFoundError:
        return "unknown"


def run_metadata(opts: RecordOptions, scenario: Scenario | None, epoch_wall_s: float
                 ) -> dict[str, str]:
    return {"scenario": scenario.name if scenario else "", "scenario_source": opts.scenario or "",
            "planner": opts.planner, "speedup": f"{opts.speedup:g}",
            "seed": "" if opts.seed is None else str(opts.seed),
            "software": f"coopnav {software_version()}", "epoch_wall_s": repr(epoch_wall_s),
            "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(epoch_wall_s))}


class Inbox:
    """Messages taken on zenoh's threads, stamped with the simulated time they arrived."""

    def __init__(self, clock: SimClock) -> None:
        self.clock = clock
        self.queue: queue.SimpleQueue[tuple[float, str, dict[str, Any], bytes]] = \
            queue.SimpleQueue()

    def on_message(self, key: str, obj: dict[str, Any], data: bytes) -> None:
        self.queue.put((self.clock.now(), key, obj, data))


class Recording:
    """The recorder's core: each bus message into the log as it came, with the Foxglove
    messages derived from it."""

    def __init__(self, writer: LogWriter, scenario: Scenario | None) -> None:
        self.writer = writer
        self.scenario = scenario
        self.vehicles_by_sysid: dict[int, str] = {}
        self._last_foxglove_s: dict[tuple[str, str], float] = {}
        self.converted = 0
        self.conversion_errors = 0
        #: messages that could not be written at all (logged)
        self.record_errors = 0

    def start(self, t_s: float) -> None:
        """The static scene: true obstacles, goals and the arena."""
        if self.scenario is not None:
            self._write_foxglove([("/foxglove/obstacles",
                                   foxglove.scene_obstacles(self.scenario, t_s))], t_s)

    def record(self, t_s: float, key: str, obj: dict[str, Any], data: bytes) -> None:
        stamp = obj.get("stamp_s")
        publish = float(stamp) if isinstance(stamp, (int, float)) and not isinstance(stamp, bool) \
            and 0.0 <= stamp <= MAX_TIME_S else None
        self.writer.write(key, t_s, data, bus_schema(key), publish)
        if obj.get("vehicle") and isinstance(obj.get("sysid"), int):
            self.vehicles_by_sysid.setdefault(obj["sysid"], str(obj["vehicle"]))
        if self.scenario is None:
            return
        try:
            out = foxglove.convert(key, obj, self.scenario, self.vehicles_by_sysid)
        except Exception:  # a converter bug must not cost the log its bus messages
            self.conversion_errors += 1
            log.exception("recorder: no Foxglove message for %s", key)
            return
        self._write_foxglove(out, t_s, publish, str(obj.get("vehicle", "")))

    def _write_foxglove(self, out: list[tuple[str, dict]], t_s: float,
                        publish: float | None = None, vehicle: str = "") -> None:
        for topic, message in out:
            period = FOXGLOVE_PERIOD_S.get(topic)
            if period is not None:
                last = self._last_foxglove_s.get((topic, vehicle), -float("inf"))
                if t_s - last < period:
                    continue
                self._last_foxglove_s[(topic, vehicle)] = t_s
            try:
                data = encode_payload(message)
            except PayloadError as exc:
                self.conversion_errors += 1
                log.warning("recorder: %s not written: %s", topic, exc)
                continue
            self.writer.write(topic, t_s, data, foxglove.SCHEMAS[foxglove.channel_schema(topic)],
                              publish)
            self.converted += 1


class Flusher:
    """Flushes the log once ``period_s`` of simulated time has passed since the last flush."""

    def __init__(self, writer: LogWriter, clock: SimClock, period_s: float) -> None:
        self.writer, self.clock, self.period_s = writer, clock, period_s
        self.next_s = clock.now() + period_s

    def __call__(self) -> None:
        now = self.clock.now()
        if now >= self.next_s:
            self.writer.flush()
            self.next_s = max(self.next_s + self.period_s, now)

    def wait_s(self) -> float:
        """Wall seconds until the next flush is due."""
        return max(self.clock.wall_seconds(self.next_s - self.clock.now()), 0.0)


def drain(inbox: Inbox, recording: Recording, flush: Flusher) -> int:
    """Record everything that has arrived, flushing whenever a flush falls due in between
    (so a long stretch of messages does not hold a flush back)."""
    n = 0
    while True:
        try:
            t_s, key, obj, data = inbox.queue.get_nowait()
        except queue.Empty:
            return n
        try:
            recording.record(t_s, key, obj, data)
        except Exception:  # no message may cost the log the ones after it
            recording.record_errors += 1
            log.exception("recorder: a message on %s not recorded", key)
        flush()
        n += 1


def run_recorder(opts: RecordOptions) -> int:
    """Record until SIGINT/SIGTERM; returns the exit status."""
    scenario = load_scenario(opts.scenario) if opts.scenario else None
    text = resolve_scenario(opts.scenario).read_text() if opts.scenario else None
    epoch = opts.epoch_wall_s or time.time()
    clock = SimClock(opts.speedup, epoch)
    inbox = Inbox(clock)
    # the log closes before the bus does (a zenoh session's close can take a while when its
    # peers are going away too)
    with Bus(opts.bus) as bus, \
            LogWriter(opts.out, run_metadata(opts, scenario, epoch), text) as writer, \
            StopFlag() as stop:
        recording = Recording(writer, scenario)
        recording.start(max(clock.now(), 0.0))
        freeze_heap()
        bus.subscribe(RECORD_KEY, inbox.on_message, with_bytes=True)
        log.info("recording %s to %s", RECORD_KEY, opts.out)
        flush = Flusher(writer, clock, opts.flush_period_s)
        while not stop.requested:
            drain(inbox, recording, flush)
            flush()
            time.sleep(min(0.02, max(flush.wait_s(), 0.001)))
        drain(inbox, recording, flush)
        bad = sum(bus.malformed.values())
    log.info("recorded %d messages (%d Foxglove) to %s; %d malformed payloads dropped",
             writer.messages, recording.converted, opts.out, bad)
    print(f"record: {writer.messages} messages in {opts.out}", flush=True)
    return 0
