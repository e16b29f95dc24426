"""The fusion refuses a scan or a look for targets no sensor could have made: a pose, sigma or
point that is not finite or beyond the plausibility limits of :mod:`fusion.fuser`. A refused
one is not fused (the map and the tracks after it are the ones before it), counted with its
reason, logged as one warning line; its sequence number stays free; the next good one is
fused. Plausible ones, up to the limits, are fused."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fusion.fuser import (MAX_COORDINATE_M, MAX_FREE_SPACE_TESTS, MAX_POINTS, MAX_RANGE_M,
                          MAX_SIGMA_M, MIN_SIGMA_M, Fuser, implausible)
from fusion.node import ScanInbox
from fusion.bus.schemas import validate
from fusion.bus.codecs import detections_to_json, scan_to_json
from vehicles.detection import TargetScan
from vehicles.sensors import Scan

FUZZ = settings(max_examples=60, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

POSE = (5.0, 5.0, 0.0, 0.3)
#: a wall 0.5 m ahead of the pose, as the UGV's ray sensor sees it
WALL = np.column_stack([np.full(15, 5.5), np.linspace(4.8, 5.2, 15)])


def a_scan(seq: int, pose=POSE, sigma: float = 0.05, points=WALL, view=(0.75, 0.785),
           stamp: float = 1.0) -> Scan:
    return Scan("ugv", "forward", seq, stamp, tuple(pose), sigma,
                np.asarray(points, dtype=float).reshape(-1, 2), view)


def a_look(seq: int, pose=POSE, sigma: float = 0.15, points=((5.3, 5.2),),
           view=(1.5, 2 * math.pi), stamp: float | None = None) -> TargetScan:
    return TargetScan("uav", "downward", seq, 0.2 * seq if stamp is None else stamp,
                      tuple(pose), sigma, view, np.asarray(points, dtype=float).reshape(-1, 2))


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


def map_of(fuser: Fuser):
    """Everything the fused map says, to compare before and after."""
    m = fuser.map
    features = [(f.feature_id, f.position_m.tolist(), f.covariance_m2.tolist(), f.count,
                 f.sources) for f in m.features()]
    return m.scans_applied, m.points_applied, m._cells.n, features, fuser.changed


def tracks_of(fuser: Fuser, t_s: float = 2.0):
    tr = fuser.tracker
    return tr.scans_applied, tr.detections_applied, [
        (t.track_id, t.state.tolist(), t.cov.tolist(), t.hits, t.sources)
        for t in tr.tracks(t_s)]


@pytest.fixture(scope="module")
def fused() -> Fuser:
    """A fuser with a mapped wall and a confirmed target track. Refused scans leave it as it
    is, so the module's tests share it."""
    fuser = Fuser()
    for seq in range(1, 6):
        assert fuser.apply(a_scan(seq, points=WALL + 0.01 * seq))
        assert fuser.apply_targets(a_look(seq))
    assert fuser.map.features() and fuser.tracker.tracks(1.0)
    fuser.take_map(1.0)
    return fuser


# -- what is absurd -----------------------------------------------------------------------------

_not_finite = st.sampled_from([math.nan, math.inf, -math.inf])
_beyond = st.floats(MAX_COORDINATE_M * (1 + 1e-9), 1e300) | st.floats(-1e300, -MAX_COORDINATE_M
                                                                       * (1 + 1e-9))
_bad_sigma = (st.floats(max_value=0.0) | _not_finite | st.floats(0.0, MIN_SIGMA_M, exclude_min=True,
                                                                 exclude_max=True) |
              st.floats(MAX_SIGMA_M, 1e300, exclude_min=True))
_far = st.floats(MAX_RANGE_M * (1 + 1e-9), 1e6)


