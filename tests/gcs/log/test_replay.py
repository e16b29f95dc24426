"""gcs.log.replay: measures, figure, CSV and playback of hand-made logs of the paper scenario."""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Point

from fusion.bus.session import encode_payload
from fusion.mapping.features import Feature
from fusion.bus.codecs import map_to_json, pose_to_json, scan_to_json
from vehicles.scenario import load_scenario, resolve_scenario
from vehicles.sensors import Scan

from gcs.log.mcaplog import LogWriter, bus_schema, read_log
from gcs.log.replay import ReplayOptions, csv_name, publish_log, run_replay, write_csv
from gcs.log.measures import format_measures, measures
from gcs.log.scene import Scene, plot_at, scene_at

SPEED = 0.25        # m/s, the UGV's
RATE = 10.0         # truth poses per simulated second
START_S = 1.0       # the mission's start
#: a collision-free route through the four goals of the paper scenario
ROUTE = [(0.5, 0.5), (0.5, 4.5), (2.2, 4.5), (2.2, 2.4), (7.0, 2.4), (8.0, 4.5), (9.2, 6.5),
         (8.6, 9.0), (1.6, 8.8)]
#: the same but scraping the C-shaped obstacle's bottom edge (y = 3.0) on the way to goal 2
SCRAPING = [*ROUTE[:4], (4.0, 2.4), (5.0, 2.9), (6.0, 2.4), *ROUTE[4:]]


def _sample(route: list[tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """Positions (N, 2) and arc lengths along ``route`` at SPEED, RATE poses a second."""
    pts = np.asarray(route, dtype=float)
    seg = np.hypot(*np.diff(pts, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.arange(0.0, cum[-1] + 1e-9, SPEED / RATE)
    s = np.append(s, cum[-1]) if s[-1] < cum[-1] - 1e-9 else s
    xy = np.column_stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])])
    return xy, s


def _write(w: LogWriter, topic: str, t_s: float, payload: dict) -> None:
    w.write(topic, t_s, encode_payload(payload), bus_schema(topic), payload.get("stamp_s"))


def _event(stamp_s: float, kind: str, text: str, **data) -> dict:
    return {"stamp_s": stamp_s, "kind": kind, "level": "info", "text": text, "data": data}


def _feature(i: int, xy: tuple[float, float]) -> Feature:
    return Feature(i, np.asarray(xy, dtype=float), np.eye(2) * 0.01, 3, ("uav",))


def _boundary_points(offset_m: float) -> list[tuple[float, float]]:
    """Points on the first obstacle's boundary (x 2.1..3.1, y 0.9..1.5) moved ``offset_m``
    outward (along the edge normals, away from corners)."""
    return ([(x, 0.9 - offset_m) for x in (2.3, 2.6, 2.9)]
            + [(x, 1.5 + offset_m) for x in (2.3, 2.6, 2.9)]
            + [(2.1 - offset_m, 1.2), (3.1 + offset_m, 1.2)])


#: the targets of the logs with targets: 0 stands in the UGV's way up the first leg (x = 0.5),
#: 1 creeps north far from the route, never seen
TARGET_0 = (0.5, 3.0)
TARGET_1 = (9.0, 1.0)
TARGET_RADIUS_M = 0.1
TRACK_OFFSET_M = 0.05     # the fused track of target 0 is this far east of it
TRACKED_FROM_K = 20       # ... from the 20th pose on (t = START_S + 2 s)


