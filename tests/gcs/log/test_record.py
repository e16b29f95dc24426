"""The recorder: its core on a log file, and ``coopnav record`` as a process on real zenoh."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from fusion.bus.session import Bus, encode_payload, query, wait_for_subscriber
from fusion.bus.config import BusConfig
from fusion.bus.history import HISTORY_KEY
from fusion.mapping.features import Feature
from fusion.bus.codecs import map_to_json, pose_to_json
from gcs.log.mcaplog import LogWriter, read_log
from gcs.log.record import Recording
from sitl.run.launcher import coopnav_argv, free_port
from vehicles.scenario import load_scenario, resolve_scenario


def output_so_far(proc: subprocess.Popen) -> str:
    return "the recorder did not subscribe" if proc.poll() is None else proc.communicate()[0]


def _pose(t_s: float, vehicle: str = "ugv") -> dict:
    return pose_to_json(vehicle, t_s, (1.0 + t_s, 2.0, 0.0, 0.5), 0)


def test_each_bus_message_is_kept_as_it_came_with_its_foxglove_views(tmp_path):
    paper = load_scenario("paper")
    path = tmp_path / "run.mcap"
    with LogWriter(path, {"planner": "adp"}) as writer:
        rec = Recording(writer, paper)
        rec.start(0.0)
        for k in range(30):  # 3 s of true poses at 10 Hz
            obj = _pose(0.1 * k)
            rec.record(0.1 * k + 0.01, "coopnav/truth/ugv/pose", obj, encode_payload(obj))
        feature = Feature(0, np.array([2.0, 1.0]), np.eye(2) * 1e-3, 5, ("ugv",))
        m = map_to_json(1.0, "kalman", 3, 40, 0, [feature])
        rec.record(1.0, "coopnav/map/obstacles", m, encode_payload(m))
        rec.record(1.5, "coopnav/gcs/events", {"bad": "event"}, b'{"bad": "event"}')
        for stamp in (float("inf"), 1e300, -5.0, True):  # none of these may stop the recorder
            rec.record(1.6, "coopnav/ugv/targets", {"stamp_s": stamp}, b'{"stamp_s": 1}')
    log = read_log(path)
    topics = log.topics()
    assert topics["coopnav/truth/ugv/pose"] == 30 and topics["/tf"] == 30
    assert topics["/foxglove/vehicles"] == 1  # fixed in its frame: /tf moves it
    assert topics["/foxglove/obstacles"] == 1 and topics["/foxglove/map"] == 1
    assert topics["coopnav/gcs/events"] == 1 and "/foxglove/log" not in topics
    assert [m.publish_time_s for m in log.on("coopnav/ugv/targets")] == [1.6] * 4
    first = log.on("coopnav/truth/ugv/pose")[0]
    assert first.data == _pose(0.0) and first.publish_time_s == 0.0
    assert first.log_time_s == pytest.approx(0.01)


@pytest.mark.integration
def test_coopnav_record_writes_what_is_published_and_closes_the_log_on_sigterm(tmp_path):
    port = free_port(socket.SOCK_STREAM)
    endpoint = f"tcp/127.0.0.1:{port}"
    out = tmp_path / "run.mcap"
    proc = subprocess.Popen(coopnav_argv("record", "--out", str(out), "--scenario", "paper",
                                         "--planner", "adp", "--seed", "7", "--speedup", "10",
                                         "--zenoh-listen", endpoint),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.1)
        with Bus(BusConfig(connect=(endpoint,))) as bus:
            # the recorder subscribes to everything, and answers on its history once it has
            assert wait_for_subscriber(bus, "coopnav/truth/ugv/pose", 120.0), output_so_far(proc)
            deadline = time.monotonic() + 120.0
            while not query(bus, HISTORY_KEY):
                assert time.monotonic() < deadline, "the recorder's history never answered"
            for k in range(20):
                bus.publish("coopnav/truth/ugv/pose", _pose(0.1 * k))
            bus.session.put("coopnav/gcs/events", b"\xff not json")
            bus.publish("coopnav/ugv/targets", {"anything": [1, 2]})
            # the last message (a look, which the recorder's history keeps) has arrived, and
            # with it the ones before it on this session's one link
            deadline = time.monotonic() + 120.0
            while b'"anything"' not in b"".join(query(bus, HISTORY_KEY)):
                assert time.monotonic() < deadline, "the recorder never got the messages"
        proc.send_signal(signal.SIGTERM)
        output, _ = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    assert proc.returncode == 0, output
    assert f"messages in {out}" in output and "1 malformed payloads dropped" in output
    log = read_log(out)
    assert log.complete
    assert [m.data["stamp_s"] for m in log.on("coopnav/truth/ugv/pose")] == \
        pytest.approx([0.1 * k for k in range(20)])
    assert log.on("coopnav/ugv/targets")[0].data == {"anything": [1, 2]}
    assert log.run["scenario"] == "paper" and log.run["planner"] == "adp"
    assert log.run["seed"] == "7" and log.run["speedup"] == "10"
    assert log.run["software"].startswith("coopnav ")
    assert log.attachments["scenario.toml"] == resolve_scenario("paper").read_bytes()
    assert log.topics()["/foxglove/obstacles"] == 1


def test_bad_arguments_are_refused_in_one_line(tmp_path):
    done = subprocess.run([sys.executable, "-m", "sitl", "record", "--out", str(tmp_path / "x.txt")],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip() == f"coopnav: error: --out {tmp_path / 'x.txt'}: expected a " \
                                  f"file name ending in .mcap"
