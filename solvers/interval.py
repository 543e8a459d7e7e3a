"""A small vectorized interval type with outward rounding, for the Krawczyk certificate.

Every operation computes in floating point and widens the result by one ulp outward
(``np.nextafter``), which encloses the exactly rounded result of each IEEE operation; the
elementary functions used by the cable model (sqrt, asinh) are monotonic and correctly
rounded to within 1 ulp in numpy, so their enclosures are widened by two ulps.
Only what :mod:`solvers.cable` and :mod:`solvers.systems` need is implemented.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Interval", "Ball", "concatenate"]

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



# -- midpoint-radius ("ball") arithmetic ---------------------------------------------------
#: unit roundoff of binary64, round to nearest
U = 2.0 ** -53
#: every propagated radius is multiplied by PHI = 1 + 64 u and (after products) gets ETA added
PHI = 1.0 + 2.0 ** -47
ETA = 2.0 ** -1071  # 8 x the smallest subnormal
#: assumed worst error of numpy's float64 arcsinh, in ulps (numpy's tests assert 1)
ASINH_ULPS = 16


class Ball:
    """Arrays of balls ``<m, r> = [m - r, m + r]``, with rigorous rounding-error bounds.

    The midpoint ``m`` is the ordinary floating-point result (round to nearest), so it costs
    one operation; the radius bounds the spread of the exact operation over the input balls
    plus the rounding error of ``m``. Radii are computed in round to nearest too: each radius
    expression is a sum of products of nonnegative floats with k <= 40 roundings, so its exact
    value is at most ``fl(fl(expr) * PHI) + ETA`` (PHI = 1 + 64 u covers the factor
    (1 - u)^-(k+1); ETA = 8 x 2^-1074 the absolute errors of the few products whose exact
    value is subnormal, each <= 2^-1075). Sums need no ETA: the error of a floating-point sum
    is itself a float <= u|c|, hence <= fl(u|c|). Overflow gives an infinite radius and any
    NaN propagates; both mean "no information" and fail every certificate test.

    ``r`` may carry extra *leading* axes that ``m`` lacks (``r.shape == lead + m.shape``):
    several radii around the same midpoints evaluated in one pass, e.g. a point (radius 0)
    and a box around it, whose floating-point midpoints are the same numbers.
    Only what :mod:`solvers.cable` needs is implemented: ``+ - * /`` with balls and floats,
    ``sqrt``, ``arcsinh`` (both monotonic, bounded through their derivative), ``mid`` and
    ``where``.
    """

    __array_priority__ = 1000
    __slots__ = ("m", "r")

    def __init__(self, m, r=0.0):
        self.m = np.asarray(m, dtype=float)
        r = np.asarray(r, dtype=float)
        if r.shape[r.ndim - self.m.ndim:] != self.m.shape or r.ndim < self.m.ndim:
            r = np.broadcast_to(r, np.broadcast_shapes(r.shape, self.m.shape))
        self.r = r

    @classmethod
    def hull(cls, iv: "Interval") -> "Ball":
        """The smallest ball (up to rounding) enclosing an :class:`Interval`."""
        m = 0.5 * (iv.lo + iv.hi)
        return cls(m, np.nextafter(np.maximum(iv.hi - m, m - iv.lo), _INF))

    def mid(self) -> np.ndarray:
        return self.m

    @property
    def shape(self):
        return self.m.shape

    def __getitem__(self, idx) -> "Ball":
        """Basic/advanced indexing of the midpoints (radii without extra leading axes)."""
        return Ball(self.m[idx], np.broadcast_to(self.r, self.m.shape)[idx])

    def sum(self, axis: int) -> "Ball":
        """Sum along ``axis``: |fl(sum m) - sum m| <= gamma_{n-1} sum |m| in any order."""
        n = self.m.shape[axis]
        c = np.sum(self.m, axis=axis)
        t = np.sum(np.abs(self.m), axis=axis)
        t *= n * U
        r = np.sum(np.broadcast_to(self.r, self.m.shape), axis=axis)
        r += t
        r *= PHI
        r += ETA
        return Ball(c, r)

    def where(self, cond, other) -> "Ball":
        o = _as_ball(other)
        return Ball(np.where(cond, self.m, o.m), np.where(cond, self.r, o.r))

    def lo(self) -> np.ndarray:
        """Lower bounds of the balls, rounded outward."""
        return np.nextafter(self.m - self.r, -_INF)

    def hi(self) -> np.ndarray:
        """Upper bounds of the balls, rounded outward."""
        return np.nextafter(self.m + self.r, _INF)

    def __repr__(self) -> str:
        return f"Ball(m={self.m!r}, r={self.r!r})"

    # -- arithmetic ---------------------------------------------------------------------
    def __neg__(self) -> "Ball":
        return Ball(-self.m, self.r)

    def __add__(self, other) -> "Ball":
        if isinstance(other, Ball):
            c = self.m + other.m
            return Ball(c, _fin_add(self.r + other.r, c))
        c = self.m + other
        return Ball(c, _fin_add(_fresh(self.r, c), c))

    __radd__ = __add__

    def __sub__(self, other) -> "Ball":
        if isinstance(other, Ball):
            c = self.m - other.m
            return Ball(c, _fin_add(self.r + other.r, c))
        c = self.m - other
        return Ball(c, _fin_add(_fresh(self.r, c), c))

    def __rsub__(self, other) -> "Ball":
        c = other - self.m
        return Ball(c, _fin_add(_fresh(self.r, c), c))

    def __mul__(self, other) -> "Ball":
        if other is self:  # |y^2 - m^2| <= r (2|m| + r)
            c = self.m * self.m
            r = np.abs(self.m)
            r *= 2.0
            r = r + self.r
            r *= self.r
        elif isinstance(other, Ball):  # |xy - ab| <= ra (|b| + rb) + |a| rb
            c = self.m * other.m
            t = np.abs(other.m)
            t = t + other.r
            r = self.r * t
            t = np.abs(self.m)
            t = t * other.r
            r += t
        else:
            c = self.m * other
            r = self.r * np.abs(other)
        return Ball(c, _fin_mul(r, c))

    __rmul__ = __mul__

    def __truediv__(self, other) -> "Ball":
        if isinstance(other, Ball):
            return _div(self.m, self.r, other)
        c = self.m / other
        return Ball(c, _fin_mul(self.r / np.abs(other), c))

    def __rtruediv__(self, other) -> "Ball":
        return _div(np.asarray(other, dtype=float), None, self)

    # -- the ufuncs the cable model calls ----------------------------------------------
    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        if method != "__call__" or kwargs:
            return NotImplemented
        if ufunc is np.sqrt:
            return _sqrt(inputs[0])
        if ufunc is np.arcsinh:
            return _asinh(inputs[0])
        if ufunc is np.negative:
            return -inputs[0]
        ops = _BALL_OPS.get(ufunc)
        if ops is None:
            return NotImplemented
        a, b = inputs
        return ops[0](a, b) if isinstance(a, Ball) else ops[1](b, a)


_BALL_OPS = {np.add: (Ball.__add__, Ball.__radd__), np.subtract: (Ball.__sub__, Ball.__rsub__),
             np.multiply: (Ball.__mul__, Ball.__rmul__),
             np.true_divide: (Ball.__truediv__, Ball.__rtruediv__)}


def _as_ball(x) -> Ball:
    return x if isinstance(x, Ball) else Ball(x)


def concatenate(balls, axis: int = 0) -> Ball:
    """Balls (or float arrays, exact) without extra leading radius axes, joined along ``axis``."""
    balls = [_as_ball(b) for b in balls]
    return Ball(np.concatenate([b.m for b in balls], axis=axis),
                np.concatenate([np.broadcast_to(b.r, b.m.shape) for b in balls], axis=axis))


def _fresh(r: np.ndarray, c: np.ndarray) -> np.ndarray:
    """A writable copy of the radii ``r`` broadcast to cover the midpoints ``c``."""
    shape = np.broadcast_shapes(r.shape, c.shape)
    return np.array(np.broadcast_to(r, shape)) if shape != r.shape else r.copy()


def _fin_add(r: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Radius of a sum: the propagated ``r`` (a fresh array) + fl(u|c|), times PHI."""
    t = np.abs(c)
    t *= U
    r += t
    r *= PHI
    return r