def _target_messages(w: LogWriter, k: int, tk: float, xy: tuple[float, float], yaw: float,
                     seq: int, bad: bool) -> None:
    """The target messages of pose ``k``: truth every pose, looks with the scans (the UAV
    detects target 0 exactly from pose TRACKED_FROM_K on; the UGV never detects, it only
    looks), the tracks every 10th pose; with ``bad``, one malformed message of each kind at
    pose 30."""
    t1 = (TARGET_1[0], TARGET_1[1] + 0.01 * tk)
    _write(w, "coopnav/truth/targets", tk, {"stamp_s": tk, "targets": [
        {"index": i, "x_m": p[0], "y_m": p[1], "vx_mps": 0.0, "vy_mps": v,
         "radius_m": TARGET_RADIUS_M} for i, (p, v) in enumerate(((TARGET_0, 0.0), (t1, 0.01)))]})
    if k % 2 == 0:
        for vehicle, sensor in (("uav", 1.5), ("ugv", 0.75)):
            detections = [list(TARGET_0)] if vehicle == "uav" and k >= TRACKED_FROM_K else []
            _write(w, f"coopnav/{vehicle}/targets", tk, {
                "vehicle": vehicle, "sensor": "camera", "seq": seq, "stamp_s": tk,
                "pose": {"x_m": xy[0], "y_m": xy[1], "z_m": 0.0, "yaw_rad": yaw},
                "sigma_m": 0.05,
                "view": {"range_m": sensor,
                         "fov_rad": 2 * math.pi if vehicle == "uav" else math.pi / 4},
                "detections": detections})
    if k % 10 == 0:
        cov = (np.eye(4) * 0.01).tolist()
        tracks = [{"id": 3, "x_m": TARGET_0[0] + TRACK_OFFSET_M, "y_m": TARGET_0[1],
                   "vx_mps": 0.0, "vy_mps": 0.0, "cov": cov, "hits": k, "first_seen_s": 3.0,
                   "last_seen_s": tk, "sources": ["uav"]}] if k >= TRACKED_FROM_K else []
        _write(w, "coopnav/map/targets", tk, {"stamp_s": tk, "scans_applied": k,
                                               "detections_applied": k, "malformed": 0,
                                               "tracks": tracks})
    if bad and k == 30:
        _write(w, "coopnav/truth/targets", tk, {"stamp_s": tk, "targets": "nope"})
        _write(w, "coopnav/uav/targets", tk, {"vehicle": "uav", "stamp_s": tk})
        _write(w, "coopnav/map/targets", tk, {"stamp_s": tk, "tracks": [{"id": 1}]})


def make_log(path: Path, route=ROUTE, map_offset_m: float = 0.0, end: bool = True,
             close: bool = True, flush_at_s: float | None = None, targets: bool = False,
             bad_targets: bool = False) -> dict:
    """A hand-made mission log; returns facts to check against (the route's arc lengths).
    With ``targets``, the target messages of :func:`_target_messages` too."""
    scenario = load_scenario("paper")
    tol = scenario.mission.goal_tolerance_m
    xy, arc = _sample(route)
    t = START_S + arc / SPEED
    poly = [ob.polygon() for ob in scenario.obstacles]
    radius = scenario.vehicles["ugv"].radius_m
    w = LogWriter(path, {"scenario": "paper", "planner": "adp", "speedup": "1", "seed": "1"},
                  resolve_scenario("paper").read_text())
    _write(w, "coopnav/gcs/events", START_S, _event(START_S, "start", "mission started"))
    collisions, touching, seq = 0, False, 0
    for k, ((x, y), tk) in enumerate(zip(xy, t)):
        now = min(p.distance(Point(x, y)) for p in poly) < radius
        collisions += now and not touching
        touching = now
        yaw = math.atan2(*(xy[min(k + 1, len(xy) - 1)] - xy[max(k - 1, 0)])[::-1])
        _write(w, "coopnav/truth/ugv/pose", tk,
               pose_to_json("ugv", tk, (x, y, 0.0, yaw), collisions))
        _write(w, "coopnav/truth/uav/pose", tk,
               pose_to_json("uav", tk, (x + 0.3, y, 2.0, yaw), 0))
        if targets:
            _target_messages(w, k, tk, (x, y), yaw, seq, bad_targets)
        if k % 2 == 0:  # scans at 5 Hz, one point each
            for vehicle, px in (("uav", x + 1.0), ("ugv", x + 0.5)):
                scan = Scan(vehicle, "lidar", seq, tk, (x, y, 0.0, yaw), 0.05,
                            np.array([[px, y]]))
                _write(w, f"coopnav/{vehicle}/obstacles", tk, scan_to_json(scan))
            seq += 1
        if k == 50:
            _write(w, "coopnav/gcs/plan", tk,
                   {"stamp_s": tk, "planner": "adp", "next_goal": 0, "reachable": True,
                    "path": [list(p) for p in route], "goal_vertices": [2, 5, 7, 8],
                    "velocity": None, "roadmap_nodes": 40, "roadmap_edges": 120,
                    "replan_ms": 12.5, "map_version": 1,
                    **({"ctargets": [{"id": 3, "outline": [[0.5, 3.0], [1.0, 2.5], [1.0, 3.5]]}]}
                       if targets else {})})
        if flush_at_s is not None and tk >= flush_at_s and flush_at_s >= 0:
            w.flush()
            facts_flush = len(path.read_bytes())
            flush_at_s = -1.0
    end_t = float(t[-1]) + 0.1
    features = [_feature(i, p) for i, p in enumerate(_boundary_points(map_offset_m))]
    _write(w, "coopnav/map/obstacles", end_t, map_to_json(end_t, "kalman", 10, 40, 0, features))
    if end:
        _write(w, "coopnav/gcs/events", end_t,
               _event(end_t, "end", "all goals reached", status="succeeded", goals_reached=4,
                      goals=4, completion_time_s=end_t - START_S, stalled_at_m=None))
    if close:
        w.close()
    else:
        w.flush()
    # the time of the first pose within the tolerance of each goal, in order
    goal_arcs, k = [], 0
    for g in scenario.goals:
        d = np.hypot(*(xy - np.asarray(g.position_m)).T)
        k = k + int(np.argmax(d[k:] <= tol))
        goal_arcs.append(arc[k])
    facts = {"goal_times": [a / SPEED for a in goal_arcs], "length": float(arc[-1]),
             "end_t": end_t, "poses": len(xy), "collisions": collisions,
             "scans": 2 * seq, "writer": w, "t": t, "xy": xy}
    if flush_at_s == -1.0:
        facts["flushed_bytes"] = facts_flush
    return facts


