"""coopnav's MCAP logs: the layout, the writer the recorder uses, and a reader that also reads the
log of a writer that was killed.

Layout
------
- One channel per zenoh key: topic = the key, message encoding ``json``, the payload's bytes as
  they were on the bus. The channel's schema (encoding ``jsonschema``) is the JSON Schema of the
  key's message kind (:func:`fusion.bus.schemas.kind_of_key`), named by its title
  (``coopnav.ObstacleScan``, ``coopnav.Plan``, ...); a key with no kind of its own gets
  ``coopnav.Json`` (any JSON object).
- Foxglove channels (``/foxglove/...``, ``/tf``) derived from those, with the schemas of
  :mod:`gcs.log.foxglove`.
- Times: ``log_time`` is the simulated time at which the recorder received the message,
  ``publish_time`` the message's own ``stamp_s`` where it has one (else the same), both in
  nanoseconds since the run's start.
- A metadata record ``coopnav.run`` (scenario, planner, speedup, seed, software version, the
  start epoch) and the scenario file as the attachment ``scenario.toml``, both written first,
  so that a log cut short still holds them.
- zstd chunks, flushed by the recorder at least once a simulated second: a writer killed with
  SIGKILL loses at most the chunk in progress.
"""

from __future__ import annotations

import io
import json
import logging
import re
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import zstandard
from mcap import records
from mcap.exceptions import EndOfFile, McapError
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from fusion.bus.schemas import kind_of_key, schema_of
from vehicles.scenario import Scenario, ScenarioError, parse_scenario

log = logging.getLogger(__name__)

RUN_METADATA = "coopnav.run"
SCENARIO_ATTACHMENT = "scenario.toml"
ANY_JSON_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "coopnav.Json", "description": "a JSON object with no schema of its own",
    "type": "object"}
_NS = 1_000_000_000


class LogError(Exception):
    """A file that is not a coopnav MCAP log (one line: the file and what is wrong)."""


#: the latest time a log holds (simulated seconds): far beyond any run, within MCAP's uint64 ns
MAX_TIME_S = 1e9


def _ns(t_s: float) -> int:
    """Simulated seconds as MCAP nanoseconds, clamped to [0, MAX_TIME_S] (NaN as 0)."""
    t = float(t_s)
    if not t > 0.0:
        return 0
    return int(round(min(t, MAX_TIME_S) * _NS))


def bus_schema(topic: str) -> dict[str, Any]:
    """The JSON Schema a bus key's channel is recorded with."""
    kind = kind_of_key(topic)
    return ANY_JSON_SCHEMA if kind is None else schema_of(kind)


class LogWriter:
    """An MCAP file of the layout above, written as messages come (a context manager).

    ``metadata`` are the run's facts (string values), ``scenario_text`` the scenario file."""

    def __init__(self, path: Path, metadata: dict[str, str], scenario_text: str | None = None
                 ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: BinaryIO = self.path.open("wb")
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="coopnav")
        self._writer.add_metadata(RUN_METADATA, {k: str(v) for k, v in metadata.items()})
        if scenario_text is not None:
            self._writer.add_attachment(0, 0, SCENARIO_ATTACHMENT, "application/toml",
                                        scenario_text.encode("utf-8"))
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        self.messages = 0
        self._closed = False
        self._writer.flush()

    def _channel(self, topic: str, schema: dict[str, Any]) -> int:
        channel = self._channels.get(topic)
        if channel is None:
            name = schema.get("title", "coopnav.Json")
            schema_id = self._schemas.get(name)
            if schema_id is None:
                schema_id = self._writer.register_schema(
                    name=name, encoding="jsonschema", data=json.dumps(schema).encode("utf-8"))
                self._schemas[name] = schema_id
            channel = self._writer.register_channel(topic=topic, message_encoding="json",
                                                    schema_id=schema_id)
            self._channels[topic] = channel
        return channel

    def write(self, topic: str, log_time_s: float, data: bytes, schema: dict[str, Any],
              publish_time_s: float | None = None) -> None:
        """One message of ``topic`` (JSON bytes ``data``) on its channel of ``schema``."""
        channel = self._channel(topic, schema)
        seq = self._sequence.get(channel, 0)
        self._sequence[channel] = seq + 1
        self._writer.add_message(channel, log_time=_ns(log_time_s),
                                 publish_time=_ns(log_time_s if publish_time_s is None
                                                  else publish_time_s),
                                 data=data, sequence=seq)
        self.messages += 1

    def flush(self) -> None:
        """Write out the chunk in progress (what a killed writer would otherwise lose)."""
        self._writer.flush()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._writer.finish()
        self._file.close()

    def __enter__(self) -> "LogWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class LogMessage:
    topic: str
    log_time_s: float
    publish_time_s: float
    schema_name: str
    data: dict[str, Any]


