"""Values read from a log's JSON payloads, where a field may be missing or mistyped: each reader
gives None for what it cannot read, never raises."""

from __future__ import annotations

import math
from typing import Any


def optional_float(value: Any) -> float | None:
    try:
        return None if value is None else float(value)
    except (TypeError, ValueError):
        return None


def point_xy(value: Any) -> tuple[float, float] | None:
    """An (x, y) from a payload's two-number list, else None."""
    try:
        x, y = (float(v) for v in value)
    except (TypeError, ValueError):
        return None
    return (x, y) if math.isfinite(x) and math.isfinite(y) else None


__all__ = ["optional_float", "point_xy"]
