"""How the fused obstacle map treats the scans: a light module of its own, so that the ground
station can name a policy without loading the fusion's filters."""

from __future__ import annotations

import enum


class Policy(enum.Enum):
    """``kalman``: every scan fused with filterpy Kalman filters; ``last``: the paper's
    "last measurement only" map."""

    KALMAN = "kalman"
    LAST = "last"