def _fin_mul(r: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Radius after products/quotients: (``r`` (fresh) + u|c|) PHI + ETA."""
    t = np.abs(c)
    t *= U
    r += t
    r *= PHI
    r += ETA
    return r


def _div(am, ar, b: Ball) -> Ball:
    """<am, ar> / b (``ar`` None for an exact numerator). For y in b and d = |mb| - rb > 0:

        |x/y - am/mb| <= ar/d + |am/mb| rb/d,   |am/mb| <= |c| (1 + u) + 2^-1075,

    evaluated as ar/d + |c| (rb/d + ETA) so that no underflow error is amplified. Balls
    with rb > |mb|/2 (q = rb/d > 1), a NaN or d <= 0 give an infinite radius."""
    c = am / b.m
    d = np.abs(b.m)
    d = d - b.r
    np.maximum(d, 0.0, out=d)
    q = b.r / d
    r = q + ETA
    r = r * np.abs(c)
    if ar is not None:
        r = r + ar / d
    r = _fin_mul(r, c)
    return Ball(c, np.where(q <= 1.0, r, _INF))


def _sqrt(a: Ball) -> Ball:
    """For m > 0 and y >= 0 in the ball: |sqrt(y) - sqrt(m)| <= r / (sqrt(m) + sqrt(max(m - r, 0)))
    (the denominator's computed value is within (1 + u)^3 of the exact one). IEEE sqrt is
    correctly rounded: |c - sqrt(m)| <= u c. m <= 0 gives a NaN or infinite radius."""
    c = np.sqrt(a.m)
    t = a.m - a.r
    np.maximum(t, 0.0, out=t)
    np.sqrt(t, out=t)
    t += c
    return Ball(c, _fin_mul(a.r / t, c))


def _asinh(a: Ball) -> Ball:
    """asinh' = 1/sqrt(1 + y^2) <= 1/max(1, |y|): |asinh(y) - asinh(m)| <= r / max(1, |m| - r);
    the midpoint errs by at most ASINH_ULPS ulps (<= 2 ASINH_ULPS u|c|, or that many
    subnormal ulps: 4 ETA)."""
    c = np.arcsinh(a.m)
    t = np.abs(a.m)
    t = t - a.r
    np.maximum(t, 1.0, out=t)
    r = a.r / t
    e = np.abs(c)
    e *= 2 * ASINH_ULPS * U
    r += e
    r *= PHI
    r += 4 * ETA
    return Ball(c, r)