@st.composite
def absurd(draw, pose=POSE, points=WALL, view=(0.75, 0.785), sigma=0.05, free_space=True):
    """(pose, sigma, points, view, the field the reason names) with one absurd value (with
    ``free_space``, also a view too wide for the free-space tests of an obstacle scan)."""
    pose, points = list(pose), np.array(points, dtype=float)
    field = draw(st.sampled_from(["pose", "pose far", "sigma", "point", "point far",
                                  "point out", "view", "many"]))
    if field == "pose":
        pose[draw(st.integers(0, 3))] = draw(_not_finite)
    elif field == "pose far":
        pose[draw(st.integers(0, 2))] = draw(_beyond)
        field = "pose"
    elif field == "sigma":
        sigma = draw(_bad_sigma)
        field = "sigma_m"
    elif field == "point":
        points[draw(st.integers(0, len(points) - 1)), draw(st.integers(0, 1))] = \
            draw(_not_finite)
        field = "points/"
    elif field == "point far":
        r, bearing = draw(_far), draw(st.floats(-math.pi, math.pi))
        points[draw(st.integers(0, len(points) - 1))] = (pose[0] + r * math.cos(bearing),
                                                         pose[1] + r * math.sin(bearing))
        field = "points/"
    elif field == "point out":  # near the sensor, itself at the edge: beyond the coordinates
        pose[0] = MAX_COORDINATE_M
        points[:, 0] += MAX_COORDINATE_M - POSE[0]
        points[draw(st.integers(0, len(points) - 1)), 0] = \
            MAX_COORDINATE_M + draw(st.floats(1e-6, MAX_RANGE_M / 2))
        field = "points/"
    elif field == "view" and (not free_space or draw(st.booleans())):
        view = (draw(_not_finite | st.floats(MAX_RANGE_M, 1e300, exclude_min=True) |
                     st.floats(max_value=0.0)), view[1])
    elif field == "view":  # a ray sensor of a range and field of view no free-space test affords
        view = (MAX_RANGE_M, 2 * math.pi)
    else:
        points = np.tile(points[:1], (MAX_POINTS + 1, 1))
        field = "points:"
    return tuple(pose), sigma, points, view, field


@FUZZ
@given(bad=absurd(), seq=st.integers(100, 10 ** 9))
def test_an_absurd_scan_is_refused_counted_logged_and_changes_nothing(fused, bad, seq):
    pose, sigma, points, view, field = bad
    before, refused = map_of(fused), fused.refused_scans
    with _Warnings() as warnings:
        assert fused.apply(a_scan(seq, pose, sigma, points, view)) is False
    assert map_of(fused) == before
    assert fused.refused_scans == refused + 1
    assert len(warnings.lines) == 1 and "\n" not in warnings.lines[0]
    assert field in warnings.lines[0] and field in fused.last_refusal
    assert f"#{seq}" in fused.last_refusal


@FUZZ
@given(bad=absurd(points=((5.3, 5.2), (4.0, 4.5)), view=(1.5, 2 * math.pi), sigma=0.15,
                  free_space=False),
       seq=st.integers(100, 10 ** 9))
def test_an_absurd_look_for_targets_is_refused_and_changes_no_track(fused, bad, seq):
    pose, sigma, points, view, field = bad
    before, refused = tracks_of(fused), fused.refused_looks
    with _Warnings() as warnings:
        assert fused.apply_targets(a_look(seq, pose, sigma, points, view, stamp=1.2)) is False
    assert tracks_of(fused) == before
    assert fused.refused_looks == refused + 1
    assert len(warnings.lines) == 1 and field in warnings.lines[0]


# -- what is plausible ---------------------------------------------------------------------------

@st.composite
def plausible(draw):
    """A scan within every limit, some at them."""
    x, y = (draw(st.floats(-MAX_COORDINATE_M, MAX_COORDINATE_M)) for _ in range(2))
    z = draw(st.floats(-MAX_COORDINATE_M, MAX_COORDINATE_M))
    yaw = draw(st.floats(-1e6, 1e6))
    sigma = draw(st.floats(MIN_SIGMA_M, MAX_SIGMA_M) | st.sampled_from([MIN_SIGMA_M,
                                                                         MAX_SIGMA_M]))
    n = draw(st.integers(0, 8))
    r = np.array(draw(st.lists(st.floats(0.0, MAX_RANGE_M) | st.just(MAX_RANGE_M),
                               min_size=n, max_size=n)))
    bearing = np.array(draw(st.lists(st.floats(-math.pi, math.pi), min_size=n, max_size=n)))
    points = np.column_stack([x + r * np.cos(bearing), y + r * np.sin(bearing)])
    # a point at the limits may round a hair beyond them; keep those out of the draw
    points = points[(np.hypot(points[:, 0] - x, points[:, 1] - y) <= MAX_RANGE_M) &
                    (np.abs(points).max(axis=1) <= MAX_COORDINATE_M)]
    view = draw(st.none() | st.tuples(st.floats(0.01, 2.0), st.floats(0.01, 1.0)))
    return (x, y, z, yaw), sigma, points, view


@FUZZ
@given(good=plausible())
def test_a_plausible_scan_and_look_are_fused(good):
    pose, sigma, points, view = good
    fuser = Fuser()
    assert implausible(a_scan(1, pose, sigma, points, view)) is None
    assert fuser.apply(a_scan(1, pose, sigma, points, view))
    assert fuser.apply_targets(a_look(1, pose, sigma, points, (1.5, 2 * math.pi)))
    assert fuser.refused_scans == fuser.refused_looks == 0
    assert fuser.map.scans_applied == fuser.tracker.scans_applied == 1
    assert fuser.map.points_applied == len(points)
    # what is fused goes out: the map's features and the tracks, in their schemas
    validate("map", fuser.take_map(1.0))
    validate("tracks", fuser.take_tracks(1.0))


