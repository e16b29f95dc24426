"""The obstacle map's published features and their filterpy Kalman estimates (K1): one feature
(:func:`feature_estimate`) or a batch in one update (:func:`feature_estimates`), and the ragged
table of the cells each feature holds."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from filterpy.kalman import update as kalman_update


@dataclass(frozen=True, eq=False)
class Feature:
    """One obstacle-boundary feature: its estimate, 2x2 covariance (K3), measurement count, the
    vehicles whose measurements it holds, and the bias allowance (b sigma_s)^2 in the
    covariance (the Kalman part is the rest)."""

    feature_id: int
    position_m: np.ndarray
    covariance_m2: np.ndarray
    count: int
    sources: tuple[str, ...]
    bias_var_m2: float = 0.0

    @property
    def kalman_covariance_m2(self) -> np.ndarray:
        """P_K of (K3): the covariance less its bias allowance."""
        return self.covariance_m2 - self.bias_var_m2 * np.eye(2)

    @property
    def sigma_m(self) -> float:
        """Standard deviation per axis: sqrt(trace(P) / 2)."""
        return math.sqrt(float(np.trace(self.covariance_m2)) / 2.0)


def feature_estimate(z0_m: np.ndarray, r0_m2: float, z_m: np.ndarray | None = None,
                     r_m2: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The filterpy Kalman estimate (2,) and covariance (2, 2) of a static 2-D point feature
    (F = H = I, Q = 0): initialised from one (pseudo-)measurement ``z0_m`` with covariance
    ``r0_m2`` I (x = z0, P = r0 I), then updated with ``z_m`` of covariance ``r_m2`` I if given."""
    x = np.asarray(z0_m, dtype=float).reshape(2, 1)
    p = _EYE2 * r0_m2
    if z_m is not None:
        x, p = kalman_update(x, p, np.asarray(z_m, dtype=float).reshape(2, 1), _EYE2 * r_m2,
                             H=_EYE2)
    return x.reshape(2), p


#: features updated together by :func:`feature_estimates` (one filterpy call)
KF_BATCH = 8


def feature_estimates(z0_m: np.ndarray, r0_m2: np.ndarray, z_m: np.ndarray, r_m2: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`feature_estimate` of n features at once, with one filterpy Kalman ``update``:
    ``z0_m`` (n, 2), ``r0_m2`` (n,), ``z_m`` (n, 2), ``r_m2`` (n,); returns the estimates
    (n, 2) and covariances (n, 2, 2).

    The features are independent, so their states stack into one of 2n with block-diagonal
    (here diagonal) P, R and H = I: every entry of the products filterpy forms is a single
    product of the same numbers as for one feature alone (the other terms are exact zeros),
    and the inverse of the diagonal S is its reciprocals, so each feature gets the same
    numbers, bit for bit, as from its own update."""
    n = len(r0_m2)
    m, diag = 2 * n, np.arange(2 * n)
    p = np.zeros((m, m))
    p[diag, diag] = np.repeat(np.asarray(r0_m2, dtype=float), 2)
    r = np.zeros((m, m))
    r[diag, diag] = np.repeat(np.asarray(r_m2, dtype=float), 2)
    x, p = kalman_update(np.asarray(z0_m, dtype=float).reshape(m, 1), p,
                         np.asarray(z_m, dtype=float).reshape(m, 1), r, H=np.eye(m))
    each = np.arange(n)
    return x.reshape(n, 2), p.reshape(n, 2, n, 2)[each, :, each, :]


_EYE2 = np.eye(2)
_EYE2.flags.writeable = False


@dataclass(frozen=True, eq=False)
class Ragged:
    """The member cells of each feature, end to end: ``cells`` (M,) row indices and their
    ``weights`` (M,) (responsibilities), ``sizes`` (G,) how many belong to each feature."""

    cells: np.ndarray
    weights: np.ndarray
    sizes: np.ndarray

    @cached_property
    def starts(self) -> np.ndarray:
        return np.concatenate([[0], np.cumsum(self.sizes)[:-1]]).astype(np.int64)

    def of(self, g: int) -> tuple[np.ndarray, np.ndarray]:
        """The cells of feature ``g`` and their weights."""
        lo = int(self.starts[g])
        return self.cells[lo:lo + self.sizes[g]], self.weights[lo:lo + self.sizes[g]]
