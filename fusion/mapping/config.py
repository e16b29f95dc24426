"""The obstacle map's settings (:class:`MapConfig`) and the tuning constants of its
pipeline (see :mod:`fusion.mapping.obstacle_map`): light, with no filters or compiled kernels, so
that the planner can read the map's cell size and bias allowance."""

from __future__ import annotations

from dataclasses import dataclass



CHI2_2DOF_99 = 9.210340371976184
#: mean-shift kernel width as a fraction of the sensor sigma
KERNEL_SCALE = 1.0
#: squares of the seed grid with less than this fraction of the most measurements of a square
#: within the kernel's reach seed no feature centre
SEED_FRACTION = 0.25
#: the kernel is summed out to this many kernel widths
KERNEL_REACH = 2.0
#: the mean-shift step is this many times the mean-shift vector. Across a lone Gaussian noise
#: band of the kernel's width twice the vector is the whole way to the ridge, but where the bands
#: of two boundaries overlap (thin walls, their ends) the longer step settles elsewhere: with 2
#: one scenario of the planners' benchmark had the rover touch the end of a 0.3 m wall
RIDGE_GAIN = 1.0
#: a seed has converged when its step is below this fraction of the feature spacing
RIDGE_TOL = 1e-3


@dataclass(frozen=True)
class MapConfig:
    cell_m: float = 0.05
    gate_chi2: float = CHI2_2DOF_99
    feature_spacing_m: float = 0.1
    #: a feature is tentative (not in the published map) until it holds ``min_count``
    #: measurements and its standard deviation is down to ``max_sigma_m``
    min_count: int = 3
    max_sigma_m: float = 0.05
    #: b of (K3): the bias allowance per axis, as a fraction of the best sensor's sigma
    bias_fraction: float = 0.4
    #: a cell is cleared once a sensor at least ``clear_ratio`` times finer than all that
    #: measured it saw it free in ``free_looks`` scans (see the module docstring)
    free_looks: int = 3
    clear_ratio: float = 2.0