@pytest.mark.parametrize("change,refused", [
    ({"sigma": MAX_SIGMA_M}, False), ({"sigma": MAX_SIGMA_M * 1.001}, True),
    ({"sigma": MIN_SIGMA_M}, False), ({"sigma": MIN_SIGMA_M * 0.999}, True),
    ({"sigma": 0.0}, True), ({"sigma": -0.05}, True),
    ({"points": [(5.0 + MAX_RANGE_M, 5.0)]}, False),
    ({"points": [(5.0 + MAX_RANGE_M * 1.001, 5.0)]}, True),
    ({"view": (MAX_RANGE_M, 0.785)}, False), ({"view": (MAX_RANGE_M * 1.001, 0.785)}, True),
    ({"pose": (MAX_COORDINATE_M, 5.0, 0.0, 0.0), "points": []}, False),
    ({"pose": (MAX_COORDINATE_M * 1.001, 5.0, 0.0, 0.0), "points": []}, True),
    ({"pose": (5.0, 5.0, -MAX_COORDINATE_M * 1.001, 0.0)}, True),
    ({"points": np.tile(WALL[:1], (MAX_POINTS, 1))}, False),
    ({"points": np.tile(WALL[:1], (MAX_POINTS + 1, 1))}, True),
    ({"pose": (MAX_COORDINATE_M - 1.0, 5.0, 0.0, 0.0), "points": [(MAX_COORDINATE_M, 5.0)]},
     False),
    ({"pose": (MAX_COORDINATE_M - 1.0, 5.0, 0.0, 0.0),
      "points": [(MAX_COORDINATE_M + 0.001, 5.0)]}, True),
    # the free-space tests of a view: its sector's cells (area / 0.05^2) times its points
    ({"view": (MAX_RANGE_M, 2 * math.pi), "points": WALL[:7]}, False),   # 1.98e6 tests
    ({"view": (MAX_RANGE_M, 2 * math.pi), "points": WALL[:8]}, True),    # 2.26e6 tests
])
def test_the_limits(change, refused):
    assert (implausible(a_scan(1, **change)) is not None) is refused


# -- counted, logged, and nothing lost ------------------------------------------------------------

def test_a_refused_scan_leaves_its_number_free_and_the_next_good_one_is_fused(caplog):
    fuser = Fuser()
    with caplog.at_level(logging.WARNING, logger="fusion"):
        assert not fuser.apply(a_scan(1, sigma=1e6))
    line, = [r.getMessage() for r in caplog.records]
    assert line == f"refused a scan ugv/forward #1: sigma_m 1e+06: expected {MIN_SIGMA_M:g} " \
                   f"to {MAX_SIGMA_M:g} m"
    assert fuser.map.scans_applied == 0 and fuser.map.points_applied == 0
    assert fuser.apply(a_scan(1))  # the same number, now a good scan: fused
    assert fuser.map.scans_applied == 1 and fuser.map.points_applied == len(WALL)
    assert fuser.take_map(1.0, malformed=2)["malformed"] == 3  # the refused one counted too


def test_through_the_node_an_absurd_payload_is_well_formed_refused_and_counted():
    inbox = ScanInbox(Fuser())
    fuser = inbox.fuser
    inbox.on_message("coopnav/ugv/obstacles", scan_to_json(a_scan(1, pose=(5.0, 1e9, 0.0, 0.0))))
    inbox.on_targets("coopnav/uav/targets", detections_to_json(a_look(1, sigma=50.0)))
    assert inbox.malformed == 0  # well-formed: the schemas take it ...
    assert fuser.refused_scans == 1 and fuser.refused_looks == 1  # ... the fusion does not
    assert fuser.map.scans_applied == 0 and fuser.tracker.scans_applied == 0
    assert "pose" in fuser.last_refusal or "sigma_m" in fuser.last_refusal
    inbox.on_message("coopnav/ugv/obstacles", scan_to_json(a_scan(2)))
    inbox.on_targets("coopnav/uav/targets", detections_to_json(a_look(2)))
    assert fuser.map.scans_applied == 1 and fuser.tracker.scans_applied == 1
    payload = fuser.take_map(1.0, inbox.malformed)
    assert payload["malformed"] == 1 and payload["scans_applied"] == 1
    assert fuser.take_tracks(1.0, inbox.malformed)["malformed"] == 1
