"""``coopnav bench faults``: what it measures in a log, its table and JSON, and one real row."""

from __future__ import annotations

import io
import json
import subprocess
import sys

import pytest

from fusion.bus.session import encode_payload
from gcs.log.mcaplog import LogWriter, bus_schema
from sitl.bench.faults import CASES, FaultRow, forged_scan, lost_in_log, print_table
from short_missions import SHORT


def _log(path, scans: dict[str, list[int]], pose_stamps: list[float]):
    with LogWriter(path, {"scenario": "paper"}) as writer:
        for vehicle, seqs in scans.items():
            for seq in seqs:
                scan = {**forged_scan((1.0, 1.0)), "vehicle": vehicle, "seq": seq}
                key = f"coopnav/{vehicle}/obstacles"
                writer.write(key, 0.1 * seq, encode_payload(scan), bus_schema(key))
        for t in pose_stamps:
            pose = {"vehicle": "ugv", "stamp_s": t, "x_m": 0.0, "y_m": 0.0, "z_m": 0.0,
                    "yaw_rad": 0.0, "collisions": 0}
            writer.write("coopnav/truth/ugv/pose", t, encode_payload(pose),
                         bus_schema("coopnav/truth/ugv/pose"))
    return path


def test_what_a_log_lost_is_its_gaps(tmp_path):
    poses = [round(0.1 * i, 1) for i in range(50)] + [round(5.0 + 0.1 * i, 1) for i in
                                                      range(10, 30)]
    log = _log(tmp_path / "gaps.mcap", {"ugv": [0, 1, 2, 5, 6], "uav": [3, 4, 4, 5]}, poses)
    scans, seconds = lost_in_log(log)
    assert scans == 2  # ugv 3 and 4 missing; a repeated uav scan is no loss
    assert seconds == pytest.approx((6.0 - 4.9) - 0.2)
    whole = _log(tmp_path / "whole.mcap", {"ugv": [0, 1, 2]}, [0.0, 0.1, 0.3, 0.4])
    assert lost_in_log(whole) == (0, 0.0)  # a pose one step late is no loss
    (tmp_path / "junk.mcap").write_bytes(b"not a log")
    assert lost_in_log(tmp_path / "junk.mcap") == (-1, float("inf"))


def test_the_table_shows_every_row_and_counts_the_expected():
    rows = [FaultRow("MAVLink loss 30%", "succeeds", "SUCCEEDED: all goals reached", True, 0,
                     0.0, None, 30.0, "a.mcap"),
            FaultRow("fusion node killed", "restarted", "FAILED: x", False, 3, 1.5, 2.25, 40.0,
                     "b.mcap")]
    out = io.StringIO()
    print_table(rows, out)
    lines = out.getvalue().splitlines()
    assert len(lines) == 4 and lines[-1] == "1/2 as expected"
    assert " yes " in lines[1] and " NO " in lines[2] and "2.2" in lines[2]


def test_every_fault_the_issue_names_has_a_case():
    names = " ".join(c.name for c in CASES).lower()
    for fault in ("loss 10%", "loss 30%", "duplication", "reordering", "delay", "fusion node "
                  "killed", "ground station killed", "uav killed", "ugv killed", "recorder "
                  "killed", "forged scan", "intruding session"):
        assert fault in names, fault


@pytest.mark.integration
@pytest.mark.timeout(600)
def test_the_bench_runs_a_row_and_writes_its_json(tmp_path):
    out = subprocess.run([sys.executable, "-m", "sitl", "bench", "faults", "--faults",
                          "no fault", "--scenario", SHORT, "--json", str(tmp_path / "f.json"),
                          "--out", str(tmp_path / "runs")], capture_output=True, text=True,
                         timeout=560)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "1/1 as expected" in out.stdout
    rows = json.loads((tmp_path / "f.json").read_text())["faults"]
    assert [r["fault"] for r in rows] == ["no fault"]
    assert set(rows[0]) >= {"fault", "expected", "outcome", "as_expected", "scans_lost",
                            "log_s_lost", "recovery_s"}
    assert rows[0]["as_expected"] and rows[0]["scans_lost"] == 0
