"""Rows of float64 in preallocated chunks: the storage of the per-tick logs.

A log of a control loop gets one row per control period, tens of thousands per second
of simulated time. `RowStore` keeps them as `width` float64 each in chunks of `chunk`
rows allocated as they fill (a row is a view to fill in place, or an address for a
compiled kernel to write), optionally only the latest `max_rows` (a chunk older than
those is reused: memory stays bounded for long or live runs). `table` joins them once
per change. `wbc.sim.sim_log.SimLog` (the plant's rows) and the walking controller's
`ControllerLog` store their rows here: 8 bytes a number, where a list of tuples of
Python floats takes ~36.
"""

from __future__ import annotations

import numpy as np

__all__ = ["RowStore"]


class RowStore:
    """Rows of `width` float64 in chunks of `chunk` rows (module docstring).

    Args:
        width: numbers per row.
        chunk: rows per preallocated chunk.
        max_rows: keep only the latest `max_rows` rows (None: all).
    """

    def __init__(self, width: int, chunk: int = 8192, max_rows: int | None = None) -> None:
        self.width, self._chunk, self._max_rows = width, chunk, max_rows
        self._full: list[np.ndarray] = []
        self._buf = np.empty((chunk, width))
        self._addr = _address(self._buf)
        self._n = 0
        self._cache: np.ndarray | None = None

    @classmethod
    def of(cls, table: np.ndarray) -> RowStore:
        """A store holding a copy of `table`'s rows (n, width)."""
        store = cls(table.shape[1], chunk=max(1, len(table)))
        store._buf, store._n = np.array(table, dtype=float), len(table)
        store._addr = _address(store._buf)
        return store

    @property
    def capacity(self) -> int:
        """Rows of memory held (kept, dropped-but-allocated and free), >= len(self)."""
        return (len(self._full) + 1) * self._chunk

    def _new_chunk(self) -> None:
        """The current chunk is full: keep it, continue in a new (or recycled) one."""
        self._full.append(self._buf)
        m = self._max_rows
        if m is not None and (len(self._full) - 1) * self._chunk >= m:
            self._buf = self._full.pop(0)  # only rows older than the last m: reuse it
        else:
            self._buf = np.empty((self._chunk, self.width))
        self._addr = _address(self._buf)
        self._n = 0

    def row(self) -> np.ndarray:
        """A view of the next row, to fill in place."""
        if self._n == self._chunk:
            self._new_chunk()
        row = self._buf[self._n]
        self._n += 1
        self._cache = None
        return row

    def row_address(self) -> int:
        """The address of the next row (`width` float64), reserved as by `row`, for a
        compiled kernel to fill in place before the store is read."""
        n = self._n
        if n == self._chunk:
            self._new_chunk()
            n = 0
        self._n = n + 1
        self._cache = None
        return self._addr + 8 * self.width * n

    def __len__(self) -> int:
        n = len(self._full) * self._chunk + self._n
        return n if self._max_rows is None else min(n, self._max_rows)

    def table(self) -> np.ndarray:
        """All (kept) rows as one (n, width) array (the same object until a new row)."""
        if self._cache is None:
            table = np.concatenate([*self._full, self._buf[: self._n]])
            if self._max_rows is not None and len(table) > self._max_rows:
                table = table[-self._max_rows :]
            self._cache = table
        return self._cache


def _address(buf: np.ndarray) -> int:
    """Data address of a C-contiguous row buffer."""
    return int(buf.__array_interface__["data"][0])