@pytest.fixture
def mission(tmp_path):
    path = tmp_path / "run.mcap"
    facts = make_log(path)
    return read_log(path), facts


# ------------------------------------------------------------------------------ measures


def test_measures_of_a_clean_mission(mission):
    run_log, facts = mission
    m = measures(run_log)
    assert m.complete and m.problem == ""
    assert m.start_s == pytest.approx(START_S)
    assert m.goals == 4 and m.goals_reached == 4
    assert len(m.goal_times_s) == 4
    for got, want in zip(m.goal_times_s, facts["goal_times"]):
        # the crossing (t) lies between the first pose inside and the one before it (0.1 s)
        assert START_S + want - 0.1 - 1e-9 <= got <= START_S + want + 1e-9
    # reached before arriving, by the tolerance: about 0.8 s before at 0.25 m/s
    assert m.goal_times_s[-1] < START_S + facts["length"] / SPEED
    assert m.completion_time_s == pytest.approx(facts["goal_times"][-1], abs=0.1)
    assert m.path_length_m == pytest.approx(facts["length"], abs=0.05)
    assert m.collisions == 0 and m.uav_collisions == 0
    assert m.min_clearance_m is not None and m.min_clearance_m > 0
    assert m.success
    assert m.gcs_status == "succeeded" and m.gcs_reason == "all goals reached"
    assert m.gcs_goals_reached == 4
    assert m.gcs_completion_time_s == pytest.approx(facts["end_t"] - START_S)
    assert m.end_s == pytest.approx(facts["end_t"])
    assert m.map_features == 8 and m.map_rms_m == pytest.approx(0.0, abs=1e-9)
    text = format_measures(m)
    assert "cut short" not in text
    assert "goals reached     4 of 4" in text or "4 of 4" in text
    assert len(text.splitlines()) >= 10


def test_a_collision_is_counted_and_the_mission_fails(tmp_path):
    facts = make_log(tmp_path / "hit.mcap", route=SCRAPING)
    assert facts["collisions"] == 1
    m = measures(read_log(tmp_path / "hit.mcap"))
    assert m.collisions == 1
    assert m.min_clearance_m is not None and m.min_clearance_m < 0
    assert m.min_clearance_m == pytest.approx(-0.05, abs=0.01)
    assert m.goals_reached == 4 and m.completion_time_s is not None
    assert not m.success
    # the ground station's own verdict is reported, not used
    assert m.gcs_status == "succeeded"


def test_map_error_is_the_rms_distance_to_the_true_boundaries(tmp_path):
    make_log(tmp_path / "off.mcap", map_offset_m=0.1)
    m = measures(read_log(tmp_path / "off.mcap"))
    assert m.map_rms_m == pytest.approx(0.1, abs=1e-6)
    assert m.map_features == 8


