"""A target track as the bus carries it: the record the tracker makes and every reader of
``coopnav/map/targets`` decodes, light enough for processes that never track (no filterpy)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Track:
    """A confirmed track at ``t_s``: ``state`` (4,) [x_m, y_m, vx_mps, vy_mps], ``cov`` (4, 4)
    its covariance in that order, ``hits`` the detections that updated it, the stamps of the
    first and the last of them, and the vehicles whose detections they were (sorted)."""

    track_id: int
    t_s: float
    state: np.ndarray
    cov: np.ndarray
    hits: int
    first_seen_s: float
    last_seen_s: float
    sources: tuple[str, ...]

    @property
    def position_m(self) -> np.ndarray:
        """(2,) [x_m, y_m]."""
        return self.state[:2]

    @property
    def position_cov_m2(self) -> np.ndarray:
        """(2, 2) the covariance of the position."""
        return self.cov[:2, :2]

    @property
    def velocity_mps(self) -> np.ndarray:
        """(2,) [vx_mps, vy_mps]."""
        return self.state[2:]
