"""``coopnav run`` with faults: lossy MAVLink links through lockstep link proxies.

Real processes, real UDP MAVLink through real ``coopnav linkproxy`` processes, real zenoh and a
real MCAP log on loopback. A run with faults is as reproducible as one without (the proxies
draw their faults on the lockstep clock from a fixed seed), so each test asserts what one
seed gives."""

from __future__ import annotations

import os
import re
import signal
import socket
from pathlib import Path

import numpy as np
import pytest

from vehicles.mavlink import Codec, mavlink
from fusion.bus.session import Bus
from fusion.bus.config import BusConfig
from fusion.fuser import Fuser
from fusion.mapping.policy import Policy
from fusion.bus.codecs import map_from_json, scan_from_json
from gcs.log.mcaplog import read_log
from sitl.bench.faults import forged_scan
from sitl.run.launcher import wait_for
from short_missions import SHORT, SHORT_FOUR
from coopnav_runs import DEADLINE_WALL_S, SPEEDUP, CoopnavRun, Watch, disturbed_after_goal_1

pytestmark = [pytest.mark.integration, pytest.mark.timeout(600)]


def _proxy_counts(run_dir, vehicle: str) -> list[tuple[int, int]]:
    """(datagrams in, lost) of each direction, from the proxy's last log line."""
    text = (run_dir / f"link-{vehicle}.log").read_text()
    return [(int(a), int(b)) for a, b in re.findall(r"(\d+) in, \d+ out, (\d+) lost", text)]


def test_a_mission_succeeds_over_links_losing_30_percent_each_way(tmp_path):
    run = CoopnavRun(tmp_path, "--scenario", SHORT, "--planner", "adp", "--speedup", "max",
                     "--mavlink-loss", "0.3", "--mavlink-seed", "2")
    try:
        code = run.wait(DEADLINE_WALL_S * 2)
        stdout, run_dir = run.stdout, run.run_dir()
    finally:
        run.close()
    assert code == 0, stdout
    assert "mission SUCCEEDED" in stdout and re.search(r"collisions\s+0$", stdout, re.M)
    for vehicle in ("ugv", "uav"):
        for received, lost in _proxy_counts(run_dir, vehicle):
            # about 30%: within 0.1 of it (2.7 sigma at 150 datagrams; the proxies' draws
            # themselves are tests/sitl/link/test_linkfaults.py's)
            assert received > 150 and 0.2 < lost / received < 0.4
    log = read_log(run_dir / "run.mcap")
    # commands that went unanswered were sent again, their confirmation counting the resends
    resent = [m.data["fields"]["confirmation"]
              for m in log.on("coopnav/gcs/mavlink/*/COMMAND_LONG")
              if m.data["direction"] == "out"]
    assert max(resent) >= 1
    # and no upload given up: with 30% lost each way an item's exchange fails all six tries
    # about once in 50, so a run of some seeds has one (seed 0's: its next upload went through);
    # this seed's run has none
    events = [m.data for m in log.on("coopnav/gcs/events")]
    assert not [e for e in events if "mission upload" in e["text"] and "tries" in e["text"]]


def _killed(pid: int) -> None:
    os.kill(pid, signal.SIGKILL)


def test_a_ugv_killed_mid_mission_ends_it_with_the_reason_and_the_uav_lands(tmp_path):
    code, stdout, run_dir = disturbed_after_goal_1(tmp_path, "ugv", _killed)
    assert code == 1, stdout
    assert re.search(r"^mission FAILED: ugv: no heartbeat for 30 s; the mission cannot go on "
                     r"without it \(ugv ended unexpectedly\)$", stdout, re.M), stdout
    assert "lost             ugv" in stdout
    events = [m.data for m in read_log(run_dir / "run.mcap").on("coopnav/gcs/events")]
    kinds = [e["kind"] for e in events]
    assert "end" in kinds and kinds[-1] == "landed", events[-3:]  # the UAV back on the ground