def test_without_an_end_event_the_path_runs_to_the_last_pose(tmp_path):
    facts = make_log(tmp_path / "noend.mcap", end=False)
    m = measures(read_log(tmp_path / "noend.mcap"))
    assert m.gcs_status is None and m.gcs_reason is None and m.gcs_completion_time_s is None
    assert m.end_s == pytest.approx(START_S + facts["length"] / SPEED)
    assert m.path_length_m == pytest.approx(facts["length"], abs=0.05)
    assert "no end event" in format_measures(m)


def test_a_log_cut_short_is_measured_up_to_where_it_ends(tmp_path):
    full = tmp_path / "full.mcap"
    facts = make_log(full, close=False, flush_at_s=START_S + 30.0)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(full.read_bytes()[:facts["flushed_bytes"]])
    facts["writer"].close()
    run_log = read_log(cut)
    assert not run_log.complete
    m = measures(run_log)
    assert not m.complete and m.problem
    assert 0 < m.goals_reached < 4 and not m.success
    assert m.gcs_status is None
    assert m.end_s == pytest.approx(START_S + 30.0, abs=0.2)
    first = format_measures(m).splitlines()[0]
    assert first.startswith("log cut short")
    assert f"t = {m.end_s:.1f} s" in format_measures(m)
    # one line says how far it reads, with no exception's name in it
    assert sum("read up to" in line for line in format_measures(m).splitlines()) == 1
    assert "(" not in first and "Error" not in first and "EndOfFile" not in first


def test_a_log_cut_before_the_mission_started_gives_it_no_span(mission, tmp_path):
    run_log, _ = mission
    cut = tmp_path / "early.mcap"
    cut.write_bytes(run_log.path.read_bytes()[:3000])
    m = measures(read_log(cut))
    assert not m.started
    assert "mission span      - (the mission did not start)" in format_measures(m)


def test_a_log_without_targets_has_no_target_measures(mission):
    m = measures(mission[0])
    assert m.targets == () and m.target_messages_skipped == 0
    assert "targets:" not in format_measures(m)


def test_target_measures_of_a_log_with_targets(tmp_path):
    facts = make_log(tmp_path / "targets.mcap", targets=True)
    m = measures(read_log(tmp_path / "targets.mcap"))
    assert m.target_messages_skipped == 0
    t0, t1 = m.targets
    assert (t0.index, t1.index) == (0, 1)
    # the UAV's first detection is with pose TRACKED_FROM_K (a scan pose, k even)
    assert t0.first_detection_s == pytest.approx(facts["t"][TRACKED_FROM_K] - START_S)
    # the UGV, heading north up x = 0.5 at 0.25 m/s, first sees target 0's disk at range 0.75:
    # its first look (5 Hz) with y >= 3.0 - 0.1 - 0.75
    y = facts["xy"][:, 1]
    k = next(k for k in range(0, len(y), 2) if y[k] >= TARGET_0[1] - TARGET_RADIUS_M - 0.75)
    assert t0.ugv_measured_s == pytest.approx(facts["t"][k] - START_S)
    # tracked in the frames from pose 20 on, of those every 10th pose up to the end
    frames = [kk for kk in range(0, facts["poses"], 10)]
    tracked = [kk for kk in frames if kk >= TRACKED_FROM_K]
    assert t0.tracked_fraction == pytest.approx(len(tracked) / len(frames))
    assert t0.track_rmse_m == pytest.approx(TRACK_OFFSET_M)
    assert not t1.detected and not t1.ugv_measured
    assert (t1.tracked_fraction, t1.track_rmse_m) == (0.0, None)
    text = format_measures(m)
    assert "targets: 1 detected of 2, 1 measured by the UGV" in text
    header = next(line for line in text.splitlines() if "first detection (t)" in line)
    for column in ("target", "UGV measured (t)", "tracked (%)", "track RMS (m)", "tracks"):
        assert column in header
    # numbered from 1 (as the figure has them), times in t, and the track that followed it
    # (the id the ground station's events name)
    assert t0.track_ids == (3,) and t1.track_ids == ()
    row0 = text.splitlines()[text.splitlines().index(header) + 1].split()
    assert row0 == ["1", f"{START_S + t0.first_detection_s:.1f}",
                    f"{START_S + t0.ugv_measured_s:.1f}",
                    f"{100 * t0.tracked_fraction:.1f}", f"{t0.track_rmse_m:.3f}", "3"]
    row1 = text.splitlines()[text.splitlines().index(header) + 2].split()
    assert row1 == ["2", "-", "-", "0.0", "-", "-"]


