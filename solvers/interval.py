"""A small vectorized interval type with outward rounding, for the Krawczyk certificate.

Every operation computes in floating point and widens the result by one ulp outward
(``np.nextafter``), which encloses the exactly rounded result of each IEEE operation; the
elementary functions used by the cable model (sqrt, asinh) are monotonic and correctly
rounded to within 1 ulp in numpy, so their enclosures are widened by two ulps.
Only what :mod:`solvers.cable` and :mod:`solvers.systems` need is implemented.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Interval"]

_INF = np.inf


def _down(x, ulps: int = 1):
    for _ in range(ulps):
        x = np.nextafter(x, -_INF)
    return x


def _up(x, ulps: int = 1):
    for _ in range(ulps):
        x = np.nextafter(x, _INF)
    return x


class Interval:
    """Arrays of closed intervals ``[lo, hi]`` (same shape), broadcasting like numpy."""

    __array_priority__ = 1000  # numpy arrays on the left defer to our reflected operators

    def __init__(self, lo, hi=None):
        self.lo = np.asarray(lo, dtype=float)
        self.hi = self.lo if hi is None else np.asarray(hi, dtype=float)

    # -- construction and access -------------------------------------------------------
    @classmethod
    def zeros(cls, shape) -> "Interval":
        return cls(np.zeros(shape), np.zeros(shape))

    @classmethod
    def around(cls, x, radius) -> "Interval":
        """The box ``[x - radius, x + radius]`` (rounded outward)."""
        return cls(_down(x - radius), _up(x + radius))

    @property
    def shape(self):
        return np.broadcast_shapes(self.lo.shape, self.hi.shape)

    def __getitem__(self, idx) -> "Interval":
        lo, hi = np.broadcast_arrays(self.lo, self.hi)
        return Interval(lo[idx], hi[idx])

    def __setitem__(self, idx, value) -> None:
        if self.lo is self.hi:
            self.hi = self.hi.copy()
        value = _as_interval(value)
        self.lo[idx] = value.lo
        self.hi[idx] = value.hi

    def mid(self) -> np.ndarray:
        return 0.5 * (self.lo + self.hi)

    def where(self, cond, other) -> "Interval":
        other = _as_interval(other)
        return Interval(np.where(cond, self.lo, other.lo), np.where(cond, self.hi, other.hi))

    def contains_zero(self) -> np.ndarray:
        return (self.lo <= 0) & (self.hi >= 0)

    # -- arithmetic ---------------------------------------------------------------------
    def __neg__(self) -> "Interval":
        return Interval(-self.hi, -self.lo)

    def __add__(self, other) -> "Interval":
        o = _as_interval(other)
        return Interval(_down(self.lo + o.lo), _up(self.hi + o.hi))

    __radd__ = __add__

    def __sub__(self, other) -> "Interval":
        o = _as_interval(other)
        return Interval(_down(self.lo - o.hi), _up(self.hi - o.lo))

    def __rsub__(self, other) -> "Interval":
        return _as_interval(other) - self

    def __mul__(self, other) -> "Interval":
        o = _as_interval(other)
        p = (self.lo * o.lo, self.lo * o.hi, self.hi * o.lo, self.hi * o.hi)
        return Interval(_down(np.minimum.reduce(p)), _up(np.maximum.reduce(p)))

    __rmul__ = __mul__

    def __truediv__(self, other) -> "Interval":
        o = _as_interval(other)
        bad = o.contains_zero()
        inv = Interval(_down(1.0 / o.hi), _up(1.0 / o.lo))
        out = self * inv
        return Interval(np.where(bad, -_INF, out.lo), np.where(bad, _INF, out.hi))

    def __rtruediv__(self, other) -> "Interval":
        return _as_interval(other) / self

    # -- the ufuncs the cable model calls ----------------------------------------------
    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        if method != "__call__" or kwargs:
            return NotImplemented
        x = inputs[0]
        if ufunc is np.sqrt:
            return Interval(_down(np.sqrt(np.maximum(x.lo, 0.0)), 2), _up(np.sqrt(x.hi), 2))
        if ufunc is np.arcsinh:
            return Interval(_down(np.arcsinh(x.lo), 2), _up(np.arcsinh(x.hi), 2))
        if ufunc in (np.add, np.subtract, np.multiply, np.true_divide):
            a, b = (_as_interval(v) for v in inputs)
            return {np.add: a.__add__, np.subtract: a.__sub__, np.multiply: a.__mul__,
                    np.true_divide: a.__truediv__}[ufunc](b)
        return NotImplemented

    def __repr__(self) -> str:
        return f"Interval(lo={self.lo!r}, hi={self.hi!r})"


def _as_interval(x) -> Interval:
    return x if isinstance(x, Interval) else Interval(x)