@pytest.fixture(scope="module")
def killed_run(tmp_path_factory):
    """A paced run of four short legs whose fusion node is killed (SIGKILL) once goal 1 is reached,
    its ground station once goal 2 is, its UAV once goal 3 is: (exit status, output, folder,
    the goal events seen before each kill)."""
    run = CoopnavRun(tmp_path_factory.mktemp("killed"), "--scenario",
                     SHORT_FOUR, "--speedup", f"{SPEEDUP:g}")
    watch = None
    try:
        watch = Watch(run.endpoint())
        for goal, name in ((1, "fusion"), (2, "gcs"), (3, "uav")):
            watch.wait(lambda w: w.goals() >= goal, f"goal {goal}", run)
            _killed(run.pids()[name])
        code = run.wait(DEADLINE_WALL_S)
        yield code, run.stdout, run.run_dir()
    finally:
        if watch is not None:
            watch.close()
        run.close()


def test_processes_killed_mid_mission_are_restarted_or_done_without_and_it_succeeds(
        killed_run):
    code, stdout, run_dir = killed_run
    assert code == 0 and "goals reached    4/4" in stdout and \
        re.search(r"collisions\s+0$", stdout, re.M), stdout
    for name in ("fusion", "gcs", "uav"):
        assert f"run: {name} ended unexpectedly" in stdout
    assert "restarted        fusion 1x, gcs 1x" in stdout and "lost             uav" in stdout
    texts = [m.data["text"] for m in read_log(run_dir / "run.mcap").on("coopnav/gcs/events")]
    assert "uav: no heartbeat for 5 s; its failsafe acts" in texts  # the UGV went on alone


def test_a_restarted_fusion_node_has_the_map_of_every_scan_before(killed_run):
    _, _, run_dir = killed_run
    log = read_log(run_dir / "run.mcap")
    fusion_log = (run_dir / "fusion-2.log").read_text()  # the restarted node's
    rejoined = re.search(r"fusion rejoined at t=([0-9.]+) s: (\d+) scans", fusion_log)
    assert rejoined and int(rejoined.group(2)) > 0, fusion_log
    after = [m for m in log.on("coopnav/map/obstacles")
             if m.data["stamp_s"] >= float(rejoined.group(1))]
    scans = [s for s in log.on("coopnav/*/obstacles") if s.topic != "coopnav/map/obstacles"]
    assert after
    # each map it put out is the map of every scan before it, fused in the order taken
    for m in after[:3] + after[-1:]:
        fuser = Fuser(Policy(m.data["policy"]))
        for s in scans:
            if s.log_time_s <= m.data["stamp_s"] + 1e-9:
                fuser.apply(scan_from_json(s.data))
        _, points, cov = map_from_json(fuser.take_map(m.data["stamp_s"]))
        _, got_points, got_cov = map_from_json(m.data)
        assert got_points.shape == points.shape and np.allclose(got_points, points) and \
            np.allclose(got_cov, cov), m.data["stamp_s"]


def test_a_restarted_ground_station_takes_the_mission_over(killed_run):
    _, _, run_dir = killed_run
    events = [m.data for m in read_log(run_dir / "run.mcap").on("coopnav/gcs/events")]
    texts = [e["text"] for e in events]
    # the new one took the mission over where the first had left it (goal 2 as its events
    # tell, or as the UGV stands in it: an event of its last round may not have been
    # counted), and looked at what the vehicles were doing
    assert any(re.fullmatch(r"mission resumed: taken over at goal [23] of 4 \([12] reached "
                            r"before\)", t) for t in texts), texts
    assert any(re.fullmatch(r"ugv: mission of \d+ items downloaded, at item \d+", t)
               for t in texts), texts
    assert [e["kind"] for e in events].count("start") == 1
    goals = [e["data"]["goal"] for e in events if e["kind"] == "goal"]
    assert sorted(set(goals)) == [1, 2, 3, 4] and goals[-2:] == [3, 4]


def _listening(pid: int, proto: str) -> list[int]:
    """The local ports of the sockets of process ``pid``: TCP ones listening, or UDP ones."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    ports = []
    for line in Path(f"/proc/{pid}/net/{proto}").read_text().splitlines()[1:]:
        fields = line.split()
        if fields[9] in inodes and (proto == "udp" or fields[3] == "0A"):
            ports.append(int(fields[1].rsplit(":", 1)[1], 16))
    return ports


#: where the forged scan puts an obstacle: open ground on the UGV's way to goal 1 (short.toml)
FORGED_XY_M = (1.3, 1.0)


def _forged_scan() -> dict:
    """A well-formed, plausible scan of the UGV's sensor: only where it comes from is wrong."""
    return forged_scan(FORGED_XY_M)


