"""Fuzzing every zenoh payload decoder: the schemas' ``*_from_json``, the bus's
``decode_payload`` and the lockstep clock's parsers. On arbitrary JSON-like objects, and on a
valid payload with one field replaced, removed or added, each decoder returns a valid record or
raises its typed error (SchemaError, PayloadError, MalformedClockMessage) whose one-line message
names the field; never anything else. And the fusion node's inbox drops a malformed payload,
counts it, and fuses the next good one."""

from __future__ import annotations

import copy
import json
import logging
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fusion.bus.session import PayloadError, decode_payload
from fusion.clock.protocol import (Done, Grant, MalformedClockMessage, Ready, parse_done,
                                   parse_grant, parse_ready)
from fusion.fuser import Fuser
from fusion.node import ScanInbox
from fusion.mapping.features import Feature
from fusion.bus.schemas import MAX_INTEGER, SchemaError
from fusion.bus.codecs import (detections_from_json, detections_to_json, map_from_json, map_to_json,
                               scan_from_json, scan_to_json, tracks_from_json, tracks_to_json,
                               truth_targets_from_json, truth_targets_to_json)
from fusion.bus.tracks import Track
from vehicles.detection import TargetScan
from vehicles.sensors import Scan

FUZZ = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
#: for the tests run once per decoder: fewer each, as many in all
FUZZ_EACH = settings(FUZZ, max_examples=60)

# -- strategies --------------------------------------------------------------------------------

#: integers JSON allows and a float does not hold (json.loads gives them as Python ints)
_huge_ints = st.integers(10 ** 309, 10 ** 400) | st.integers(-10 ** 400, -10 ** 309)
_scalars = (st.none() | st.booleans() | st.integers() | _huge_ints |
            st.floats(allow_nan=True, allow_infinity=True) |
            st.sampled_from([0, -1, 1e308, -1e308, 5e-324, 2 ** 63, 2 ** 64]) |
            st.text(max_size=5))
#: the names the decoders look for, so that arbitrary objects reach past their first check
_KEYS = ["vehicle", "sensor", "seq", "stamp_s", "pose", "x_m", "y_m", "z_m", "yaw_rad",
         "sigma_m", "points", "view", "range_m", "fov_rad", "detections", "features", "cov_m2",
         "policy", "tracks", "cov", "id", "hits", "targets", "index", "radius_m", "name", "t_s",
         "sent", "totals", "subscribes"]


def _json(scalars):
    """JSON-like objects of ``scalars``: lists and objects, nested."""
    return st.recursive(scalars, lambda kids: st.lists(kids, max_size=4) | st.dictionaries(
        st.sampled_from(_KEYS) | st.text(max_size=3), kids, max_size=6), max_leaves=12)


JSON = _json(_scalars)


# -- valid payloads, and their mutations ---------------------------------------------------------

_PTS = np.array([[1.0, 2.0], [1.5, 2.5], [0.5, 1.0]])
SCAN = scan_to_json(Scan("uav", "downward", 3, 1.5, (1.0, 2.0, 2.0, 0.3), 0.15, _PTS))
RAY_SCAN = scan_to_json(Scan("ugv", "forward", 4, 1.5, (1.0, 2.0, 0.0, 0.3), 0.05, _PTS[:2],
                             (0.75, 0.785)))
LOOK = detections_to_json(TargetScan("uav", "downward", 5, 2.0, (1.0, 2.0, 2.0, 0.3), 0.15,
                                     (1.5, 2 * math.pi), _PTS[:2]))
MAP = map_to_json(3.0, "kalman", 2, 9, 0, [
    Feature(0, np.array([1.0, 2.0]), np.eye(2) * 1e-3, 4, ("uav",)),
    Feature(1, np.array([3.0, 4.0]), np.eye(2) * 2e-3, 5, ("uav", "ugv"))])
TRACKS = tracks_to_json(3.0, [Track(1, 3.0, np.array([1.0, 2.0, 0.1, 0.0]), np.eye(4) * 0.01,
                                    4, 1.0, 3.0, ("uav",))], 3, 4, 0)
TRUTH = truth_targets_to_json(3.0, np.array([[1.0, 2.0], [3.0, 4.0]]),
                              np.array([[0.1, 0.0], [0.0, 0.1]]), np.array([0.2, 0.3]))


def _paths(obj, prefix=()):
    """Every place in a JSON object: () the whole, then each key and index, depth first."""
    yield prefix
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, prefix + (i,))