def test_malformed_target_messages_are_counted_and_skipped(tmp_path):
    make_log(tmp_path / "good.mcap", targets=True)
    make_log(tmp_path / "bad.mcap", targets=True, bad_targets=True)
    good = measures(read_log(tmp_path / "good.mcap"))
    bad = measures(read_log(tmp_path / "bad.mcap"))
    assert bad.target_messages_skipped == 3
    assert bad.targets == good.targets
    assert "target messages   3 malformed, skipped" in format_measures(bad)
    assert bad.success and bad.goals_reached == 4  # the rest of the measures stand


# ------------------------------------------------------------------------------ the figure


def test_scene_at_an_earlier_time_holds_less(mission):
    run_log, facts = mission
    early, late = scene_at(run_log, START_S + 10.0), scene_at(run_log)
    assert isinstance(early, Scene)
    assert late.t_s == pytest.approx(run_log.end_s)
    for v in ("uav", "ugv"):
        assert 0 < len(early.scan_points[v]) < len(late.scan_points[v])
        assert len(late.scan_points[v]) == facts["scans"] // 2
        assert len(early.tracks[v]) < len(late.tracks[v]) == facts["poses"]
    assert early.poses["ugv"][:2] == pytest.approx((0.5, 3.0))  # 2.5 m up the first leg
    # the plan was published with pose 50, at t = START_S + 5 s
    assert early.plan_path is not None and early.plan_stamp_s == pytest.approx(START_S + 5.0)
    assert scene_at(run_log, START_S + 1.0).plan_path is None


def test_plot_writes_a_png_and_draws_fewer_points_earlier(mission, tmp_path):
    run_log, _ = mission
    scenes: list[Scene] = []
    end_png = plot_at(run_log, tmp_path / "fig" / "end.png", scene_out=scenes)
    early_png = plot_at(run_log, tmp_path / "fig" / "early.png", at_s=START_S + 10.0,
                        scene_out=scenes)
    for png in (end_png, early_png):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    end, early = scenes
    assert sum(map(len, early.scan_points.values())) < sum(map(len, end.scan_points.values()))
    # once the mission has ended nothing is left to fly: no plan drawn (nor in the legend)
    assert early.plan_path is not None and len(early.plan_path) == len(ROUTE)
    assert end.plan_path is None and end.planner == "adp"


def test_a_log_with_targets_renders_their_paths_and_tracks(tmp_path):
    facts = make_log(tmp_path / "targets.mcap", targets=True, bad_targets=True)
    run_log = read_log(tmp_path / "targets.mcap")
    scenes: list[Scene] = []
    png = plot_at(run_log, tmp_path / "targets.png", scene_out=scenes)
    assert png.stat().st_size > 0 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    scene, = scenes
    path0, path1 = scene.target_paths
    assert len(path0) == len(path1) == facts["poses"]   # a truth message per pose
    assert np.allclose(path0, TARGET_0)
    assert path1[-1, 1] > path1[0, 1]                    # target 1 crept north
    assert set(scene.track_positions) == {3}
    assert scene.last_tracks is not None and scene.last_tracks.ids.tolist() == [3]
    early = scene_at(run_log, START_S + 1.0)            # before the track was born
    assert early.track_positions == {} and len(early.target_paths[0]) == 11


def _small_log(path: Path, goal_events: list[dict], end_data: dict, tracks: list[dict]) -> None:
    """A short log: the start at START_S, ten rover poses up x = 0.5, the goal events given,
    one track frame and the end event with ``end_data``."""
    with LogWriter(path, {"scenario": "paper", "planner": "adp"},
                   resolve_scenario("paper").read_text()) as w:
        _write(w, "coopnav/gcs/events", START_S, _event(START_S, "start", "mission started"))
        for k in range(10):
            t = START_S + 0.1 * k
            _write(w, "coopnav/truth/ugv/pose", t, pose_to_json("ugv", t, (0.5, 0.5 + 0.1 * k,
                                                                          0.0, 1.57), 0))
        for e in goal_events:
            _write(w, "coopnav/gcs/events", e["stamp_s"], e)
        t = START_S + 1.0
        _write(w, "coopnav/truth/targets", t, {"stamp_s": t, "targets": [
            {"index": i, "x_m": 5.0 + i, "y_m": 5.0, "vx_mps": 0.0, "vy_mps": 0.0,
             "radius_m": 0.1} for i in range(2)]})
        _write(w, "coopnav/map/targets", t, {"stamp_s": t, "scans_applied": 1,
                                              "detections_applied": 1, "malformed": 0,
                                              "tracks": tracks})
        _write(w, "coopnav/gcs/events", t + 0.1,
               _event(t + 0.1, "end", "stalled", status="failed", goals_reached=0, goals=4,
                      completion_time_s=None, **end_data))


