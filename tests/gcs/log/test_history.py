"""The recorder's history of scans and looks, and a restarted fusion node's share of it."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fusion.bus.history import HistoryError, is_history_key, is_scan_key, take_history
from gcs.log.history import History

KEYS = ["coopnav/uav/obstacles", "coopnav/ugv/obstacles", "coopnav/uav/targets",
        "coopnav/map/obstacles", "coopnav/truth/targets", "coopnav/gcs/events",
        "coopnav/ugv/obstacles/extra"]


def test_the_vehicles_scans_and_looks_and_the_ground_stations_events_are_history():
    assert [k for k in KEYS if is_scan_key(k)] == KEYS[:3]
    assert [k for k in KEYS if is_history_key(k)] == KEYS[:3] + ["coopnav/gcs/events"]


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(KEYS), st.integers(0, 10**6)), max_size=60),
       st.dictionaries(st.sampled_from(KEYS), st.integers(0, 30)))
def test_a_rejoiner_takes_the_first_of_each_key_its_join_counted_in_order(sent, counts):
    history = History()
    for key, n in sent:
        history.add(key, json.dumps({"seq": n}).encode())
    kept = [(k, {"seq": n}) for k, n in sent if is_history_key(k)]
    assert len(history) == len(kept)
    got = take_history(history.payload(), counts, is_history_key)
    have = {k: sum(1 for key, _ in kept if key == k) for k in KEYS}
    if any(is_history_key(k) and have[k] < n for k, n in counts.items()):
        assert got is None  # the recorder is behind: ask again
        return
    taken: dict[str, int] = {}
    expected = []
    for key, obj in kept:
        if taken.get(key, 0) < counts.get(key, 0):
            taken[key] = taken.get(key, 0) + 1
            expected.append((key, obj))
    assert got == expected


@pytest.mark.parametrize("reply", [b"", b"[]", b'{"messages": 3}', b'{"messages": [{"k": 1}]}'])
def test_a_reply_that_is_not_the_recorders_is_one_clear_error(reply):
    with pytest.raises(HistoryError, match="coopnav/record/history"):
        take_history(reply, {"coopnav/uav/obstacles": 1})