@st.composite
def mutations(draw, valid):
    """(the mutated copy of ``valid``, the path changed, what was done): one place replaced by a
    random value, removed, or given an extra key."""
    obj = copy.deepcopy(valid)
    path = draw(st.sampled_from(list(_paths(obj))))
    action = draw(st.sampled_from(["replace", "remove", "add"]) if path else st.just("replace"))
    value = draw(_scalars | JSON)  # a scalar most often: past the schema more often
    if not path:
        return value, path, action
    parent = obj
    for step in path[:-1]:
        parent = parent[step]
    last = path[-1]
    if action == "replace":
        parent[last] = value
    elif action == "remove":
        del parent[last]
    else:
        target = parent[last]
        if isinstance(target, dict):
            target[draw(st.text(max_size=3))] = value
        elif isinstance(target, list):
            target.append(value)
        else:
            parent[last] = [target, value]
    return obj, path, action


# -- what a valid record is -----------------------------------------------------------------------

def _finite(*values) -> bool:
    return all(np.isfinite(np.asarray(v, dtype=float)).all() for v in values)


def _check_look(rec) -> None:
    assert isinstance(rec.vehicle, str) and rec.vehicle and isinstance(rec.sensor, str)
    assert type(rec.seq) is int and 0 <= rec.seq <= MAX_INTEGER
    assert len(rec.pose) == 4 and all(type(v) is float for v in rec.pose)
    assert _finite(rec.stamp_s, rec.pose, rec.sigma_m, rec.points_m) and rec.sigma_m > 0
    assert rec.points_m.dtype == float and rec.points_m.ndim == 2 and rec.points_m.shape[1] == 2
    if rec.view is not None:
        assert _finite(rec.view) and rec.view[0] > 0 and 0 < rec.view[1] <= 2 * math.pi


def _check_map(rec) -> None:
    stamp, points, covariances = rec
    assert type(stamp) is float and _finite(stamp, points, covariances)
    assert points.shape == (len(points), 2) and covariances.shape == (len(points), 2, 2)


def _check_tracks(rec) -> None:
    stamp, tracks = rec
    assert type(stamp) is float and math.isfinite(stamp)
    for t in tracks:
        assert type(t.track_id) is int and t.track_id >= 1 and type(t.hits) is int
        assert t.state.shape == (4,) and t.cov.shape == (4, 4)
        assert _finite(t.state, t.cov, t.first_seen_s, t.last_seen_s)


def _check_truth(rec) -> None:
    stamp, positions, velocities, radii = rec
    assert type(stamp) is float and _finite(stamp, positions, velocities, radii)
    assert positions.shape == velocities.shape == (len(radii), 2) and (radii > 0).all()


#: kind, decoder, its valid payloads, the check of what it returns
DECODERS = [("scan", scan_from_json, [SCAN, RAY_SCAN], _check_look),
            ("detections", detections_from_json, [LOOK], _check_look),
            ("map", map_from_json, [MAP], _check_map),
            ("tracks", tracks_from_json, [TRACKS], _check_tracks),
            ("truth_targets", truth_targets_from_json, [TRUTH], _check_truth)]
_IDS = [d[0] for d in DECODERS]
#: objects with the decoders' own field names: past their first check more often
_OBJECTS = st.dictionaries(st.sampled_from(_KEYS), JSON, max_size=8)


def _decode(kind, decode, check, obj):
    """The decoder's record (checked), or its SchemaError's field; nothing else may come out."""
    try:
        rec = decode(obj)
    except SchemaError as exc:
        text = str(exc)
        assert text.startswith(f"{kind}: ") and "\n" not in text, text
        return text.split(": ")[1]
    check(rec)
    return None


def test_the_valid_payloads_decode():
    for kind, decode, valid, check in DECODERS:
        for obj in valid:
            assert _decode(kind, decode, check, copy.deepcopy(obj)) is None


@pytest.mark.parametrize("kind,decode,valid,check", DECODERS, ids=_IDS)
@FUZZ_EACH
@given(data=st.data())
def test_arbitrary_json_gives_a_record_or_a_schema_error(kind, decode, valid, check, data):
    obj = data.draw(JSON | _OBJECTS)
    _decode(kind, decode, check, obj)


@pytest.mark.parametrize("kind,decode,valid,check", DECODERS, ids=_IDS)
@FUZZ_EACH
@given(data=st.data())
def test_a_mutated_payload_gives_a_record_or_an_error_naming_the_field(kind, decode, valid,
                                                                       check, data):
    obj, path, action = data.draw(mutations(data.draw(st.sampled_from(valid))))
    where = _decode(kind, decode, check, obj)
    if where is None or not path:
        return
    if where == "(top)":  # a required field missing, or one too many, at the top
        assert len(path) == 1, (where, path)
    else:
        assert where.split("/")[0] == path[0], (where, path)