def _track(track_id: int, xy: tuple[float, float], var_m2: float) -> dict:
    return {"id": track_id, "x_m": xy[0], "y_m": xy[1], "vx_mps": 0.0, "vy_mps": 0.0,
            "cov": (np.eye(4) * var_m2).tolist(), "hits": 5, "first_seen_s": 1.0,
            "last_seen_s": 2.0, "sources": ["uav"]}


def test_the_figure_marks_a_stall_numbers_targets_and_leaves_out_a_lost_tracks_ellipse(
        tmp_path):
    # track 3 knows its target to 0.1 m; track 4 has coasted to a 2 m standard deviation
    _small_log(tmp_path / "run.mcap", [], {"stalled_at_m": [0.5, 1.4]},
               [_track(3, (5.0, 5.0), 0.01), _track(4, (6.0, 5.0), 4.0)])
    run_log = read_log(tmp_path / "run.mcap")
    scenes: list[Scene] = []
    plot_at(run_log, tmp_path / "fig.png", scene_out=scenes)
    scene, = scenes
    assert set(scene.last_tracks.ids.tolist()) == {3, 4}
    assert set(scene.ellipses) == {3}                   # the lost track's is not drawn
    assert scene.target_numbers == (1, 2)               # as replay's table numbers them
    assert scene.stalled_at_m == pytest.approx((0.5, 1.4))
    m = measures(run_log)
    assert m.stalled_at_m == pytest.approx((0.5, 1.4))
    assert re.search(r"^stalled at +\(0.50, 1.40\)$", format_measures(m), re.M)
    assert [t.index + 1 for t in m.targets] == [1, 2]


def test_goal_times_are_shown_from_t_0_as_the_ground_station_counted_them(tmp_path):
    # the rover crosses into goal 1's tolerance (a stand-in goal at its own track) ... the
    # station's goal events say when it counted each, t from the clock's start
    events = [_event(START_S + 0.5, "goal", "goal 1 reached at t = 1.3 s, at (0.50, 0.80)",
                     goal=1, reached_t_s=START_S + 0.25, mission_time_s=0.25),
              _event(START_S + 0.7, "goal", "goal 2 reached at t = 1.6 s, at (0.50, 1.10)",
                     goal=2, mission_time_s=0.52)]    # an older station's: mission time only
    _small_log(tmp_path / "run.mcap", events, {}, [])
    m = measures(read_log(tmp_path / "run.mcap"))
    assert m.gcs_goal_times_s == pytest.approx((START_S + 0.25, START_S + 0.52))
    text = format_measures(m)
    # each rounded up to the round (0.1 s): the first time the state shows the goal reached
    assert "goal times (t)    1.3, 1.6 s" in text
    assert "mission span      t = 1.0 s to 2.1 s" in text


# ------------------------------------------------------------------------------ CSV


