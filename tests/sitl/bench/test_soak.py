"""``coopnav bench soak``: the verdict computed from mission samples (no process), the parsing
of /proc and of a run's files, and two real missions end to end."""

from __future__ import annotations

import json
import math
import os
from dataclasses import replace
from pathlib import Path

import pytest

from sitl.bench import soak as soak_mod
from short_missions import SHORT
from sitl.bench.soak import (COUNT_LEAK_LIMIT, ChildSampler, MissionSample, growth, own_usage,
                             read_processes, report_lines, sample_line, soak, soak_report,
                             status_mib, trend)

CHILD_MIB = {"record": 150.0, "fusion": 290.0, "uav": 110.0, "ugv": 80.0, "gcs": 310.0}


def sample(index: int, rss_mib: float = 240.0, fds: int = 23, py_threads: int = 1,
           os_threads: int = 10, success: bool = True, children: dict | None = None
           ) -> MissionSample:
    return MissionSample(index, 100.0, 30.0, success, "all goals reached", rss_mib, fds,
                         py_threads, os_threads, dict(CHILD_MIB if children is None
                                                      else children))


def steady(n: int = 5, **last) -> list[MissionSample]:
    """``n`` missions with the same measures, the last one's changed by ``last``."""
    samples = [sample(i) for i in range(1, n + 1)]
    samples[-1] = replace(samples[-1], **last)
    return samples


def test_steady_missions_are_ok():
    report = soak_report(steady(), wall_s=150.0)
    assert report.ok and report.problems == ()
    assert report.missions == 5 and report.sim_s == 500.0 and report.wall_s == 150.0
    assert report.rss_growth == 0.0 and report.rss_first_mib == report.rss_last_mib == 240.0
    assert report.child_growth == {n: 0.0 for n in CHILD_MIB}
    assert not report.fd_leak and not report.thread_leak and report.failed == ()


def test_growth_below_ten_percent_is_ok():
    report = soak_report(steady(rss_mib=240.0 * 1.09))
    assert report.ok
    assert report.rss_growth == pytest.approx(0.09)


def test_the_second_half_shows_a_warm_up_that_levels_off():
    rss = [200.0, 220.0, 240.0, 250.0, 250.0, 250.0, 250.0, 250.0]
    report = soak_report([sample(i + 1, rss_mib=v) for i, v in enumerate(rss)])
    assert report.rss_growth == pytest.approx(0.25) and not report.ok
    assert report.rss_growth_second_half == 0.0 and report.rss_max_mib == 250.0
    assert report.rss_trend_mib_per_mission > 0


def test_growth_of_ten_percent_or_more_is_not_ok():
    report = soak_report(steady(rss_mib=240.0 * 1.12))
    assert not report.ok
    assert report.rss_growth == pytest.approx(0.12)
    assert any("soak's resident memory grew +12.0%" in p for p in report.problems)


def test_the_growth_is_measured_from_the_first_mission_not_before_it():
    # the first mission loads everything (zenoh, numba, matplotlib): what comes after counts
    samples = [sample(1, rss_mib=200.0)] + [sample(i, rss_mib=215.0) for i in range(2, 6)]
    report = soak_report(samples)
    assert report.rss_growth == pytest.approx(0.075) and report.ok


def test_a_child_whose_peak_grows_ten_percent_makes_it_not_ok():
    grown = dict(CHILD_MIB, fusion=CHILD_MIB["fusion"] * 1.2)
    report = soak_report(steady(child_peak_rss_mib=grown))
    assert not report.ok
    assert report.child_growth["fusion"] == pytest.approx(0.2)
    assert report.child_growth["gcs"] == 0.0
    assert report.child_first_mib["fusion"] == 290.0
    assert any("fusion" in p for p in report.problems)


def test_a_child_just_below_ten_percent_is_ok():
    report = soak_report(steady(child_peak_rss_mib=dict(CHILD_MIB, gcs=CHILD_MIB["gcs"] * 1.05)))
    assert report.ok and report.child_growth["gcs"] == pytest.approx(0.05)