@pytest.mark.parametrize("value", [10 ** 400, -10 ** 400, math.nan, math.inf, -math.inf])
def test_a_number_no_float_holds_is_refused_by_name(value):
    """The decoders' own checks, past the schema: every number finite, in every field."""
    cases = [("scan", scan_from_json, SCAN, ("pose", "x_m"), "pose"),
             ("scan", scan_from_json, RAY_SCAN, ("view", "range_m"), "view"),
             ("scan", scan_from_json, SCAN, ("points", 1, 0), "points"),
             ("scan", scan_from_json, SCAN, ("stamp_s",), "stamp_s"),
             ("detections", detections_from_json, LOOK, ("detections", 0, 1), "detections"),
             ("map", map_from_json, MAP, ("features", 1, "cov_m2", 0, 1), "features"),
             ("map", map_from_json, MAP, ("stamp_s",), "stamp_s"),
             ("tracks", tracks_from_json, TRACKS, ("tracks", 0, "vx_mps"), "tracks/0/state"),
             ("truth_targets", truth_targets_from_json, TRUTH, ("targets", 1, "x_m"),
              "targets")]
    for kind, decode, valid, path, field in cases:
        obj = copy.deepcopy(valid)
        parent = obj
        for step in path[:-1]:
            parent = parent[step]
        parent[path[-1]] = value
        with pytest.raises(SchemaError) as info:
            decode(obj)
        assert str(info.value).startswith(f"{kind}: {field}"), str(info.value)


def test_a_sequence_number_beyond_an_int64_is_refused():
    for valid, decode in ((SCAN, scan_from_json), (LOOK, detections_from_json)):
        with pytest.raises(SchemaError, match=": seq: "):
            decode({**valid, "seq": MAX_INTEGER + 1})
        assert decode({**valid, "seq": MAX_INTEGER}).seq == MAX_INTEGER
    with pytest.raises(SchemaError, match="targets/0/index"):
        truth_targets_from_json({**TRUTH, "targets": [{**TRUTH["targets"][0],
                                                       "index": 10 ** 30}]})


# -- the bus's payloads ------------------------------------------------------------------------

def _bus_decode(data: bytes):
    try:
        obj = decode_payload(data)
    except PayloadError as exc:
        assert "\n" not in str(exc) and str(exc)
        return None
    assert isinstance(obj, dict)
    return obj


@FUZZ
@given(st.binary(max_size=200))
def test_arbitrary_bytes_give_an_object_or_a_payload_error(data):
    _bus_decode(data)


#: integers within what json.loads reads (4300 digits, sys.get_int_max_str_digits)
_readable = (st.none() | st.booleans() | st.integers() | _huge_ints | st.floats() |
             st.text(max_size=5))


@settings(FUZZ, max_examples=80)
@given(_json(_readable), st.sampled_from(["utf-8", "utf-16", "latin-1"]))
def test_any_json_text_gives_its_object_or_a_payload_error(obj, encoding):
    text = json.dumps(obj)  # NaN and Infinity as Python writes them: not strict JSON
    got = _bus_decode(text.encode(encoding, "replace"))
    if isinstance(obj, dict) and encoding == "utf-8":
        assert got is not None and got.keys() == obj.keys()


def test_json_nested_too_deeply_is_a_payload_error():
    assert _bus_decode(b"[" * 100_000) is None
    assert _bus_decode(b'{"a":' * 100_000) is None


def test_an_integer_json_cannot_read_is_a_payload_error():
    # json.loads raises a plain ValueError for an integer of more than 4300 digits
    assert _bus_decode(b'{"seq": ' + b"1" * 5000 + b"}") is None


# -- the lockstep clock's messages ------------------------------------------------------------

_clock_scalars = (st.none() | st.booleans() | st.integers(-2 ** 64, 2 ** 64) | st.just(10 ** 400) |
                  st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=5))
CLOCK_JSON = _json(_clock_scalars)
_READY = ("coopnav/clock/ready/fusion", {"name": "fusion", "subscribes": ["coopnav/*/obstacles",
                                                                          "coopnav/*/targets"]})
_DONE = ("coopnav/clock/done/fusion", {"name": "fusion", "t_s": 1.5,
                                       "sent": {"coopnav/map/obstacles": 3}})
_GRANT = ("coopnav/clock/grant", {"t_s": 1.5, "totals": {"coopnav/map/obstacles": 3,
                                                         "mavlink/ugv/up": 7}})
_CLOCK_OBJECTS = st.dictionaries(st.sampled_from(_KEYS) | st.text(max_size=3), CLOCK_JSON,
                                 max_size=6)
