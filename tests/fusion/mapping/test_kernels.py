"""The compiled kernels of the map's feature extraction, on cases with known answers."""

import numpy as np

from fusion.mapping.kernels import absorb_seeds, assign_cells, ridge_shift


def _squares(z: np.ndarray, square_m: float):
    keys = np.floor(z / square_m).astype(np.int64)
    origin = keys.min(axis=0)
    grid = np.full(tuple(keys.max(axis=0) - origin + 1), -1, dtype=np.int64)
    grid[tuple((keys - origin).T)] = np.arange(len(z))
    return grid, origin


def test_ridge_shift_moves_seeds_across_a_band_onto_its_line():
    rng = np.random.default_rng(3)
    sigma = 0.1
    x = rng.uniform(0.0, 2.0, 4000)
    y = 1.0 + rng.normal(0.0, sigma, len(x))
    # one point per square, as the map's squares are (their information-weighted means)
    keys = np.floor(np.column_stack([x, y]) / 0.1).astype(np.int64)
    _, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    n = np.bincount(inverse).astype(float)
    z = np.column_stack([np.bincount(inverse, weights=x), np.bincount(inverse, weights=y)]) / n[:, None]
    info = n / sigma ** 2
    var = np.full(len(z), sigma ** 2)
    grid, origin = _squares(z, 0.1)
    seeds = z[(z[:, 0] > 0.5) & (z[:, 0] < 1.5)].copy()
    moved, normals, density = ridge_shift(seeds, z, info, var, grid, origin, 0.1, 2 * sigma,
                                          1.0, 2.0, 1e-5, 50)
    assert np.all(np.abs(moved[:, 1] - 1.0) < 0.03)          # onto the line y = 1
    along = np.abs(moved[:, 0] - seeds[:, 0])  # and hardly along it
    assert np.median(along) < 0.02 and along.max() < 1.5 * 0.1  # within about a spacing
    assert np.all(np.abs(np.abs(normals[:, 1]) - 1.0) < 0.05)  # the normal is across (y)
    assert np.all(density > 0)


def test_assign_cells_gates_and_prefers_the_centre_along_the_boundary():
    centres = np.array([[0.0, 0.0], [0.1, 0.0], [5.0, 5.0]])
    normals = np.array([[0.0, 1.0], [0.0, 1.0], [0.0, 1.0]])   # a boundary along x
    z = np.array([[0.09, 0.03],     # nearest along: centre 1
                  [0.01, -0.04],    # centre 0
                  [2.0, 2.0]])      # outside every gate
    var = np.full(3, 0.05 ** 2)
    chosen = assign_cells(z, var, centres, normals, 9.21, 0.05, 0.1, 8)
    assert chosen.tolist() == [1, 0, -1]


def test_assign_cells_takes_only_the_nearest_candidates():
    centres = np.array([[0.0, 0.0], [0.2, 0.0]])
    normals = np.array([[1.0, 0.0], [1.0, 0.0]])
    z = np.array([[0.05, 0.19]])  # along the boundary (y) centre 1 is no better, but it is
    var = np.full(1, 0.2 ** 2)    # not among the one nearest candidate
    assert assign_cells(z, var, centres, normals, 9.21, 0.05, 0.1, 1).tolist() == [0]


def test_absorb_seeds_takes_the_seeds_near_along_the_boundary_in_order():
    seeds = np.array([[0.0, 0.0], [0.03, 0.0], [0.2, 0.0], [0.0, 0.2], [0.0, 0.5]])
    normals = np.tile([0.0, 1.0], (5, 1))   # a boundary along x
    # 0 takes 1 (0.03 along) and 3 (across, in reach); 2 is a spacing along; 4 is out of reach
    kept = absorb_seeds(seeds, normals, np.arange(5), 0.3, 0.05)
    assert kept.tolist() == [0, 2, 4]
    # in another order the first of each cluster is the one kept
    assert absorb_seeds(seeds, normals, np.array([1, 0, 2, 3, 4]), 0.3, 0.05).tolist() == [1, 2, 4]
