"""``coopnav record --out FILE.mcap``: the recorder.

Subscribes ``coopnav/**`` and writes every message to an MCAP log (:mod:`gcs.log.mcaplog`): one
channel per key with the JSON Schema of its kind, the payload's bytes as they were on the bus,
plus the Foxglove channels derived from them (:mod:`gcs.log.foxglove`) and, at the start, the true
obstacles and goals as a Foxglove scene. Flushes the log four times a simulated second, so a
recorder killed with SIGKILL loses well under the last second; SIGINT and SIGTERM close it
cleanly. It keeps every scan and look for targets, for a fusion node that restarts
(:mod:`gcs.log.history`). A message's log time is the simulated time it was taken in (on the lockstep clock of
``coopnav run``: the start of the round after the one it was sent in), its publish time the
stamp it carries. The lockstep clock's own keys are not recorded.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

from vehicles.scenario import Scenario, load_scenario, resolve_scenario
from vehicles.clock import round_start_s
from vehicles.signals import StopFlag, freeze_heap, process_age_s
from fusion.bus.session import Bus, PayloadError, encode_payload
from fusion.bus.config import BusConfig
from fusion.clock.participant import LockstepClock, ParticipantClock
from fusion.clock.wall import WallClock, vehicle_clock

from gcs.log import foxglove, foxglove_schemas
from gcs.log.history import HISTORY_KEY, History
from gcs.log.mcaplog import MAX_TIME_S, LogWriter, bus_schema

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
    #: on the lockstep clock of a run, else on the wall clock
    lockstep: bool = False
    #: on the vehicles' own time (``--clock vehicle``), heard on the bus
    vehicle_time: bool = False

#: the participant's name on the lockstep clock
CLOCK_NAME = "record"


def software_version() -> str:
    try:
        return importlib_metadata.version("coopnav")
    except importlib_metadata.PackageNotFoundError:
        return "unknown"


def speedup_text(speedup: float) -> str:
    """A speedup as the command line takes it: K, or "max"."""
    return "max" if math.isinf(speedup) else f"{speedup:g}"


def run_metadata(opts: RecordOptions, scenario: Scenario | None, epoch_wall_s: float
                 ) -> dict[str, str]:
    return {"scenario": scenario.name if scenario else "", "scenario_source": opts.scenario or "",
            "planner": opts.planner, "speedup": speedup_text(opts.speedup),
            "seed": "" if opts.seed is None else str(opts.seed),
            "software": f"coopnav {software_version()}", "epoch_wall_s": repr(epoch_wall_s),
            "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(epoch_wall_s))}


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
        vehicle = str(obj.get("vehicle", ""))
        try:
            out = foxglove.convert(key, obj, self.scenario, self.vehicles_by_sysid,
                                   lambda topic: self._due(topic, vehicle, t_s))
        except Exception:  # a converter bug must not cost the log its bus messages
            self.conversion_errors += 1
            log.exception("recorder: no Foxglove message for %s", key)
            return
        self._write_foxglove(out, t_s, publish, vehicle)

    def _due(self, topic: str, vehicle: str, t_s: float) -> bool:
        """Whether a thinned Foxglove topic (FOXGLOVE_PERIOD_S) is due again at ``t_s``."""
        period = FOXGLOVE_PERIOD_S.get(topic)
        return period is None or \
            t_s - self._last_foxglove_s.get((topic, vehicle), -math.inf) >= period

    def _write_foxglove(self, out: list[tuple[str, dict]], t_s: float,
                        publish: float | None = None, vehicle: str = "") -> None:
        for topic, message in out:
            if not self._due(topic, vehicle, t_s):
                continue
            if topic in FOXGLOVE_PERIOD_S:
                self._last_foxglove_s[(topic, vehicle)] = t_s
            try:
                data = encode_payload(message)
            except PayloadError as exc:
                self.conversion_errors += 1
                log.warning("recorder: %s not written: %s", topic, exc)
                continue
            self.writer.write(topic, t_s, data, foxglove_schemas.SCHEMAS[foxglove_schemas.channel_schema(topic)],
                              publish)
            self.converted += 1


class Flusher:
    """Flushes the log once ``period_s`` of simulated time has passed since the last flush."""

    def __init__(self, writer: LogWriter, period_s: float) -> None:
        self.writer, self.period_s = writer, period_s
        self.next_s = period_s

    def __call__(self, t_s: float) -> None:
        if t_s >= self.next_s:
            self.writer.flush()
            self.next_s = max(self.next_s + self.period_s, t_s)


class Taker:
    """Each bus message into the recording at the recorder's current simulated time; no
    message may cost the log the ones after it."""

    def __init__(self, recording: Recording, flush: Flusher) -> None:
        self.recording, self.flush = recording, flush
        self.t_s = 0.0
        self.taken = 0

    def on_message(self, key: str, obj: dict[str, Any], data: bytes) -> None:
        try:
            self.recording.record(self.t_s, key, obj, data)
        except Exception:
            self.recording.record_errors += 1
            log.exception("recorder: a message on %s not recorded", key)
        self.taken += 1
        self.flush(self.t_s)


def open_clock(opts: RecordOptions, bus: Bus) -> ParticipantClock:
    if opts.lockstep:
        return LockstepClock(bus, CLOCK_NAME)
    if opts.vehicle_time:
        return vehicle_clock(bus, opts.speedup, opts.flush_period_s / 2)[0]
    return WallClock(bus, opts.speedup, opts.epoch_wall_s, opts.flush_period_s / 2)


def run_recorder(opts: RecordOptions) -> int:
    """Record until SIGINT/SIGTERM; returns the exit status."""
    scenario = load_scenario(opts.scenario) if opts.scenario else None
    text = resolve_scenario(opts.scenario).read_text() if opts.scenario else None
    epoch = opts.epoch_wall_s or time.time()
    # the log closes before the bus does (a zenoh session's close can take a while when its
    # peers are going away too)
    with Bus(opts.bus) as bus, \
            LogWriter(opts.out, run_metadata(opts, scenario, epoch), text) as writer, \
            open_clock(opts, bus) as clock, StopFlag() as stop:
        recording = Recording(writer, scenario)
        recording.start(0.0)
        flush = Flusher(writer, opts.flush_period_s)
        taker = Taker(recording, flush)
        clock.subscribe(RECORD_KEY, taker.on_message, with_bytes=True)
        # for a participant that restarts (coopnav/record/history): kept as they arrive, not a
        # round later as recorded, so that the scans of the round a restart holds the world in
        # are there too. The queryable last: once it answers, both subscriptions are there
        history = History()
        bus.subscribe(RECORD_KEY, lambda key, obj, data: history.add(key, data), with_bytes=True)
        bus.queryable(HISTORY_KEY, history.payload)
        freeze_heap()
        log.info("recording %s to %s", RECORD_KEY, opts.out)
        log.info("%s ready in %.2f s", "record", process_age_s())
        clock.ready()
        while not stop.requested:
            before = clock.now_s
            taker.t_s = max(before or 0.0, 0.0)
            # the round's messages recorded, after its done (the log feeds nobody in the run)
            t_s = clock.advance(lambda: stop.requested, done_first=True) \
                if isinstance(clock, LockstepClock) else clock.advance(lambda: stop.requested)
            if t_s is None:
                break
            flush(max(round_start_s(isinstance(clock, LockstepClock), before, t_s) or 0.0, 0.0))
        taker.t_s = max(clock.now_s or 0.0, 0.0)
        clock.drain()  # the last words of the others (a ground station's end, say)
        # each malformed payload is counted by both subscriptions of coopnav/** (the log's and
        # the history's)
        bad = sum(bus.malformed.values()) // 2
    log.info("recorded %d messages (%d Foxglove) to %s; %d malformed payloads dropped",
             writer.messages, recording.converted, opts.out, bad)
    print(f"record: {writer.messages} messages in {opts.out}", flush=True)
    return 0