def leaking(field: str, per_mission: int = 1, n: int = 6) -> list[MissionSample]:
    """``n`` missions whose ``field`` grows by ``per_mission`` with each."""
    first = getattr(sample(1), field)
    return [replace(sample(i), **{field: first + per_mission * (i - 1)})
            for i in range(1, n + 1)]


def test_an_fd_leak_is_detected():
    report = soak_report(leaking("fds"))  # 23, 24, ... 28
    assert report.fd_leak and not report.thread_leak and not report.ok
    assert (report.fds_first, report.fds_last, report.fds_tail_min) == (23, 28, 26)
    assert any("file descriptors grew from 23 to 26" in p for p in report.problems)


def test_a_couple_of_fds_more_is_not_a_leak():
    samples = [replace(s, fds=23 + COUNT_LEAK_LIMIT) for s in steady()]
    samples[0] = sample(1)
    report = soak_report(samples)
    assert not report.fd_leak and report.ok


@pytest.mark.parametrize("field", ["py_threads", "os_threads"])
def test_a_thread_leak_is_detected(field):
    report = soak_report(leaking(field))
    assert report.thread_leak and not report.fd_leak and not report.ok
    assert any("threads grew" in p for p in report.problems)


def test_a_worker_thread_still_there_after_the_last_mission_alone_is_not_a_leak():
    # zenoh's runtime starts worker threads that end a while after a mission: the OS count
    # after a mission comes and goes; a leak stays
    samples = steady(os_threads=10 + COUNT_LEAK_LIMIT + 1)
    report = soak_report(samples)
    assert not report.thread_leak and report.ok
    assert report.os_threads_last == 13 and report.os_threads_tail_min == 10


def test_with_two_missions_the_second_is_compared_with_the_first():
    report = soak_report([sample(1), sample(2, fds=23 + COUNT_LEAK_LIMIT + 1)])
    assert report.fd_leak and report.fds_tail_min == 26


def test_a_failed_mission_makes_it_not_ok():
    samples = steady()
    samples[2] = replace(samples[2], success=False, reason="held by gcs for 60 s")
    report = soak_report(samples)
    assert not report.ok and report.failed == (3,)
    assert any("1 of 5 missions failed (3)" in p for p in report.problems)
    assert "soak NOT OK:" in report_lines(samples, report)


def test_a_child_missing_from_a_failed_mission_is_compared_where_it_was_seen():
    samples = steady(n=3)
    without_fusion = {n: v for n, v in CHILD_MIB.items() if n != "fusion"}
    samples[2] = replace(samples[2], success=False, child_peak_rss_mib=without_fusion)
    report = soak_report(samples)
    assert report.child_last_mib["fusion"] == 290.0 and report.child_growth["fusion"] == 0.0
    assert report.failed == (3,)


def test_no_mission_is_not_ok():
    report = soak_report([])
    assert not report.ok and report.missions == 0


def test_growth_and_trend():
    assert growth(100.0, 110.0) == pytest.approx(0.1)
    assert growth(0.0, 0.0) == 0.0 and growth(0.0, 1.0) == math.inf
    assert trend([1.0]) == 0.0 and trend([1.0, 2.0, 3.0]) == pytest.approx(1.0)
    assert trend([5.0, 5.0, 5.0, 5.0]) == 0.0


def test_the_lines_and_the_json_show_the_figures(tmp_path):
    samples = steady(rss_mib=250.0)
    report = soak_report(samples, wall_s=60.0)
    lines = report_lines(samples, report)
    assert lines[0] == "soak: 5 missions, 0.14 simulated h in 1.0 wall min"
    assert any(line.startswith("soak process RSS    240.0 MiB after mission 1, 250.0 MiB "
                               "after mission 5 (+4.2%") for line in lines)
    assert "peak RSS fusion     290.0 -> 290.0 MiB (+0.0%)" in lines
    assert lines[-1].startswith("soak OK")
    line = sample_line(samples[1], samples[0], 200.0, 7200.0)
    assert "mission 2 ok" in line and "fds 23 (+0)" in line and "fusion 290" in line
    path = tmp_path / "soak.json"
    soak_mod.write_json(path, samples, replace(report, rss_growth=math.inf))
    doc = json.loads(path.read_text())
    assert len(doc["missions"]) == 5 and doc["missions"][0]["child_peak_rss_mib"] == CHILD_MIB
    assert doc["report"]["ok"] is True and doc["report"]["rss_growth"] is None