@dataclass(frozen=True)
class RunLog:
    """What a log holds, in log-time order. ``complete`` is False for a log whose writer did
    not finish it (killed): ``problem`` then says where it ends."""

    path: Path
    messages: tuple[LogMessage, ...]
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    complete: bool
    problem: str = ""
    #: messages whose bytes were not a JSON object (skipped)
    undecodable: int = 0
    _by_topic: dict[str, list[LogMessage]] = field(default_factory=dict, repr=False,
                                                  compare=False)

    def __post_init__(self) -> None:
        for m in self.messages:
            self._by_topic.setdefault(m.topic, []).append(m)

    @property
    def run(self) -> dict[str, str]:
        return self.metadata.get(RUN_METADATA, {})

    def topics(self) -> dict[str, int]:
        """Topic -> message count."""
        return {t: len(ms) for t, ms in sorted(self._by_topic.items())}

    def on(self, pattern: str) -> list[LogMessage]:
        """The messages of the topics matching ``pattern`` (``*`` any characters but ``/``,
        ``**`` any), in log-time order."""
        if pattern in self._by_topic:
            return list(self._by_topic[pattern])
        rx = re.compile(_glob_regex(pattern))
        return [m for m in self.messages if rx.fullmatch(m.topic)]

    def scenario(self) -> Scenario:
        """The scenario the run flew, from the log's attachment."""
        data = self.attachments.get(SCENARIO_ATTACHMENT)
        if data is None:
            raise LogError(f"{self.path}: no {SCENARIO_ATTACHMENT} attachment")
        try:
            return parse_scenario(data.decode("utf-8"), f"{self.path}:{SCENARIO_ATTACHMENT}")
        except (UnicodeDecodeError, ScenarioError) as exc:
            raise LogError(f"{self.path}: the scenario attachment is unreadable: {exc}") \
                from None

    @property
    def end_s(self) -> float:
        return self.messages[-1].log_time_s if self.messages else 0.0


def _glob_regex(pattern: str) -> str:
    """A zenoh-style key pattern as a regular expression: ``**`` any chunks, ``*`` one."""
    out = []
    i = 0
    while i < len(pattern):
        if pattern.startswith("**", i):
            out.append(".*")
            i += 2
        elif pattern[i] == "*":
            out.append("[^/]*")
            i += 1
        else:
            out.append(re.escape(pattern[i]))
            i += 1
    return "".join(out)


def read_log(path: Path | str) -> RunLog:
    """Every message of the log at ``path``, with its metadata and attachments; a log cut short
    (its writer killed) is read up to its last complete chunk, ``complete`` False.

    Raises LogError for a file that cannot be read or is not MCAP."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise LogError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if not data.startswith(b"\x89MCAP0\r\n"):
        raise LogError(f"{path}: not an MCAP file (no MCAP magic at the start)")
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    messages: list[LogMessage] = []
    metadata: dict[str, dict[str, str]] = {}
    attachments: dict[str, bytes] = {}
    complete, problem, undecodable = False, "", 0
    reader = StreamReader(io.BytesIO(data), skip_magic=False, emit_chunks=False,
                          validate_crcs=True)
    try:
        for rec in reader.records:
            if isinstance(rec, records.Schema):
                schemas[rec.id] = rec.name
            elif isinstance(rec, records.Channel):
                channels[rec.id] = (rec.topic, schemas.get(rec.schema_id, ""))
            elif isinstance(rec, records.Message):
                topic, schema = channels.get(rec.channel_id, ("?", ""))
                try:
                    obj = json.loads(rec.data)
                except (UnicodeDecodeError, json.JSONDecodeError, RecursionError):
                    obj = None
                if not isinstance(obj, dict):
                    undecodable += 1
                    continue
                messages.append(LogMessage(topic, rec.log_time / _NS, rec.publish_time / _NS,
                                           schema, obj))
            elif isinstance(rec, records.Metadata):
                metadata[rec.name] = dict(rec.metadata)
            elif isinstance(rec, records.Attachment):
                attachments[rec.name] = bytes(rec.data)
            elif isinstance(rec, records.Footer):
                complete = True
    except (McapError, struct.error, EOFError, ValueError, zstandard.ZstdError) as exc:
        reason = type(exc).__name__ if not str(exc) else str(exc)
        end = messages[-1].log_time_s if messages else 0.0
        if isinstance(exc, (EndOfFile, struct.error, EOFError)):
            log.debug("%s ends early: %s", path, reason)
            problem = f"the log ends early: its writer did not finish it; read up to t = {end:.1f} s"
        else:  # bytes that are there but wrong
            problem = (f"the log is damaged ({reason}); read up to t = {end:.1f} s, where the "
                       f"damage begins")
    if not complete and not problem:
        problem = "the log has no footer: its writer did not finish it"
    messages.sort(key=lambda m: m.log_time_s)
    return RunLog(path, tuple(messages), metadata, attachments, complete, problem, undecodable)
