"""The fused map's grid cells: a growing table of per-cell sums, found by one packed int64 key.

Owned by :class:`~fusion.mapping.obstacle_map.ObstacleMap`, which fills and reads it; here so that the
map's module keeps to its pipeline.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Cells", "grid_order", "packed_keys"]


class Cells:
    """Grid cells with their accumulated information. The arrays (views of the first ``n``
    rows of buffers that grow by doubling as cells appear): ``keys`` (n, 2) the cell (i, j),
    ``info`` sum 1/sigma^2, ``weighted`` (n, 2) sum z/sigma^2, ``count``, ``sources`` a bitmask
    of vehicles, ``last_key`` (n, 3) (-sigma, stamp, seq), ``last_z`` (n, 2), ``last_sigma``,
    ``looks`` the scans that saw the cell free and ``look_sigma`` the finest of their sigmas."""

    _FIELDS = (("keys", (2,), np.int64, 0), ("info", (), float, 0.0),
               ("weighted", (2,), float, 0.0), ("count", (), np.int64, 0),
               ("sources", (), np.int64, 0), ("last_key", (3,), float, -np.inf),
               ("last_z", (2,), float, 0.0), ("last_sigma", (), float, 0.0),
               ("looks", (), np.int64, 0), ("look_sigma", (), float, np.inf))

    def __init__(self) -> None:
        #: row of each cell by its packed key (i << 32) + (j & 0xFFFFFFFF)
        self.index: dict[int, int] = {}
        self.n = 0
        self._buffers = {name: np.full((0, *shape), fill, dtype=dtype)
                         for name, shape, dtype, fill in self._FIELDS}
        self._views()

    def _views(self) -> None:
        for name, buf in self._buffers.items():
            setattr(self, name, buf[:self.n])

    def rows_for(self, packed: np.ndarray, keys: np.ndarray) -> np.ndarray:
        """Row of each cell (``packed`` (K,) its packed key, ``keys`` (K, 2) its (i, j)),
        creating rows for new cells (in the order given)."""
        index = self.index
        found = [index.get(k, -1) for k in packed.tolist()]
        rows = np.array(found, dtype=np.int64)
        new = np.flatnonzero(rows < 0)
        if len(new):
            rows[new] = self.n + np.arange(len(new))
            index.update(zip(packed[new].tolist(), rows[new].tolist()))
            self._grow(keys[new])
        return rows

    def _grow(self, keys: np.ndarray) -> None:
        n_old, n_new = self.n, self.n + len(keys)
        capacity = len(self._buffers["info"])
        if n_new > capacity:
            capacity = max(n_new, 2 * capacity, 64)
            for name, shape, dtype, fill in self._FIELDS:
                buf = np.full((capacity, *shape), fill, dtype=dtype)
                buf[:n_old] = self._buffers[name][:n_old]
                self._buffers[name] = buf
        self._buffers["keys"][n_old:n_new] = keys
        self.n = n_new
        self._views()


def packed_keys(ij: np.ndarray) -> np.ndarray:
    """One int64 per grid index (i, j) of ``ij`` (n, 2), (i << 32) + (j & 0xFFFFFFFF): equal
    exactly where the indices are, so cells and squares are found and grouped by one number."""
    return (ij[:, 0] << 32) + (ij[:, 1] & 0xFFFFFFFF)


def grid_order(keys: np.ndarray) -> np.ndarray:
    """The order of the distinct cells ``keys`` (n, 2) by i, then j: ``np.lexsort((j, i))``,
    computed as the sort of one int64 per cell, (i << 32) + (j + 2^31), where the keys fit."""
    if len(keys) and keys.min() >= -(1 << 31) and keys.max() < (1 << 31):
        return np.argsort((keys[:, 0] << 32) + (keys[:, 1] + (1 << 31)), kind="stable")
    return np.lexsort((keys[:, 1], keys[:, 0]))
