"""The MCAP log layout: round trips, a log cut short, files that are not logs, topic patterns."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fusion.bus.session import encode_payload
from fusion.bus.codecs import pose_to_json
from gcs.log.mcaplog import (ANY_JSON_SCHEMA, RUN_METADATA, LogError, LogWriter, bus_schema,
                         read_log)
from vehicles.scenario import resolve_scenario

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-2**53, 2**53) |
    st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=8),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=6), kids,
                                                              max_size=4),
    max_leaves=10)
payloads = st.dictionaries(st.text(min_size=1, max_size=6), json_values, max_size=5)
topics = st.sampled_from(["coopnav/ugv/obstacles", "coopnav/truth/uav/pose", "coopnav/gcs/plan",
                          "coopnav/gcs/mavlink/1/HEARTBEAT", "coopnav/ugv/targets",
                          "/foxglove/log"])


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(topics, st.floats(0.0, 1e5), payloads), max_size=12))
def test_messages_round_trip_in_log_time_order(tmp_path_factory, messages):
    path = tmp_path_factory.mktemp("log") / "run.mcap"
    with LogWriter(path, {"planner": "adp"}, "name = 'x'\n") as w:
        for topic, t_s, obj in messages:
            w.write(topic, t_s, encode_payload(obj), bus_schema(topic))
    log = read_log(path)
    assert log.complete and log.problem == "" and log.run == {"planner": "adp"}
    assert log.attachments["scenario.toml"] == b"name = 'x'\n"
    want = sorted(((t, round(s * 1e9) / 1e9, o) for t, s, o in messages), key=lambda m: m[1])
    got = [(m.topic, m.log_time_s, m.data) for m in log.messages]
    assert [g[1] for g in got] == pytest.approx([w[1] for w in want], abs=1e-9)
    assert sorted(json.dumps(g[2], sort_keys=True) for g in got) == \
        sorted(json.dumps(w[2], sort_keys=True) for w in want)


def test_channels_carry_the_schema_of_their_kind(tmp_path):
    path = tmp_path / "run.mcap"
    with LogWriter(path, {}) as w:
        w.write("coopnav/truth/ugv/pose", 1.0,
                encode_payload(pose_to_json("ugv", 0.9, (1, 2, 0, 0), 0)),
                bus_schema("coopnav/truth/ugv/pose"), publish_time_s=0.9)
        w.write("coopnav/ugv/targets", 2.0, b'{"a": 1}', bus_schema("coopnav/ugv/targets"))
        w.write("coopnav/ugv/notes", 3.0, b'{"a": 1}', bus_schema("coopnav/ugv/notes"))
    log = read_log(path)
    pose, looks, other = log.messages
    assert pose.schema_name == "coopnav.TruthPose" and pose.publish_time_s == 0.9
    assert looks.schema_name == "coopnav.TargetDetections"  # stored as sent, schema and all
    assert other.schema_name == ANY_JSON_SCHEMA["title"]


def test_a_log_cut_short_is_read_to_its_last_flushed_chunk(tmp_path):
    path = tmp_path / "run.mcap"
    w = LogWriter(path, {"speedup": "10"}, "name = 'x'\n")
    for k in range(50):
        w.write("coopnav/ugv/targets", 0.1 * k, encode_payload({"k": k}), ANY_JSON_SCHEMA)
        if k == 29:
            w.flush()
    flushed = path.read_bytes()
    for k in range(50, 60):  # never flushed: what a killed writer loses
        w.write("coopnav/ugv/targets", 0.1 * k, encode_payload({"k": k}), ANY_JSON_SCHEMA)
    cut = tmp_path / "cut.mcap"
    for data in (flushed, flushed[:-3]):
        cut.write_bytes(data)
        log = read_log(cut)
        assert not log.complete and "did not finish" in log.problem
        assert log.run == {"speedup": "10"} and "scenario.toml" in log.attachments
        ks = [m.data["k"] for m in log.messages]
        assert ks == list(range(len(ks))) and 0 < len(ks) <= 30
    assert [m.data["k"] for m in read_log(tmp_path / "cut.mcap").messages][-1] <= 29
    w.close()
    assert read_log(path).complete and len(read_log(path).messages) == 60


def test_not_a_log_is_one_clear_error(tmp_path):
    bad = tmp_path / "notes.mcap"
    bad.write_text("hello")
    with pytest.raises(LogError, match="not an MCAP file"):
        read_log(bad)
    with pytest.raises(LogError, match="cannot read"):
        read_log(tmp_path / "missing.mcap")


def test_undecodable_messages_are_counted_and_skipped(tmp_path):
    path = tmp_path / "run.mcap"
    with LogWriter(path, {}) as w:
        w.write("coopnav/a/targets", 0.0, b"not json", ANY_JSON_SCHEMA)
        w.write("coopnav/a/targets", 1.0, b"[1, 2]", ANY_JSON_SCHEMA)
        w.write("coopnav/a/targets", 2.0, b'{"ok": true}', ANY_JSON_SCHEMA)
    log = read_log(path)
    assert log.undecodable == 2 and [m.data for m in log.messages] == [{"ok": True}]


def test_topic_patterns_match_as_zenoh_key_expressions(tmp_path):
    path = tmp_path / "run.mcap"
    with LogWriter(path, {}) as w:
        for i, topic in enumerate(["coopnav/gcs/mavlink/1/HEARTBEAT",
                                   "coopnav/gcs/mavlink/2/HEARTBEAT", "coopnav/uav/obstacles",
                                   "coopnav/map/obstacles", "/tf"]):
            w.write(topic, float(i), b"{}", ANY_JSON_SCHEMA)
    log = read_log(path)
    assert [m.topic for m in log.on("coopnav/gcs/mavlink/*/HEARTBEAT")] == \
        ["coopnav/gcs/mavlink/1/HEARTBEAT", "coopnav/gcs/mavlink/2/HEARTBEAT"]
    assert len(log.on("coopnav/*/obstacles")) == 2 and len(log.on("coopnav/**")) == 4
    assert log.on("/tf")[0].log_time_s == 4.0 and log.on("coopnav/nothing") == []


def test_the_scenario_comes_back_from_the_attachment(tmp_path):
    path = tmp_path / "run.mcap"
    text = resolve_scenario("paper").read_text()
    with LogWriter(path, {}, text):
        pass
    assert read_log(path).scenario().name == "paper"
    with LogWriter(tmp_path / "none.mcap", {}):
        pass
    with pytest.raises(LogError, match="no scenario.toml"):
        read_log(tmp_path / "none.mcap").scenario()
    with LogWriter(tmp_path / "bad.mcap", {}, "name = 3\n"):
        pass
    with pytest.raises(LogError, match="unreadable"):
        read_log(tmp_path / "bad.mcap").scenario()
    assert RUN_METADATA == "coopnav.run"


def test_a_damaged_chunk_is_reported_as_damage_not_as_a_log_cut_short(tmp_path):
    path = tmp_path / "run.mcap"
    with LogWriter(path, {}) as w:
        for k in range(200):
            w.write("coopnav/a/targets", 0.1 * k, encode_payload({"k": k, "pad": "x" * 50}),
                    ANY_JSON_SCHEMA)
            if k % 50 == 49:
                w.flush()
    data = bytearray(path.read_bytes())
    for i in range(len(data) // 2, len(data) // 2 + 40):  # inside the third chunk
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))
    log = read_log(path)
    assert not log.complete and log.problem.startswith("the log is damaged")
    assert [m.data["k"] for m in log.messages] == list(range(len(log.messages)))
    assert 50 <= len(log.messages) < 200
