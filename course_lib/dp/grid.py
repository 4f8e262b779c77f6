"""Regular grids over a continuous state space, and multilinear interpolation on them.

A point of a ``d``-dimensional box lies in one grid cell; its value is interpolated from the
``K = 2**d`` corners of that cell with weights that are non-negative and sum to one. The same
weights, read as probabilities, turn a deterministic step ``x -> f(x, u)`` that lands between grid
points into a stochastic transition between grid points (the semi-Lagrangian discretization).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Grid:
    """A regular grid ``low[i] + j * step[i]`` along each dimension ``i``.

    Attributes:
        low: ``(d,)`` first grid value of each dimension.
        high: ``(d,)`` last grid value (non-periodic) or the value that wraps to ``low`` (periodic).
        counts: ``(d,)`` number of grid values per dimension (at least 2).
        periodic: ``(d,)`` booleans; a periodic dimension wraps ``high`` onto ``low`` (an angle
            over ``[-pi, pi)`` has ``high = pi`` and ``counts`` points spaced ``2 pi / counts``).
        names: optional labels of the dimensions (with units), for plots.

    States are flattened in C order: the last dimension varies fastest.
    """

    low: np.ndarray
    high: np.ndarray
    counts: tuple[int, ...]
    periodic: tuple[bool, ...] = ()
    names: tuple[str, ...] = ()
    step: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        low = np.atleast_1d(np.asarray(self.low, dtype=float))
        high = np.atleast_1d(np.asarray(self.high, dtype=float))
        counts = tuple(int(c) for c in np.atleast_1d(self.counts))
        d = len(counts)
        periodic = tuple(bool(p) for p in self.periodic) if self.periodic else (False,) * d
        if low.shape != (d,) or high.shape != (d,) or len(periodic) != d:
            raise ValueError(
                f"Grid: low {low.shape}, high {high.shape}, counts ({d},) and periodic "
                f"({len(periodic)},) must all have one entry per dimension"
            )
        if min(counts) < 2:
            raise ValueError(f"Grid: every dimension needs at least 2 points, got counts {counts}")
        if not np.all(high > low):
            raise ValueError(f"Grid: need high > low in every dimension, got {low} and {high}")
        if self.names and len(self.names) != d:
            raise ValueError(f"Grid: {len(self.names)} names for {d} dimensions")
        intervals = np.array([c if p else c - 1 for c, p in zip(counts, periodic)], dtype=float)
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)
        object.__setattr__(self, "counts", counts)
        object.__setattr__(self, "periodic", periodic)
        object.__setattr__(self, "step", (high - low) / intervals)

    @property
    def ndim(self) -> int:
        return len(self.counts)

    @property
    def size(self) -> int:
        """Number of grid points (states)."""
        return int(np.prod(self.counts))

    def axes(self) -> list[np.ndarray]:
        """The grid values along each dimension: a list of ``(counts[i],)`` arrays."""
        return [self.low[i] + self.step[i] * np.arange(n) for i, n in enumerate(self.counts)]

    def points(self) -> np.ndarray:
        """All grid points, ``(size, d)``, in the flat (C) order of the states."""
        mesh = np.meshgrid(*self.axes(), indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=-1)

    def interpolation(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Multilinear interpolation of points ``x`` (``(..., d)``) on the grid.

        Points outside a non-periodic dimension are clamped to its boundary (infinities too); a
        NaN coordinate, or an infinite one on a periodic dimension, raises ``ValueError``.

        Returns:
            ``(index, weights)``: ``(..., 2**d)`` int32 flat indices of the corners of the cell
            holding each point, and their float64 weights (non-negative, summing to 1).
        """
        x = np.asarray(x, dtype=float)
        if x.shape[-1:] != (self.ndim,):
            raise ValueError(
                f"Grid.interpolation: points must have shape (..., {self.ndim}), got {x.shape}"
            )
        if np.isnan(x).any():
            where = tuple(int(i) for i in np.argwhere(np.isnan(x))[0])
            raise ValueError(f"Grid.interpolation: point coordinate {where} is NaN")
        for i in np.flatnonzero(self.periodic):
            if np.isinf(x[..., i]).any():
                raise ValueError(
                    f"Grid.interpolation: a point is infinite along the periodic dimension {i}"
                )
        batch = x.shape[:-1]
        lower, frac = [], []
        for i, n in enumerate(self.counts):
            pos = (x[..., i] - self.low[i]) / self.step[i]
            if self.periodic[i]:
                base = np.floor(pos)
                frac.append(pos - base)
                lower.append(base.astype(np.int64) % n)
            else:
                pos = np.clip(pos, 0.0, n - 1)
                base = np.minimum(np.floor(pos), n - 2)
                frac.append(pos - base)
                lower.append(base.astype(np.int64))
        strides = np.cumprod((1,) + self.counts[:0:-1])[::-1]
        corners = list(itertools.product((0, 1), repeat=self.ndim))
        index = np.zeros(batch + (len(corners),), dtype=np.int64)
        weights = np.ones(batch + (len(corners),))
        for k, corner in enumerate(corners):
            for i, bit in enumerate(corner):
                j = lower[i] + bit
                if self.periodic[i]:
                    j = j % self.counts[i]
                index[..., k] += j * strides[i]
                weights[..., k] *= frac[i] if bit else 1.0 - frac[i]
        return index.astype(np.int32), weights

    def interpolate(self, values: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Interpolate grid values ``(size,)`` or ``(m, size)`` at points ``x`` (``(..., d)``).

        Returns ``(...)`` or ``(m, ...)`` interpolated values.
        """
        values = np.asarray(values, dtype=float)
        if values.shape[-1] != self.size:
            raise ValueError(
                f"Grid.interpolate: values must have {self.size} entries on the last axis, got {values.shape}"
            )
        index, weights = self.interpolation(x)
        return np.sum(values[..., index] * weights, axis=-1)
