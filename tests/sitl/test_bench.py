"""``coopnav bench sitl`` runs the SITL processes at several speedups and reports them."""

from __future__ import annotations

import json
import subprocess

import pytest

from sitl.launcher import coopnav_argv

pytestmark = pytest.mark.integration


def test_bench_sitl_reports_each_vehicle(tmp_path):
    out = tmp_path / "bench.json"
    result = subprocess.run(coopnav_argv("bench", "sitl", "--speedups", "10,20", "--json",
                                         str(out)), capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    assert set(data["summary"]) == {"quadrotor", "rover"}
    runs = data["runs"]
    assert [(r["vehicle"], r["speedup"]) for r in runs] == [
        ("uav", 10.0), ("uav", 20.0), ("ugv", 10.0), ("ugv", 20.0)]
    for r in runs:
        assert 0.0 < r["cpu_share"] <= 1.5
        if r["completed"]:
            assert len(r["reached_m"]) == 4
    assert "max speedup" in result.stdout