def test_a_secure_run_lets_no_session_without_its_credentials_in_and_refuses_unsigned_mavlink(
        tmp_path):
    # paced so that the mission is still flying when the intruders have their go
    run = CoopnavRun(tmp_path, "--scenario", SHORT, "--speedup", "5", "--secure")
    intruders: list[Bus] = []
    heard: list[str] = []
    watch = None
    try:
        endpoint = run.endpoint()
        assert wait_for(lambda: {"record", "fusion", "uav", "ugv", "gcs"} <= set(run.pids()) and
                        (run.run_dir() / "secrets" / "zenoh.credentials").exists(), 120)
        credentials = run.run_dir() / "secrets" / "zenoh.credentials"
        assert credentials.stat().st_mode & 0o077 == 0
        assert (run.run_dir() / "secrets").stat().st_mode & 0o077 == 0
        # every zenoh port of every process: the recorder's, and each peer's own listener
        assert wait_for(lambda: all(_listening(pid, "tcp") for pid in run.pids().values()), 120)
        ports = {p for pid in run.pids().values() for p in _listening(pid, "tcp")}
        assert int(endpoint.rsplit(":", 1)[1]) in ports and len(ports) >= 5
        listeners, talkers = [], []  # a session hears its own puts: two at each port
        for port in sorted(ports):
            for group in (listeners, talkers):
                group.append(Bus(BusConfig(connect=(f"tcp/127.0.0.1:{port}",))).open())
        intruders = listeners + talkers
        for bus in listeners:
            bus.subscribe("coopnav/**", lambda key, obj: heard.append(key))
        # the run's own credentials see it go on: a positive control for the silence
        watch = Bus(BusConfig(connect=(endpoint,), credentials=credentials)).open()
        seen = []
        watch.subscribe("coopnav/truth/ugv/pose", lambda key, obj: seen.append(obj["stamp_s"]))
        assert wait_for(lambda: len(seen) > 10, 120)
        # forged input: a scan on the UGV's key, and unsigned commands to both vehicles
        codec = Codec(255, 190)
        disarm = mavlink.MAVLink_command_long_message(
            2, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for _ in range(5):
                for bus in talkers:
                    bus.publish("coopnav/ugv/obstacles", _forged_scan())
                for name in ("ugv", "uav"):
                    for port in _listening(run.pids()[name], "udp"):
                        s.sendto(codec.encode(disarm), ("127.0.0.1", port))
        assert run.popen.poll() is None, "the mission was over before the intruders tried"
        code = run.wait(DEADLINE_WALL_S)
        stdout, run_dir = run.stdout, run.run_dir()
    finally:
        for bus in intruders + ([watch] if watch else []):
            bus.close()
        run.close()
    assert code == 0 and "goals reached    2/2" in stdout, stdout
    assert "secured          MAVLink 2 signing" in stdout
    assert heard == []  # nothing of the run reached a session without its credentials
    log = read_log(run_dir / "run.mcap")
    assert not [m for m in log.on("coopnav/ugv/obstacles") if m.data.get("seq") == 10**6]
    for m in log.on("coopnav/map/obstacles"):  # nor did the forged obstacle reach fusion
        _, points, _ = map_from_json(m.data)
        assert len(points) == 0 or np.hypot(*(points - FORGED_XY_M).T).min() > 0.3
    for name in ("ugv", "uav"):  # the unsigned commands went nowhere, and were counted
        assert re.search(rf"{name} dropped [1-9]\d* datagrams of senders other than its peer",
                         (run_dir / f"{name}.log").read_text())
    assert not (run_dir / "secrets").exists()  # the run's key and credentials are gone
    for path in run_dir.rglob("*"):  # and were never written anywhere else
        if path.is_file():
            data = path.read_bytes()
            assert b"zenoh.credentials" not in data or path.suffix == ".log"