def test_status_fields_and_processes_txt(tmp_path):
    assert status_mib({"VmHWM": "2048 kB"}, "VmHWM") == 2.0
    assert status_mib({}, "VmHWM") is None and status_mib({"VmHWM": ""}, "VmHWM") is None
    (tmp_path / "processes.txt").write_text("record 12\nfusion 34\nbad line here\n")
    assert read_processes(tmp_path) == [("record", 12), ("fusion", 34)]
    assert read_processes(tmp_path / "nowhere") == []
    usage = own_usage()
    assert usage.rss_mib > 0 and usage.fds > 0 and usage.py_threads >= 1
    assert usage.os_threads >= usage.py_threads


def test_the_sampler_reads_only_its_own_children(tmp_path):
    import socket
    import subprocess
    import sys

    from sitl.run.launcher import free_port

    child = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"],
                             stdin=subprocess.PIPE)
    try:
        # our child, and this process itself (whose parent is not this process)
        (tmp_path / "processes.txt").write_text(f"kid {child.pid}\nme {os.getpid()}\n")
        sampler = ChildSampler()
        sampler.on_line("mission under way")  # not the first line of a run: nothing yet
        assert sampler.run_dir is None
        port = free_port(socket.SOCK_STREAM)  # only named in the line: nothing listens
        sampler.on_line(f"run: paper, planner adp, speedup max, processes in {tmp_path}, "
                        f"zenoh on tcp/127.0.0.1:{port}")
        assert sampler.run_dir == tmp_path
        peaks = sampler.stop()
    finally:
        child.stdin.close()
        child.wait(10)
    assert set(peaks) == {"kid"} and peaks["kid"] > 0


def test_the_command_line_options():
    from sitl.cli import build_parser

    p = build_parser()
    args = p.parse_args(["bench", "soak"])
    assert (args.sim_hours, args.scenario, args.out, args.json) == (2.0, "paper",
                                                                  Path("runs/soak"), None)
    args = p.parse_args(["bench", "soak", "--sim-hours", "0.5", "--json", "s.json", "--out",
                         "x"])
    assert (args.sim_hours, args.json, args.out) == (0.5, Path("s.json"), Path("x"))


@pytest.mark.integration
@pytest.mark.timeout(600)
def test_two_real_missions(tmp_path):
    lines: list[str] = []
    # the short mission is 23 simulated s from its start: 0.008 h (28.8 s) takes two of them
    # (the soak of the paper's mission, two simulated hours of it, is coopnav bench soak's)
    report = soak(sim_hours=0.008, scenario=SHORT, out=tmp_path / "runs",
                  json_path=tmp_path / "soak.json", progress=lines.append)
    doc = json.loads((tmp_path / "soak.json").read_text())
    missions = doc["missions"]
    assert len(missions) == 2 and report.missions == 2, lines
    for m in missions:
        assert m["success"], lines
        assert m["rss_mib"] > 0 and m["fds"] > 0 and m["py_threads"] >= 1
        assert m["os_threads"] >= m["py_threads"]
        assert set(m["child_peak_rss_mib"]) == {"record", "fusion", "uav", "ugv", "gcs"}
        assert all(v > 0 for v in m["child_peak_rss_mib"].values()), m
    assert report.sim_s >= 0.008 * 3600 and report.rss_first_mib == missions[0]["rss_mib"]
    assert doc["report"]["ok"] == report.ok and set(report.child_growth) == set(
        missions[0]["child_peak_rss_mib"])
    assert sum(line.startswith("soak: mission ") for line in lines) == 2
    assert any(line.startswith("soak OK") or line == "soak NOT OK:" for line in lines)
