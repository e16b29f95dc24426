"""What the ground station puts on the bus: its MAVLink traffic, plans, roadmap and events, as
the payloads of :mod:`fusion.bus.schemas` (MAVLINK_SCHEMA, PLAN_SCHEMA, ROADMAP_SCHEMA,
EVENT_SCHEMA). Local frame ENU metres, simulated seconds."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from vehicles.mavlink import MAVLinkMessage
from fusion.bus.schemas import MAVLINK_PREFIX

from gcs.station.missionrecords import MissionEvent
from gcs.planner.records import Plan
from gcs.planner.roadmap import Roadmap


#: event kinds that are warnings (the others are information)
WARNING_KINDS = frozenset({"unreachable", "vehicle", "link_lost"})


def mavlink_key(sysid: int, name: str) -> str:
    return f"{MAVLINK_PREFIX}/{sysid}/{name}"


def _plain(value: Any) -> Any:
    """A MAVLink field as plain JSON: bytes as text, NaN and infinities as None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, (bytes, bytearray)):
        return bytes(value).decode("latin-1")
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def mavlink_to_json(stamp_s: float, direction: str, vehicle: str, sysid: int,
                    msg: MAVLinkMessage) -> dict[str, Any]:
    fields = {k: _plain(v) for k, v in msg.to_dict().items() if k != "mavpackettype"}
    return {"stamp_s": float(stamp_s), "direction": direction, "vehicle": vehicle,
            "sysid": int(sysid), "src_system": int(msg.get_srcSystem()),
            "src_component": int(msg.get_srcComponent()), "name": msg.get_type(),
            "fields": fields}


def plan_to_json(stamp_s: float, planner: str, next_goal: int, plan: Plan, replan_ms: float,
                 map_version: int) -> dict[str, Any]:
    v = plan.velocity_enu_mps
    return {"stamp_s": float(stamp_s), "planner": planner, "next_goal": int(next_goal),
            "reachable": bool(plan.reachable),
            "path": np.asarray(plan.path_m, dtype=float).reshape(-1, 2).tolist(),
            "goal_vertices": [int(g) for g in plan.goal_vertices],
            "velocity": None if v is None else [float(v[0]), float(v[1])],
            "roadmap_nodes": int(plan.roadmap_nodes), "roadmap_edges": int(plan.roadmap_edges),
            "replan_ms": float(replan_ms), "map_version": int(map_version),
            "pursuit": None if plan.pursuit is None else int(plan.pursuit),
            "ctargets": [{"id": int(c.track_id),
                          "outline": np.round(c.outline_m(), 4).tolist()}
                         for c in plan.ctargets]}


def roadmap_to_json(stamp_s: float, roadmap: Roadmap) -> dict[str, Any]:
    """The roadmap's nodes and its free edges, each node pair once (the roadmap holds every
    edge in both directions, free or not alike: the one from the lower node stands for both)."""
    one_way = roadmap.edge_free & (roadmap.src < roadmap.dst)
    pairs = np.column_stack([roadmap.src[one_way], roadmap.dst[one_way]])
    return {"stamp_s": float(stamp_s), "nodes": np.round(roadmap.pos_m, 4).tolist(),
            "edges": pairs.tolist()}


def event_to_json(event: MissionEvent) -> dict[str, Any]:
    level = "warning" if event.kind in WARNING_KINDS or (
        event.kind == "end" and event.data.get("status") != "succeeded") else "info"
    return {"stamp_s": float(event.t_s), "kind": event.kind, "level": level,
            "text": event.text, "data": {k: _plain(v) for k, v in event.data.items()}}
