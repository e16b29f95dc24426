"""The coopnav message bus: JSON dictionaries over zenoh publish/subscribe.

A :class:`Bus` is one zenoh session. It publishes ``dict`` payloads as compact UTF-8 JSON
(encoding ``application/json``) and hands every received payload to a callback as
``callback(key, obj)``. It adds no protocol of its own: any zenoh application can read
or write the same keys.

Modes and endpoints
-------------------
``BusConfig.mode`` is the zenoh mode:

* ``"peer"`` (the default): the session connects directly to other peers. It connects to the
  ``connect`` endpoints, accepts connections on the ``listen`` endpoints, and learns about
  further peers by gossip from the ones it reaches. Opening a peer session succeeds even when
  nothing listens on a ``connect`` endpoint yet; zenoh keeps retrying in the background.
* ``"client"``: the session keeps one connection to a router or peer from ``connect`` and
  routes everything through it. Opening fails (:class:`BusError`) when none can be reached,
  or when ``connect`` is empty and multicast scouting is off.

Endpoints are zenoh locators such as ``"tcp/127.0.0.1:7447"`` (``<protocol>/<address>``).
They are always given explicitly. A string without the ``<protocol>/<address>`` form is
rejected as soon as the :class:`BusConfig` is built; an unsupported protocol (``"foo/bar"``),
a missing port or a port already in use is rejected when the session opens. Both raise
:class:`BusError`.

When ``listen`` is empty, a peer listens on ``tcp/127.0.0.1:0``: an OS-chosen ephemeral port
on loopback only (zenoh's own default would be every interface, ``tcp/[::]:0``); a client
listens on nothing. Two such peers never collide, but no other session can be configured to
connect to them: the session that others connect to needs an explicit ``listen`` endpoint,
for example a free port on 127.0.0.1 picked at run time, and a peer that other machines must
reach needs a listen address on their network.

Authentication and the user's zenoh configuration
-------------------------------------------------
:class:`BusConfig` lives in :mod:`fusion.bus.config` (the session imports it from there): with a per-run
credentials file every session presents zenoh user-password credentials and requires them of
whoever connects, so a session without them cannot join; a user's own zenoh configuration file
(routers, TLS, access control) can be the base coopnav's settings apply to. See that module.

Multicast scouting is off by default
------------------------------------
zenoh can discover peers and routers by UDP multicast. In containers and CI
multicast is often dropped or not routed, and where it works it lets unrelated sessions (two
test runs, two developers on one LAN) find each other. ``multicast_scouting`` is therefore
``False`` unless asked for: sessions find each other only through their endpoints.

Scaling out
-----------
Across machines, run a zenoh router (``zenohd``) and point the sessions at it
(``connect=("tcp/<router-host>:7447",)``, in peer or client mode). Routing, discovery and
access control belong to zenoh; this module adds no relay or discovery of its own.

Delivery and failures
---------------------
Callbacks run on zenoh's threads, never the caller's. A payload that is not UTF-8 JSON
holding an object is dropped, counted per key in :attr:`Bus.malformed` (last reason in
:attr:`Bus.malformed_reasons`) and logged as one warning. An exception raised by a callback is
caught, counted per key in :attr:`Bus.callback_errors` and logged with its traceback; the
subscriber keeps delivering later messages. Delete samples carry no payload and are skipped.
Every successful :meth:`Bus.publish` is counted per key (:meth:`Bus.sent_counts`): the lockstep
clock (:mod:`fusion.clock.participant`) tells receivers how many messages to wait for.

:meth:`Bus.close` must be called (or the bus used as a context manager). zenoh-python runs each
callback subscriber on a non-daemon Python thread; while a subscriber is declared, interpreter
exit waits for that thread forever. ``close()`` undeclares every subscriber, then closes the
session.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable
from types import TracebackType
from typing import Any, Self

import numpy as np
import zenoh

from fusion.bus.config import (LOOPBACK_LISTEN, BusConfig, BusError, Mode, ZenohCredentials,
                               read_credentials_file, write_credentials_file,
                               zenoh_reason as _zenoh_reason)

__all__ = [
    "LOOPBACK_LISTEN",
    "Bus",
    "BusConfig",
    "BusError",
    "MessageCallback",
    "Mode",
    "PayloadError",
    "ZenohCredentials",
    "decode_payload",
    "encode_payload",
    "query",
    "read_credentials_file",
    "write_credentials_file",
]

log = logging.getLogger(__name__)

MessageCallback = Callable[..., None]
"""``callback(key, obj)``: the concrete key a message was put on and its decoded object (and,
for a subscription ``with_bytes``, ``callback(key, obj, data)`` with the payload's bytes)."""


class PayloadError(BusError):
    """A payload that cannot be encoded to, or decoded from, a JSON object."""


# --------------------------------------------------------------------------- payloads


def _json_default(obj: Any) -> Any:
    """``json.dumps`` hook: numpy arrays become lists, numpy scalars Python scalars."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def encode_payload(payload: dict[str, Any]) -> bytes:
    """``payload`` as compact UTF-8 JSON.

    numpy arrays and scalars are converted. The JSON is strict (RFC 8259): NaN and infinities
    are rejected, so encode a missing value as ``None``.

    Raises:
        PayloadError: ``payload`` is not a dict, or holds a value JSON cannot represent.
    """
    if not isinstance(payload, dict):
        raise PayloadError(f"payload must be a dict, not {type(payload).__name__}")
    try:
        text = json.dumps(payload, separators=(",", ":"), ensure_ascii=False,
                          allow_nan=False, default=_json_default)
    except (TypeError, ValueError) as exc:
        raise PayloadError(f"payload is not JSON serialisable: {exc}") from exc
    return text.encode("utf-8")


_JSON_TYPE_NAMES = {list: "array", str: "string", int: "number", float: "number",
                    bool: "boolean", type(None): "null"}


def decode_payload(data: bytes) -> dict[str, Any]:
    """The JSON object in ``data`` (UTF-8).

    Raises:
        PayloadError: with a short reason, when ``data`` is not UTF-8, not JSON, or JSON that
            is not an object.
    """
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise PayloadError(f"not UTF-8 ({exc.reason} at byte {exc.start})") from exc
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PayloadError(f"invalid JSON ({exc.msg} at char {exc.pos})") from exc
    except RecursionError as exc:
        raise PayloadError("invalid JSON (nested too deeply)") from exc
    except ValueError as exc:  # an integer of more digits than Python reads (4300)
        raise PayloadError(f"invalid JSON ({exc})") from exc
    if not isinstance(obj, dict):
        kind = _JSON_TYPE_NAMES.get(type(obj), type(obj).__name__)
        raise PayloadError(f"JSON {kind} is not an object")
    return obj


# --------------------------------------------------------------------------- bus


#: keys with a declared publisher of their own, per bus (the rest go through session puts)
MAX_PUBLISHERS = 1024
#: a put waits for room in a full transmission queue rather than being dropped (zenoh's
#: default for data): on the lockstep clock a message counted as sent must arrive, or its
#: receiver would hold the world; a slow subscriber slows its publishers instead
CONGESTION = zenoh.CongestionControl.BLOCK


#: how often :func:`wait_for_subscriber` looks again (wall s)
MATCHING_POLL_WALL_S = 0.01


class _SessionPut:
    """A put on ``key`` through the session, for keys beyond MAX_PUBLISHERS."""

    def __init__(self, session: zenoh.Session, key: str) -> None:
        self.session, self.key = session, key

    def put(self, data: bytes) -> None:
        self.session.put(self.key, data, encoding=zenoh.Encoding.APPLICATION_JSON,
                         congestion_control=CONGESTION)


class Bus:
    """One zenoh session publishing and subscribing JSON objects.

    Use it as a context manager (``with Bus(cfg) as bus:``) or call :meth:`open` and
    :meth:`close`. A bus is opened once; :meth:`open` on an open bus does nothing, and after
    :meth:`close` a new :class:`Bus` is needed. :meth:`publish` and :meth:`subscribe` may be
    called from any thread, including from inside a callback.
    """

    def __init__(self, config: BusConfig | None = None) -> None:
        self.config: BusConfig = config if config is not None else BusConfig()
        self._state_lock = threading.Lock()  # session and subscriber list
        self._counter_lock = threading.Lock()  # the four counters below
        self._session: zenoh.Session | None = None
        self._subscribers: list[zenoh.Subscriber[None]] = []
        self._queryables: list[zenoh.Queryable[None]] = []
        #: a declared publisher per key published on (a put through one costs a third of a
        #: session put), up to MAX_PUBLISHERS keys
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._closed = False
        self._malformed: dict[str, int] = {}
        self._malformed_reasons: dict[str, str] = {}
        self._callback_errors: dict[str, int] = {}
        #: key -> number of payloads this bus has put on it (see :meth:`sent_counts`)
        self._sent: dict[str, int] = {}
        #: wall seconds spent in :meth:`publish` so far (encoding and zenoh's put)
        self.publish_wall_s = 0.0

    # ---------------------------------------------------------------- lifecycle

    def open(self) -> Self:
        """Open the zenoh session; returns the bus.

        Raises:
            BusError: the bus was closed, a file of the config cannot be read (see
                :meth:`BusConfig.to_zenoh`), or zenoh cannot open the session (endpoint protocol
                unsupported, port in use, client without a reachable router, ...).
        """
        with self._state_lock:
            if self._closed:
                raise BusError("bus is closed; create a new Bus")
            if self._session is None:
                cfg = self.config
                zenoh_config, replaced = cfg._zenoh_config()
                if replaced:
                    log.info("bus: zenoh config file %s sets %s: used instead of coopnav's "
                             "value", cfg.zenoh_config, ", ".join(replaced))
                try:
                    self._session = zenoh.open(zenoh_config)
                except zenoh.ZError as exc:
                    user_file = "" if cfg.zenoh_config is None else \
                        f", zenoh config {cfg.zenoh_config}"
                    raise BusError(f"cannot open zenoh session ({cfg.mode}, "
                                   f"connect={list(cfg.connect)}, "
                                   f"listen={list(cfg.listen)}{user_file}): "
                                   f"{_zenoh_reason(exc)}") from None  # zenoh may quote it all
        return self

    def close(self) -> None:
        """Undeclare every subscriber, then close the session. Idempotent; never raises.

        Called from inside a callback it works too (zenoh runs callbacks on their own thread).
        """
        with self._state_lock:
            session, self._session = self._session, None
            subscribers, self._subscribers = self._subscribers, []
            subscribers += self._queryables  # undeclared alike
            self._queryables = []
            publishers, self._publishers = self._publishers, {}
            self._closed = True
        if session is None:
            return
        for publisher in publishers.values():
            try:
                publisher.undeclare()
            except zenoh.ZError as exc:
                log.warning("bus: undeclaring publisher on %s failed: %s",
                            publisher.key_expr, _zenoh_reason(exc))
        for subscriber in subscribers:
            try:
                subscriber.undeclare()
            except zenoh.ZError as exc:
                log.warning("bus: undeclaring subscriber on %s failed: %s",
                            subscriber.key_expr, _zenoh_reason(exc))
        try:
            session.close()
        except zenoh.ZError as exc:
            log.warning("bus: closing the zenoh session failed: %s", _zenoh_reason(exc))

    @property
    def is_open(self) -> bool:
        return self._session is not None

    @property
    def session(self) -> zenoh.Session:
        """The underlying zenoh session, for what this module does not wrap.

        Raises:
            BusError: the bus is not open.
        """
        session = self._session
        if session is None:
            raise BusError("bus is closed" if self._closed else "bus is not open")
        return session

    def __enter__(self) -> Self:
        return self.open()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # ---------------------------------------------------------------- publish / subscribe

    def publish(self, key: str, payload: dict[str, Any]) -> None:
        """Put ``payload`` as compact JSON on ``key`` (encoding ``application/json``).

        Raises:
            PayloadError: ``payload`` is not a dict or not JSON serialisable (see
                :func:`encode_payload`).
            BusError: the bus is not open, or ``key`` is not a valid zenoh key.
        """
        wall0 = time.perf_counter()
        data = encode_payload(payload)
        try:
            self._publisher(key).put(data)
        except zenoh.ZError as exc:
            raise BusError(f"cannot publish on {key!r}: {_zenoh_reason(exc)}") from exc
        finally:
            self.publish_wall_s += time.perf_counter() - wall0
        with self._counter_lock:  # counted once zenoh has taken it (the lockstep clock's sent)
            self._sent[key] = self._sent.get(key, 0) + 1

    def _publisher(self, key: str) -> "zenoh.Publisher | _SessionPut":
        publisher = self._publishers.get(key)
        if publisher is not None:
            return publisher
        with self._state_lock:
            session = self.session
            publisher = self._publishers.get(key)
            if publisher is None:
                if len(self._publishers) >= MAX_PUBLISHERS:
                    return _SessionPut(session, key)
                publisher = session.declare_publisher(
                    key, encoding=zenoh.Encoding.APPLICATION_JSON,
                    congestion_control=CONGESTION)
                self._publishers[key] = publisher
            return publisher

    def subscribe(self, key_expr: str, callback: MessageCallback, with_bytes: bool = False
                  ) -> None:
        """Call ``callback(key, obj)`` for every JSON object put on a key matching ``key_expr``
        (``callback(key, obj, data)`` with the payload's bytes as well, ``with_bytes``: for a
        subscriber that stores payloads as they came, such as the recorder).

        ``key_expr`` may use zenoh wildcards (``*`` one chunk, ``**`` any number). The callback
        runs on a zenoh thread. Malformed payloads and callback exceptions are counted and
        logged, never raised (see the module documentation). The subscriber lives until
        :meth:`close`.

        Raises:
            BusError: the bus is not open, or ``key_expr`` is not a valid key expression.
        """
        with self._state_lock:
            session = self.session
            try:
                subscriber = session.declare_subscriber(key_expr,
                                                        self._handler(callback, with_bytes))
            except zenoh.ZError as exc:
                raise BusError(f"cannot subscribe to {key_expr!r}: "
                               f"{_zenoh_reason(exc)}") from exc
            self._subscribers.append(subscriber)

    def queryable(self, key: str, answer: Callable[[], bytes]) -> None:
        """Answer every zenoh query on ``key`` with ``answer()`` (JSON bytes) on a zenoh
        thread, until :meth:`close` (:func:`query` asks); an exception of ``answer`` is
        counted in :attr:`callback_errors` and logged, and the query gets no reply.

        Raises:
            BusError: the bus is not open, or ``key`` is not a valid key expression.
        """
        def on_query(query: zenoh.Query) -> None:
            try:
                query.reply(key, answer(), encoding=zenoh.Encoding.APPLICATION_JSON)
            except Exception:
                with self._counter_lock:
                    self._callback_errors[key] = self._callback_errors.get(key, 0) + 1
                log.exception("bus: the answer to a query on %s failed", key)

        with self._state_lock:
            try:
                self._queryables.append(self.session.declare_queryable(key, on_query))
            except zenoh.ZError as exc:
                raise BusError(f"cannot answer queries on {key!r}: "
                               f"{_zenoh_reason(exc)}") from exc

    def _handler(self, callback: MessageCallback, with_bytes: bool = False
                 ) -> Callable[[zenoh.Sample], None]:
        def on_sample(sample: zenoh.Sample) -> None:
            key = str(sample.key_expr)
            if sample.kind != zenoh.SampleKind.PUT:
                return
            data = sample.payload.to_bytes()
            try:
                obj = decode_payload(data)
            except PayloadError as exc:
                self._count_malformed(key, str(exc))
                return
            try:
                if with_bytes:
                    callback(key, obj, data)
                else:
                    callback(key, obj)
            except Exception:
                with self._counter_lock:
                    self._callback_errors[key] = self._callback_errors.get(key, 0) + 1
                log.exception("bus: callback %s raised on %s",
                              getattr(callback, "__qualname__", repr(callback)), key)

        return on_sample

    def _count_malformed(self, key: str, reason: str) -> None:
        with self._counter_lock:
            self._malformed[key] = self._malformed.get(key, 0) + 1
            self._malformed_reasons[key] = reason
        log.warning("bus: dropped malformed payload on %s: %s", key, reason)

    # ---------------------------------------------------------------- counters

    def sent_counts(self) -> dict[str, int]:
        """Key -> number of payloads :meth:`publish` has put on it since the bus was created
        (a snapshot copy). A put is counted once zenoh has accepted it; a publish that raised is
        not counted. The lockstep clock (:mod:`fusion.clock.participant`) reports these counts."""
        with self._counter_lock:
            return dict(self._sent)

    @property
    def malformed(self) -> dict[str, int]:
        """Key -> number of payloads dropped as malformed (a snapshot copy)."""
        with self._counter_lock:
            return dict(self._malformed)

    @property
    def malformed_reasons(self) -> dict[str, str]:
        """Key -> reason the last malformed payload on that key was dropped (a snapshot copy)."""
        with self._counter_lock:
            return dict(self._malformed_reasons)

    @property
    def callback_errors(self) -> dict[str, int]:
        """Key -> number of exceptions raised by callbacks (a snapshot copy)."""
        with self._counter_lock:
            return dict(self._callback_errors)

    def __repr__(self) -> str:
        state = "open" if self.is_open else ("closed" if self._closed else "new")
        return f"Bus({self.config!r}, {state})"


def wait_for_subscriber(bus: Bus, key: str, timeout_wall_s: float) -> bool:
    """Wait until some session subscribes to ``key`` (zenoh's matching status of a publisher
    on it), at most ``timeout_wall_s``; whether one does. What is put on a key before anyone
    subscribes to it is lost, as zenoh keeps nothing."""
    deadline = time.monotonic() + timeout_wall_s
    try:
        publisher = bus.session.declare_publisher(key)
    except zenoh.ZError as exc:
        raise BusError(f"cannot watch {key!r}: {_zenoh_reason(exc)}") from exc
    try:
        while not publisher.matching_status.matching:
            if time.monotonic() >= deadline:
                return False
            time.sleep(MATCHING_POLL_WALL_S)
        return True
    finally:
        publisher.undeclare()


def query(bus: Bus, selector: str, timeout_s: float = 10.0) -> list[bytes]:
    """The payloads of the replies to a zenoh query of ``selector`` on ``bus`` within
    ``timeout_s`` wall seconds (error replies are logged and left out); see
    :meth:`Bus.queryable`.

    Raises:
        BusError: the bus is not open, or ``selector`` is not valid.
    """
    try:
        out = []
        for reply in bus.session.get(selector, timeout=timeout_s):
            if reply.ok is not None:
                out.append(reply.ok.payload.to_bytes())
            else:
                log.warning("bus: query %s: %s", selector, reply.err.payload.to_string())
        return out
    except zenoh.ZError as exc:
        raise BusError(f"cannot query {selector!r}: {_zenoh_reason(exc)}") from exc
