"""ENU/NED/geodetic conversions at the MAVLink boundary."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from vehicles.frames import (LOCATION_SCALING_FACTOR_M, clamp, enu_to_geodetic, enu_to_ned,
                             geodetic_to_enu, heading_to_yaw_enu, ned_to_enu, wrap_pi,
                             yaw_enu_to_heading)
from vehicles.scenario import GeoOrigin

ORIGIN = GeoOrigin(35.0841, -106.6198, 1600.0)


def test_one_metre_north_is_ardupilots_scaling():
    lat, lon, alt = enu_to_geodetic(ORIGIN, 0.0, 1.0, 0.0)
    assert (lat - ORIGIN.lat_deg) * 1e7 * LOCATION_SCALING_FACTOR_M == pytest.approx(1.0)
    assert lon == ORIGIN.lon_deg and alt == ORIGIN.alt_m


def test_east_is_scaled_by_cos_latitude():
    lat, lon, _ = enu_to_geodetic(ORIGIN, 1.0, 0.0)
    metres = (lon - ORIGIN.lon_deg) * 1e7 * LOCATION_SCALING_FACTOR_M * math.cos(
        math.radians(ORIGIN.lat_deg))
    assert metres == pytest.approx(1.0, rel=1e-9)


@given(st.floats(-500, 500), st.floats(-500, 500), st.floats(-50, 200),
       st.floats(-80, 80), st.floats(-179, 179))
def test_geodetic_round_trip(e, n, u, lat0, lon0):
    origin = GeoOrigin(lat0, lon0, 10.0)
    lat, lon, alt = enu_to_geodetic(origin, e, n, u)
    e2, n2, u2 = geodetic_to_enu(origin, lat, lon, alt)
    assert (e2, n2, u2) == pytest.approx((e, n, u), abs=1e-6)


def test_ned_enu_and_heading():
    assert enu_to_ned(1.0, 2.0, 3.0) == (2.0, 1.0, -3.0)
    assert ned_to_enu(*enu_to_ned(1.0, 2.0, 3.0)) == (1.0, 2.0, 3.0)
    assert yaw_enu_to_heading(0.0) == pytest.approx(math.pi / 2)       # east = heading 90
    assert yaw_enu_to_heading(math.pi / 2) == pytest.approx(0.0)       # north = heading 0
    assert heading_to_yaw_enu(math.pi) == pytest.approx(-math.pi / 2)  # south
    assert wrap_pi(3 * math.pi) == pytest.approx(-math.pi)


edge_floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                        st.sampled_from([0.0, -0.0, 1.0, -1.0]))


@given(edge_floats, edge_floats, edge_floats)
def test_clamp_is_min_of_max_bit_for_bit(value, low, high):
    expected, got = min(max(value, low), high), clamp(value, low, high)
    assert repr(got) == repr(expected)  # NaN and the sign of zero included