CLOCK = [("ready", lambda key, obj: parse_ready(key, obj), _READY),
         ("done", lambda key, obj: parse_done(key, obj), _DONE),
         ("grant", lambda key, obj: parse_grant(obj), _GRANT)]


def _check_clock(rec) -> None:
    if isinstance(rec, Ready):
        assert isinstance(rec.name, str) and all(isinstance(s, str) for s in rec.subscribes)
        return
    assert isinstance(rec, (Done, Grant)) and type(rec.t_s) is float
    assert math.isfinite(rec.t_s) and rec.t_s >= 0
    counts = rec.sent if isinstance(rec, Done) else rec.totals
    assert all(type(c) is int and c >= 0 for c in counts.values())


def _clock(parse, key, obj):
    try:
        rec = parse(key, obj)
    except MalformedClockMessage as exc:
        assert "\n" not in str(exc)
        return str(exc)
    _check_clock(rec)
    return None


@pytest.mark.parametrize("name,parse,valid", CLOCK, ids=[c[0] for c in CLOCK])
@FUZZ_EACH
@given(data=st.data())
def test_a_clock_message_gives_a_record_or_a_malformed_clock_message(name, parse, valid, data):
    key, good = valid
    assert _clock(parse, key, copy.deepcopy(good)) is None
    # the bus hands the clock only JSON objects, so the payload is always a dict
    obj = data.draw(_CLOCK_OBJECTS)
    _clock(parse, key, obj)
    mutated = copy.deepcopy(good)
    field = data.draw(st.sampled_from(sorted(good)))
    if data.draw(st.booleans()):
        mutated[field] = data.draw(CLOCK_JSON)
    else:
        del mutated[field]
    reason = _clock(parse, key, mutated)
    if reason is not None:
        assert field in reason, (field, reason)


def test_a_clock_time_no_float_holds_is_malformed():
    # math.isfinite raises OverflowError on an int no float holds
    assert _clock(lambda key, obj: parse_grant(obj), "", {"t_s": 10 ** 400}) is not None


# -- the fusion node's inbox: a bad payload is dropped, counted, and the next one fused -------

def _fresh_inbox() -> ScanInbox:
    return ScanInbox(Fuser())


class _Warnings(logging.Handler):
    """The warning lines of the ``fusion`` loggers while it is attached."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(record.getMessage())

    def __enter__(self) -> "_Warnings":
        logging.getLogger("fusion").addHandler(self)
        return self

    def __exit__(self, *exc) -> None:
        logging.getLogger("fusion").removeHandler(self)


@FUZZ_EACH
@given(data=st.data())
def test_the_inbox_drops_a_malformed_scan_or_look_and_fuses_the_next(data):
    inbox = _fresh_inbox()
    fuser = inbox.fuser
    scan_obj, _, _ = data.draw(mutations(SCAN))
    look_obj, _, _ = data.draw(mutations(LOOK))
    with _Warnings() as warnings:
        inbox.on_message("coopnav/uav/obstacles", scan_obj)
        inbox.on_targets("coopnav/uav/targets", look_obj)
    dropped = inbox.malformed
    assert dropped == sum("dropped a payload" in line for line in warnings.lines)
    assert all("\n" not in line for line in warnings.lines)
    scans_before, looks_before = fuser.map.scans_applied, fuser.tracker.scans_applied
    # the next good ones (numbers no junk can have used) are fused
    inbox.on_message("coopnav/uav/obstacles", {**SCAN, "seq": 10 ** 6})
    inbox.on_targets("coopnav/uav/targets", {**LOOK, "seq": 10 ** 6})
    assert fuser.map.scans_applied == scans_before + 1
    assert fuser.tracker.scans_applied == looks_before + 1
    assert inbox.malformed == dropped


def test_a_scan_that_is_not_one_is_counted_and_logged(caplog):
    inbox = _fresh_inbox()
    with caplog.at_level(logging.WARNING, logger="fusion"):
        inbox.on_message("coopnav/uav/obstacles", {**SCAN, "sigma_m": "wide"})
        inbox.on_message("coopnav/uav/obstacles", {**SCAN, "points": [[1.0, math.nan]]})
    assert inbox.malformed == 2 and inbox.fuser.map.scans_applied == 0
    lines = [r.getMessage() for r in caplog.records if "dropped a payload" in r.getMessage()]
    assert len(lines) == 2 and "sigma_m" in lines[0] and "points/0" in lines[1]
    inbox.on_message("coopnav/uav/obstacles", SCAN)
    assert inbox.fuser.map.scans_applied == 1 and inbox.fuser.map.points_applied == len(_PTS)
