"""The sensor's potential field (paper (13)-(14)): attractive terms for the targets' C-targets
and repulsive terms for the C-obstacles.

Attractive term (14), for a target of information value H at weighted distance rho from its
C-target (rho = min over x in CT of |W (x - q)|, W = I on position):

    U_att = eta beta H^alpha {1 - exp[-rho^2 / (2 beta H^alpha)]}

The paper states three properties: (i) U_att increases with rho; (ii) as rho grows, all targets
generate the same potential; (iii) at equal distance the target with the higher information
value has the lower (more attractive) potential and the steeper gradient. (14) as printed tends
to eta beta H^alpha, which differs between targets, so (ii) and (iii) hold for (14) measured
from that limit, which is what this module computes (the offset is a constant per target, so
gradients and the controller are those of (14)):

    U_att = (14) - eta beta H^alpha = -eta beta H^alpha exp[-rho^2 / (2 beta H^alpha)]

Repulsive term, for clearance d from a C-obstacle and influence distance d0 (Khatib):

    U_rep = 1/2 k_rep (1/d - 1/d0)^2   for d < d0,   0 beyond.

(13): U(q) = sum over the attracting targets of U_att + sum over the obstacles of U_rep.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.spatial import cKDTree

from gcs.planner.cspace import CObstacles, CTarget


@dataclass(frozen=True)
class PotentialParams:
    """eta, alpha, beta of (14); k_rep and d0 of the repulsive term; the smallest clearance
    used (the repulsion is capped there rather than infinite)."""

    eta: float = 1.0
    alpha: float = 1.0
    beta: float = 20.0
    k_rep: float = 0.02
    d0_m: float = 0.6
    d_min_m: float = 0.1


def attractive(rho_m: np.ndarray, info_value: float, params: PotentialParams) -> np.ndarray:
    """U_att of (14), measured from its limit as rho grows; shape of ``rho_m``."""
    s = params.beta * info_value ** params.alpha
    # U_att = -eta beta H^alpha exp(-rho^2 / (2 beta H^alpha))
    return -params.eta * s * np.exp(-np.asarray(rho_m, dtype=float) ** 2 / (2.0 * s))


def attractive_slope(rho_m: np.ndarray, info_value: float, params: PotentialParams) -> np.ndarray:
    """dU_att / drho = eta rho exp(-rho^2 / (2 beta H^alpha)); shape of ``rho_m``."""
    s = params.beta * info_value ** params.alpha
    rho = np.asarray(rho_m, dtype=float)
    return params.eta * rho * np.exp(-rho ** 2 / (2.0 * s))


def repulsive(d_m: np.ndarray, params: PotentialParams) -> np.ndarray:
    """U_rep = 1/2 k_rep (1/d - 1/d0)^2 for d < d0, else 0; shape of ``d_m``."""
    d = np.maximum(np.asarray(d_m, dtype=float), params.d_min_m)
    u = 0.5 * params.k_rep * (1.0 / d - 1.0 / params.d0_m) ** 2
    return np.where(d < params.d0_m, u, 0.0)


def repulsive_slope(d_m: np.ndarray, params: PotentialParams) -> np.ndarray:
    """dU_rep / dd = -k_rep (1/d - 1/d0) / d^2 for d < d0, else 0 (negative: it falls away)."""
    d = np.maximum(np.asarray(d_m, dtype=float), params.d_min_m)
    g = -params.k_rep * (1.0 / d - 1.0 / params.d0_m) / d ** 2
    return np.where(d < params.d0_m, g, 0.0)


def field_value(points_m: np.ndarray, targets: Sequence[CTarget], cobstacles: CObstacles | None,
                params: PotentialParams) -> np.ndarray:
    """U of (13) at configurations (N, 2): the targets' U_att plus the repulsion of the
    nearest C-obstacle; shape (N,)."""
    p = np.asarray(points_m, dtype=float).reshape(-1, 2)
    u = np.zeros(len(p))
    for target in targets:
        u += attractive(target.distance_m(p), target.info_value, params)
    if cobstacles is not None:
        u += repulsive(cobstacles.clearance_m(p), params)
    return u


def point_field_gradient(point_m: Sequence[float], target: CTarget, obstacle_points_m: np.ndarray,
                         radius_m: float, params: PotentialParams) -> np.ndarray:
    """grad U at one configuration for one target and obstacle *points* each repelling on its
    own (the paper's simplified potential-field UGV, which sums the repulsion of every measured
    point within d0, and so has the local minima of Fig. 3); shape (2,).

        grad U = dU_att/drho grad rho + sum_i dU_rep/dd_i grad d_i,
        d_i = |q - p_i| - r,  grad d_i = (q - p_i) / |q - p_i|
    """
    q = np.asarray(point_m, dtype=float).reshape(2)
    grad = np.zeros(2)
    rho = float(target.distance_m(q[None])[0])
    if rho > 0.0:
        h = 1e-4  # grad rho by central differences: the C-target may be any region
        e = np.array([[h, 0.0], [-h, 0.0], [0.0, h], [0.0, -h]])
        r4 = target.distance_m(q + e)
        grad_rho = np.array([r4[0] - r4[1], r4[2] - r4[3]]) / (2.0 * h)
        grad += float(attractive_slope(rho, target.info_value, params)) * grad_rho
    pts = np.asarray(obstacle_points_m, dtype=float).reshape(-1, 2)
    if len(pts):
        tree = cKDTree(pts)
        near = tree.query_ball_point(q, params.d0_m + radius_m)
        if near:
            rel = q - pts[near]
            dist = np.maximum(np.hypot(*rel.T), 1e-9)
            slope = repulsive_slope(dist - radius_m, params)
            grad += np.sum(slope[:, None] * rel / dist[:, None], axis=0)
    return grad
