"""fusion.mapping.cells: the grid's cell table and its keys."""

from __future__ import annotations

import numpy as np

from fusion.mapping.cells import Cells, grid_order, packed_keys


def testgrid_order_is_lexsort_order():
    rng = np.random.default_rng(5)
    keys = np.unique(rng.integers(-300, 300, (2000, 2)), axis=0)
    keys = keys[rng.permutation(len(keys))]
    assert (grid_order(keys) == np.lexsort((keys[:, 1], keys[:, 0]))).all()
    wide = np.array([[0, 1 << 40], [0, -5], [-(1 << 35), 2]], dtype=np.int64)
    assert (grid_order(wide) == np.lexsort((wide[:, 1], wide[:, 0]))).all()


def test_rows_are_found_by_key_and_new_cells_grow_the_table_with_their_defaults():
    cells = Cells()
    ij = np.array([[1, 2], [-3, 4], [1, 2]], dtype=np.int64)
    rows = cells.rows_for(packed_keys(ij[:2]), ij[:2])
    assert list(rows) == [0, 1] and cells.n == 2
    assert list(cells.rows_for(packed_keys(ij[2:]), ij[2:])) == [0]
    many = np.column_stack([np.arange(100), np.zeros(100)]).astype(np.int64) + 10
    cells.rows_for(packed_keys(many), many)
    assert cells.n == 102 and (cells.keys[:2] == ij[:2]).all()
    assert (cells.looks == 0).all() and np.isinf(cells.look_sigma).all()
    assert len(set(packed_keys(np.array([[0, -1], [-1, 0], [0, 1]])).tolist())) == 3
