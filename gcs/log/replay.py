"""``coopnav replay LOG.mcap``: a recorded run's measures (:mod:`gcs.log.measures`), figure
(:mod:`gcs.log.scene`), tables and playback, from its log alone.

- :func:`write_csv` writes one CSV table per channel.
- :func:`publish_log` plays the bus messages back onto zenoh in (scaled) simulated time.
- :func:`run_replay` does what the command line asks for (the only function that prints).

Frames: local ENU metres (x east, y north, origin at the arena's bottom-left corner), yaw in
radians counter-clockwise from east. The figure and the playback use the log time (the simulated
time the recorder received a message), the log's own time axis.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol



from gcs.log.mcaplog import LogError, LogMessage, RunLog, read_log
from gcs.log.scene import plot_at

if TYPE_CHECKING:
    from fusion.bus.config import BusConfig

log = logging.getLogger(__name__)
from gcs.log.measures import BUS_PREFIX, format_measures, measures

def _flatten(obj: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested dicts as dotted names; lists (and empty dicts) as JSON text."""
    out: dict[str, Any] = {}
    for key, value in obj.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and value:
            out.update(_flatten(value, f"{name}."))
        elif isinstance(value, (list, dict)):
            out[name] = json.dumps(value, separators=(",", ":"))
        elif value is None:
            out[name] = ""
        elif isinstance(value, bool):
            out[name] = "true" if value else "false"
        else:
            out[name] = value
    return out


def csv_name(topic: str) -> str:
    """The CSV file name of a topic: "/" as "__", plus ".csv"."""
    return topic.replace("/", "__") + ".csv"


def write_csv(run_log: RunLog, out_dir: Path) -> list[Path]:
    """One CSV file per topic in ``out_dir`` (see :func:`csv_name`): columns ``log_time_s``
    and the payloads' fields flattened (the union over the topic's messages, in the order
    first seen), one row per message in log-time order. Returns the files written."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    by_topic: dict[str, list[LogMessage]] = {}
    for m in run_log.messages:
        by_topic.setdefault(m.topic, []).append(m)
    written = []
    for topic, msgs in sorted(by_topic.items()):
        rows = [_flatten(m.data) for m in msgs]
        columns: dict[str, None] = {"log_time_s": None}
        for row in rows:
            columns.update(dict.fromkeys(row))
        path = out_dir / csv_name(topic)
        with path.open("w", newline="", encoding="utf-8") as f:
            writer = csv.DictWriter(f, fieldnames=list(columns), restval="",
                                    extrasaction="ignore")
            writer.writeheader()
            for m, row in zip(msgs, rows):
                writer.writerow({"log_time_s": repr(m.log_time_s), **row})
        written.append(path)
    return written


# ============================================================================ playback


class Publisher(Protocol):
    def publish(self, key: str, payload: dict[str, Any]) -> None: ...


def publish_log(run_log: RunLog, bus: Publisher, speedup: float = 1.0,
                clock: Callable[[], float] = time.monotonic,
                sleep: Callable[[float], None] = time.sleep) -> int:
    """Publish every bus message of the log (topics "coopnav/...") on ``bus``, each
    (log time - the first one's) / ``speedup`` wall seconds after playback starts; returns
    how many were published."""
    if not speedup > 0 or not math.isfinite(speedup):
        raise ValueError(f"speedup must be a finite number > 0, not {speedup!r}")
    msgs = [m for m in run_log.messages if m.topic.startswith(BUS_PREFIX)]
    if not msgs:
        return 0
    t0 = msgs[0].log_time_s
    wall0 = clock()
    for m in msgs:
        delay = wall0 + (m.log_time_s - t0) / speedup - clock()
        if delay > 0:
            sleep(delay)
        bus.publish(m.topic, m.data)
    return len(msgs)


# ============================================================================ entry point

#: at most this long (wall s) the playback waits for a session to subscribe to its first
#: message's key before it starts (zenoh drops what nobody subscribes to)
PUBLISH_SUBSCRIBER_WALL_S = 10.0


@dataclass(frozen=True)
class ReplayOptions:
    log: Path
    plot: Path | None = None
    at_s: float | None = None
    csv_dir: Path | None = None
    publish: bool = False
    speedup: float = 1.0
    bus: "BusConfig | None" = None


def run_replay(opts: ReplayOptions, out: Callable[[str], Any] = print) -> int:
    """``coopnav replay``: read the log (LogError propagates), print its measures, then draw,
    write CSV and publish as asked, printing where each went. Returns 0, also for a log cut
    short (which the measures report)."""
    run_log = read_log(opts.log)
    if opts.at_s is not None and not 0.0 <= opts.at_s <= run_log.end_s:
        raise LogError(f"--at {opts.at_s:g}: expected a simulated time within the log, 0 to "
                       f"{run_log.end_s:.1f} s")
    try:
        out(format_measures(measures(run_log)))
    except LogError as exc:  # a log recorded without its scenario: tables and playback only
        if not run_log.complete:
            out(f"log incomplete: {run_log.problem}")
        out(f"no measures: {exc}")
        if opts.plot is not None:
            raise
    if opts.plot is not None:
        at = f" at t = {opts.at_s:.1f} s" if opts.at_s is not None else ""
        out(f"figure{at}: {plot_at(run_log, opts.plot, opts.at_s)}")
    if opts.csv_dir is not None:
        files = write_csv(run_log, opts.csv_dir)
        out(f"csv: {len(files)} tables in {opts.csv_dir}")
    if opts.publish:
        from fusion.bus.session import Bus, wait_for_subscriber
        from fusion.bus.config import BusConfig

        with Bus(opts.bus or BusConfig()) as bus:
            first = next((m.topic for m in run_log.messages if m.topic.startswith(BUS_PREFIX)),
                         None)
            if first is not None and not wait_for_subscriber(bus, first,
                                                             PUBLISH_SUBSCRIBER_WALL_S):
                out(f"replay: nobody subscribes to {first} after "
                    f"{PUBLISH_SUBSCRIBER_WALL_S:g} s; playing back all the same")
            n = publish_log(run_log, bus, opts.speedup)
        out(f"published {n} messages at speedup {opts.speedup:g}")
    return 0


__all__ = ["ReplayOptions", "csv_name", "publish_log", "run_replay", "write_csv"]