def test_csv_has_one_table_per_topic(mission, tmp_path):
    run_log, facts = mission
    files = write_csv(run_log, tmp_path / "csv")
    names = {p.name for p in files}
    assert names == {csv_name(t) for t in run_log.topics()}
    assert "coopnav__ugv__obstacles.csv" in names
    for topic, count in run_log.topics().items():
        with (tmp_path / "csv" / csv_name(topic)).open(newline="") as f:
            rows = list(csv.DictReader(f))
        assert len(rows) == count
        times = [float(r["log_time_s"]) for r in rows]
        assert times == sorted(times)
    with (tmp_path / "csv" / "coopnav__uav__obstacles.csv").open(newline="") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
    assert reader.fieldnames[0] == "log_time_s"
    assert {"pose.x_m", "pose.yaw_rad", "points", "seq"} <= set(reader.fieldnames)
    assert float(rows[0]["pose.x_m"]) == pytest.approx(0.5)
    assert json.loads(rows[0]["points"]) == [[1.5, 0.5]]
    with (tmp_path / "csv" / "coopnav__gcs__events.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    # the union of keys: the end event's data fields, empty on the start event's row
    assert rows[0]["kind"] == "start" and rows[0]["data.status"] == ""
    assert rows[1]["data.status"] == "succeeded" and rows[1]["data.goals_reached"] == "4"


# ------------------------------------------------------------------------------ playback


class FakeBus:
    def __init__(self, clock: "FakeClock") -> None:
        self.clock = clock
        self.published: list[tuple[float, str, dict]] = []

    def publish(self, key: str, payload: dict) -> None:
        self.published.append((self.clock.now, key, payload))


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0
        self.slept = 0.0

    def __call__(self) -> float:
        return self.now

    def sleep(self, dt: float) -> None:
        assert dt > 0
        self.now += dt
        self.slept += dt


def test_publish_log_plays_in_order_and_scaled_time(mission):
    run_log, _ = mission
    clock = FakeClock()
    bus = FakeBus(clock)
    n = publish_log(run_log, bus, speedup=10.0, clock=clock, sleep=clock.sleep)
    played = [m for m in run_log.messages if m.topic.startswith("coopnav/")]
    assert n == len(played) == len(bus.published)
    assert [k for _, k, _ in bus.published] == [m.topic for m in played]
    assert bus.published[-1][2] == played[-1].data
    span = played[-1].log_time_s - played[0].log_time_s
    assert clock.slept == pytest.approx(span / 10.0)
    for (wall, _, _), m in zip(bus.published, played):
        assert wall - 100.0 == pytest.approx((m.log_time_s - played[0].log_time_s) / 10.0)


def test_publish_log_rejects_a_bad_speedup(mission):
    with pytest.raises(ValueError):
        publish_log(mission[0], FakeBus(FakeClock()), speedup=0.0)


# ------------------------------------------------------------------------------ entry point


def test_run_replay_reports_and_writes_what_was_asked(mission, tmp_path):
    run_log, _ = mission
    lines: list[str] = []
    code = run_replay(ReplayOptions(log=run_log.path, plot=tmp_path / "f.png", at_s=12.0,
                                    csv_dir=tmp_path / "tables"), out=lines.append)
    assert code == 0
    text = "\n".join(lines)
    assert "4 of 4" in text and str(tmp_path / "f.png") in text and "tables" in text
    assert (tmp_path / "f.png").is_file()
    assert (tmp_path / "tables" / "coopnav__gcs__plan.csv").is_file()


@pytest.mark.parametrize("at_s", [-5.0, 1e4])
def test_run_replay_refuses_a_time_outside_the_log_naming_its_span(mission, tmp_path, at_s):
    from gcs.log.mcaplog import LogError

    run_log, _ = mission
    with pytest.raises(LogError, match=rf"--at {at_s:g}: expected a simulated time within "
                                       rf"the log, 0 to {run_log.end_s:.1f} s"):
        run_replay(ReplayOptions(log=run_log.path, plot=tmp_path / "f.png", at_s=at_s))
    assert not (tmp_path / "f.png").exists()


def test_run_replay_propagates_a_log_error(tmp_path):
    from gcs.log.mcaplog import LogError

    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not a log")
    with pytest.raises(LogError):
        run_replay(ReplayOptions(log=bad), out=lambda s: None)


def test_run_replay_publishes_on_the_configured_bus(mission, monkeypatch):
    import fusion.bus.config
    import fusion.bus.session

    run_log, _ = mission
    opened: list = []

    class RecordingBus(FakeBus):
        def __init__(self, config) -> None:
            super().__init__(FakeClock())
            self.config = config
            opened.append(self)

        def __enter__(self):
            return self

        def __exit__(self, *exc) -> None:
            self.closed = True

    def waited(bus, key: str, timeout_wall_s: float) -> bool:
        bus.awaited = key
        return True

    monkeypatch.setattr(fusion.bus.session, "Bus", RecordingBus)
    monkeypatch.setattr(fusion.bus.session, "wait_for_subscriber", waited)
    config = fusion.bus.config.BusConfig(connect=("tcp/127.0.0.1:9",))
    lines: list[str] = []
    assert run_replay(ReplayOptions(log=run_log.path, publish=True, speedup=1e6, bus=config),
                      out=lines.append) == 0
    (bus,) = opened
    assert bus.config is config and bus.closed
    assert bus.awaited == run_log.messages[0].topic  # a listener first, then the playback
    n = sum(1 for m in run_log.messages if m.topic.startswith("coopnav/"))
    assert len(bus.published) == n
    assert f"published {n} messages" in lines[-1]


def test_publish_log_over_zenoh(tmp_path):
    """Playback on a real zenoh session, received by another on a free loopback port."""
    import socket
    import threading
    import time

    from fusion.bus.session import Bus, wait_for_subscriber
    from fusion.bus.config import BusConfig
    from sitl.run.launcher import free_port

    path = tmp_path / "short.mcap"
    with LogWriter(path, {"scenario": "paper", "planner": "adp"},
                   resolve_scenario("paper").read_text()) as w:
        for k in range(20):
            _write(w, "coopnav/truth/ugv/pose", k * 0.1,
                   pose_to_json("ugv", k * 0.1, (0.5, 0.5 + 0.01 * k, 0.0, 0.0), 0))
        _write(w, "coopnav/gcs/events", 2.0, _event(2.0, "start", "mission started"))
        w.write("/foxglove/log", 2.0, b'{"message":"not replayed"}', {"title": "foxglove.Log"})
    run_log = read_log(path)
    endpoint = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    got: list[tuple[str, dict]] = []
    cond = threading.Condition()

    def on_message(key, obj):
        with cond:
            got.append((key, obj))
            cond.notify_all()

    with Bus(BusConfig(listen=(endpoint,))) as sub, \
            Bus(BusConfig(connect=(endpoint,), listen=("tcp/127.0.0.1:0",))) as pub:
        sub.subscribe("coopnav/**", on_message)
        assert wait_for_subscriber(pub, "coopnav/gcs/events", 60.0), "the sessions did not connect"
        t0 = time.monotonic()
        n = publish_log(run_log, pub, speedup=10.0)
        # paced: 1.9 simulated seconds at speedup 10 take at least 0.19 s (a busy machine, more)
        assert time.monotonic() - t0 >= 0.19
        with cond:
            assert cond.wait_for(lambda: len(got) >= n, 60.0), f"got {len(got)} of {n}"
    assert n == 21
    assert [k for k, _ in got] == [m.topic for m in run_log.messages if m.topic != "/foxglove/log"]
    assert got[-1][1]["kind"] == "start"


def test_a_log_without_its_scenario_still_gives_its_tables(tmp_path):
    from gcs.log.mcaplog import ANY_JSON_SCHEMA, LogError

    path = tmp_path / "bare.mcap"
    with LogWriter(path, {}) as w:
        w.write("coopnav/ugv/targets", 1.0, encode_payload({"a": 1}), ANY_JSON_SCHEMA)
    lines: list[str] = []
    assert run_replay(ReplayOptions(log=path, csv_dir=tmp_path / "csv"), out=lines.append) == 0
    assert lines[0].startswith("no measures: ") and "no scenario.toml" in lines[0]
    assert (tmp_path / "csv" / "coopnav__ugv__targets.csv").is_file()
    with pytest.raises(LogError, match="no scenario.toml"):
        run_replay(ReplayOptions(log=path, plot=tmp_path / "f.png"), out=lines.append)


def test_an_unwritable_figure_is_one_line(tmp_path):
    import subprocess
    import sys

    path = tmp_path / "run.mcap"
    make_log(path)
    done = subprocess.run([sys.executable, "-m", "sitl", "replay", str(path), "--plot",
                           "/proc/no/such/dir/f.png"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert done.stderr.strip().startswith("coopnav: error: /proc/no")


def test_several_logs_are_read_in_turn_each_figure_named_after_its_run(tmp_path, capsys):
    from sitl.cli import main

    logs = []
    for name in ("paper-adp-1", "paper-adp-2"):
        (tmp_path / name).mkdir()
        make_log(tmp_path / name / "run.mcap")
        logs.append(str(tmp_path / name / "run.mcap"))
    assert main(["replay", *logs, "--plot", str(tmp_path / "g.png"), "--at", "5"]) == 0
    out = capsys.readouterr().out
    assert out.count("== ") == 2 and out.count("goals reached     4 of 4") == 2
    for name in ("paper-adp-1", "paper-adp-2"):
        assert (tmp_path / f"g-{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["replay", *logs, "--publish", "--zenoh-connect", "tcp/127.0.0.1:9"]) == 2
    assert "--publish: one log at a time (2 given)" in capsys.readouterr().err
