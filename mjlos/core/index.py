"""A spatial index over the cylinders' footprints: which cylinders a step must visit (spec §7.11).

:class:`FootprintGrid` buckets the footprint discs of the controller's table in a uniform grid of
square cells, once per set of obstacles. :meth:`FootprintGrid.within` lists the table columns
whose footprint comes within a distance of a box (the two vehicles' box), in ascending order, so
that a table cut to them keeps the order of the whole one: every sum over its cylinders then
adds the same terms in the same order, less the ones cut. It costs the cells the box covers and
the cylinders in them, not the whole table.
"""

from __future__ import annotations

import numpy as np

from mjlos.core.geometry import CX, CY, R

__all__ = ["FootprintGrid", "box_of"]


def box_of(*points) -> tuple[float, float, float, float]:
    """``(x_lo, x_hi, y_lo, y_hi)``: the horizontal box around ``points`` (each (3,) or (2,))."""
    xs = [float(p[0]) for p in points]
    ys = [float(p[1]) for p in points]
    return min(xs), max(xs), min(ys), max(ys)


class FootprintGrid:
    """The footprints ``(x, y, r)`` of the columns of a cylinder table ``(5, N)``, bucketed by
    a grid of ``cell`` m: each column is listed in every cell its footprint's bounding square
    overlaps (compressed rows: ``start[c]:start[c + 1]`` into ``items``)."""

    def __init__(self, table: np.ndarray, cell: float = 20.0):
        if not cell > 0:
            raise ValueError(f"FootprintGrid.cell: expected > 0, got {cell!r}")
        self.x, self.y, self.r = (np.ascontiguousarray(table[k], dtype=float) for k in (CX, CY, R))
        self.n, self.cell = self.x.shape[0], float(cell)
        if self.n == 0:
            self.x0 = self.y0 = 0.0
            self.nx = self.ny = 1
            self.start, self.items = np.zeros(2, dtype=np.int64), np.zeros(0, dtype=np.int64)
            return
        self.x0, self.y0 = float(np.min(self.x - self.r)), float(np.min(self.y - self.r))
        ix0, ix1 = self._cells(self.x - self.r, self.x0), self._cells(self.x + self.r, self.x0)
        iy0, iy1 = self._cells(self.y - self.r, self.y0), self._cells(self.y + self.r, self.y0)
        self.nx, self.ny = int(ix1.max()) + 1, int(iy1.max()) + 1
        span_x, span_y = ix1 - ix0 + 1, iy1 - iy0 + 1
        count = span_x * span_y
        col = np.repeat(np.arange(self.n), count)
        k = np.arange(col.shape[0]) - np.repeat(np.cumsum(count) - count, count)  # rank in col
        cx = ix0[col] + k % span_x[col]
        cy = iy0[col] + k // span_x[col]
        flat = cy * self.nx + cx
        order = np.argsort(flat, kind="stable")  # by cell, columns ascending within each
        self.items = col[order]
        self.start = np.zeros(self.nx * self.ny + 1, dtype=np.int64)
        np.cumsum(np.bincount(flat, minlength=self.nx * self.ny), out=self.start[1:])

    def _cells(self, v: np.ndarray, origin: float) -> np.ndarray:
        return np.floor((v - origin) / self.cell).astype(np.int64)

    def within(self, box: tuple[float, float, float, float], reach: float) -> np.ndarray:
        """The columns, ascending, whose footprint disc comes within ``reach`` m of ``box``
        ``(x_lo, x_hi, y_lo, y_hi)`` (horizontally: the disc's distance to the box is at most
        ``reach``)."""
        if self.n == 0:
            return np.zeros(0, dtype=np.int64)
        lo_x, hi_x, lo_y, hi_y = box
        c = self.cell
        ix0 = max(int(np.floor((lo_x - reach - self.x0) / c)), 0)
        ix1 = min(int(np.floor((hi_x + reach - self.x0) / c)), self.nx - 1)
        iy0 = max(int(np.floor((lo_y - reach - self.y0) / c)), 0)
        iy1 = min(int(np.floor((hi_y + reach - self.y0) / c)), self.ny - 1)
        if ix0 > ix1 or iy0 > iy1:
            return np.zeros(0, dtype=np.int64)
        rows = np.arange(iy0, iy1 + 1) * self.nx
        first, last = self.start[rows + ix0], self.start[rows + ix1 + 1]
        parts = [self.items[a:b] for a, b in zip(first.tolist(), last.tolist()) if b > a]
        if not parts:
            return np.zeros(0, dtype=np.int64)
        cand = np.unique(np.concatenate(parts))
        dx = np.maximum(np.maximum(lo_x - self.x[cand], self.x[cand] - hi_x), 0.0)
        dy = np.maximum(np.maximum(lo_y - self.y[cand], self.y[cand] - hi_y), 0.0)
        reach_i = self.r[cand] + reach
        return cand[dx * dx + dy * dy <= reach_i * reach_i]
