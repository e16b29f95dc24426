"""The planners by name, and the fused map each plans on: what a shell needs to choose one,
without loading the planners themselves (their imports, numba's kernels among them, take a
second)."""

from __future__ import annotations

import enum

__all__ = ["PlannerKind", "map_policy_name"]


class PlannerKind(enum.Enum):
    ADP = "adp"
    POTENTIAL = "potential"
    ORACLE = "oracle"


#: the fusion policy (``coopnav fusion --policy``) of each planner's map; None: no map, the
#: planner knows the truth (checked against the planners' own by tests/gcs/planner)
_MAP_POLICY = {PlannerKind.ADP: "kalman", PlannerKind.POTENTIAL: "last", PlannerKind.ORACLE: None}


def map_policy_name(kind: PlannerKind | str) -> str | None:
    """The name of the fused map's policy a planner of ``kind`` plans on (None: none)."""
    return _MAP_POLICY[PlannerKind(kind)]
