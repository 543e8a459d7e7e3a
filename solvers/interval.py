"""A small vectorized interval type with outward rounding, for the Krawczyk certificate.

Every operation computes in floating point and widens the result by one ulp outward
(``np.nextafter``), which encloses the exactly rounded result of each IEEE operation; the
elementary functions used by the cable model are monotonic: sqrt is correctly rounded (IEEE
754), so two ulps are ample; asinh is widened by ``ASINH_ULPS`` (numpy's float64 arcsinh is
within 1 ulp by numpy's own tests). :class:`Ball` is the midpoint-radius counterpart used by
the fast certificate.
Only what :mod:`solvers.cable` and :mod:`solvers.systems` need is implemented.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Interval", "Ball", "concatenate"]

_INF = np.inf
#: unit roundoff of binary64 (round to nearest)
U = 2.0 ** -53
#: every propagated radius is multiplied by PHI = 1 + 64 u and, after products and quotients,
#: gets ETA (8 x the smallest subnormal) added
PHI = 1.0 + 2.0 ** -47
ETA = 2.0 ** -1071
_UPHI = U * PHI  # exact: 2^-53 + 2^-100
#: assumed worst error of numpy's float64 arcsinh, in ulps: numpy's own accuracy tests assert
#: 1 ulp (glibc documents 2); tests/test_certify.py checks 2 on samples
ASINH_ULPS = 4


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
            return Interval(_down(np.arcsinh(x.lo), ASINH_ULPS), _up(np.arcsinh(x.hi), ASINH_ULPS))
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


class Ball:
    """Arrays of balls ``<m, r> = [m - r, m + r]``, with rigorous rounding-error bounds.

    The midpoint ``m`` is the ordinary floating-point result (round to nearest), so it costs
    one operation; the radius ``r`` bounds the spread of the exact operation over the input
    balls plus the rounding error of ``m``. ``r is None`` means radius 0: an exact float
    (a point or a parameter), for which the cheaper formulas are used.

    Radii are computed in round to nearest too. Each radius expression is a sum of a few
    (<= 6) products of nonnegative floats, so the computed value times PHI = 1 + 64 u is
    above its exact value; ETA = 8 x 2^-1074 is added where a product's exact value may be
    subnormal (its error is then absolute, <= 2^-1075). Sums need no ETA: the error of a
    floating-point sum is itself a float <= u|c|, hence <= fl(u|c|). A subnormal radius makes
    no trouble either: sums of subnormals are exact and fl(s PHI) >= s. Overflow gives an
    infinite radius, and a NaN propagates; both mean "no information" and fail every test
    that looks at the ball.

    ``r`` may carry extra *leading* axes that ``m`` lacks (``r.shape == lead + m.shape``):
    several radii around the same midpoints in one pass.
    Only what :mod:`solvers.cable` needs is implemented: ``+ - * /`` with balls and floats
    (plain floats and arrays are exact), ``sqrt`` and ``arcsinh`` (monotonic; bounded through
    their derivative), ``mid``, ``where``, indexing and ``sum``.
    """

    __array_priority__ = 1000
    __slots__ = ("m", "r")

    def __init__(self, m, r=None):
        self.m = np.asarray(m, dtype=float)
        if r is not None:
            r = np.asarray(r, dtype=float)
            if r.ndim < self.m.ndim or r.shape[r.ndim - self.m.ndim:] != self.m.shape:
                r = np.broadcast_to(r, np.broadcast_shapes(r.shape, self.m.shape))
        self.r = r

    @property
    def shape(self):
        return self.m.shape

    def rad(self) -> np.ndarray:
        """The radii as an array (zeros for an exact ball)."""
        return np.zeros(self.m.shape) if self.r is None else self.r

    def mid(self) -> np.ndarray:
        return self.m

    def lo(self) -> np.ndarray:
        """Lower bounds of the balls, rounded outward."""
        return np.nextafter(self.m - self.rad(), -_INF)

    def hi(self) -> np.ndarray:
        """Upper bounds of the balls, rounded outward."""
        return np.nextafter(self.m + self.rad(), _INF)

    def __getitem__(self, idx) -> "Ball":
        """Indexing of the midpoints (balls without extra leading radius axes)."""
        if self.r is None:
            return _ball(self.m[idx], None)
        return _ball(self.m[idx], np.broadcast_to(self.r, self.m.shape)[idx])

    def sum(self, axis: int) -> "Ball":
        """Sum along ``axis`` (no extra leading radius axes):
        |fl(sum m) - sum m| <= gamma_{n-1} sum |m| <= n u sum |m| in any order."""
        n = self.m.shape[axis]
        m = np.moveaxis(self.m, axis, 0)
        c = _add_slices(m)  # short axes: explicit adds beat numpy's reduction machinery
        t = _add_slices(np.abs(m))
        t *= n * U
        if self.r is not None:
            t += _add_slices(np.moveaxis(np.broadcast_to(self.r, self.m.shape), axis, 0))
        t *= PHI
        t += ETA
        return _ball(c, t)

    def where(self, cond, other) -> "Ball":
        """Elementwise choice (``cond`` is usually computed from midpoints: both branches must
        then enclose the same function, as in :func:`solvers.cable._core`)."""
        o = other if isinstance(other, Ball) else _ball(np.asarray(other, dtype=float), None)
        m = np.where(cond, self.m, o.m)
        if self.r is None and o.r is None:
            return _ball(m, None)
        return _ball(m, np.where(cond, 0.0 if self.r is None else self.r, 0.0 if o.r is None else o.r))

    def __repr__(self) -> str:
        return f"Ball(m={self.m!r}, r={self.r!r})"

    # -- arithmetic ---------------------------------------------------------------------
    def __neg__(self) -> "Ball":
        return _ball(-self.m, self.r)

    def __add__(self, other) -> "Ball":
        if isinstance(other, Ball):
            return _sum_like(self.m + other.m, self.r, other.r)
        return _sum_like(self.m + other, self.r, None)

    __radd__ = __add__

    def __sub__(self, other) -> "Ball":
        if isinstance(other, Ball):
            return _sum_like(self.m - other.m, self.r, other.r)
        return _sum_like(self.m - other, self.r, None)

    def __rsub__(self, other) -> "Ball":
        return _sum_like(other - self.m, self.r, None)

    def __mul__(self, other) -> "Ball":
        am, ar = self.m, self.r
        if other is self:  # |y^2 - m^2| <= r (2|m| + r)
            c = am * am
            if ar is None:
                return _ball(c, _exact_rad(c))
            r = np.abs(am)
            r *= 2.0
            r = _inplace(np.add, r, ar)
            return _ball(c, _fin(_inplace(np.multiply, r, ar), c))
        if isinstance(other, Ball):
            bm, br = other.m, other.r
        else:
            bm, br = other, None
        c = am * bm
        if ar is None and br is None:
            return _ball(c, _exact_rad(c))
        if br is None:  # |x b - a b| <= ra |b|
            r = _inplace(np.multiply, np.abs(bm), ar)
        elif ar is None:
            r = _inplace(np.multiply, np.abs(am), br)
        else:  # |x y - a b| <= ra (|b| + rb) + |a| rb
            r = _inplace(np.multiply, _inplace(np.add, np.abs(bm), br), ar)
            r = _inplace(np.add, r, _inplace(np.multiply, np.abs(am), br))
        return _ball(c, _fin(r, c))

    __rmul__ = __mul__

    def __truediv__(self, other) -> "Ball":
        if isinstance(other, Ball) and other.r is not None:
            return _div(self.m, self.r, other)
        bm = other.m if isinstance(other, Ball) else other
        c = self.m / bm
        if self.r is None:
            return _ball(c, _exact_rad(c))
        r = np.abs(bm)
        return _ball(c, _fin(_inplace(np.divide, r, self.r, reverse=True), c))

    def __rtruediv__(self, other) -> "Ball":
        if self.r is not None:
            return _div(other, None, self)
        c = other / self.m
        return _ball(c, _exact_rad(c))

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


def _ball(m, r) -> Ball:
    """Internal constructor (no checks: ``r`` is None or covers ``m``'s shape)."""
    b = Ball.__new__(Ball)
    b.m = m
    b.r = r
    return b


def concatenate(balls, axis: int = 0) -> Ball:
    """Balls (or float arrays, exact) without extra leading radius axes, joined along ``axis``."""
    balls = [b if isinstance(b, Ball) else Ball(b) for b in balls]
    m = np.concatenate([b.m for b in balls], axis=axis)
    if all(b.r is None for b in balls):
        return _ball(m, None)
    return _ball(m, np.concatenate([b.rad() if b.r is None else np.broadcast_to(b.r, b.m.shape)
                                    for b in balls], axis=axis))


def _add_slices(a: np.ndarray) -> np.ndarray:
    """a[0] + a[1] + ... (a fresh array)."""
    if len(a) > 8:
        return np.sum(a, axis=0)
    out = a[0] + a[1] if len(a) > 1 else a[0].copy()
    for j in range(2, len(a)):
        out += a[j]
    return out


def _inplace(op, r: np.ndarray, t, reverse: bool = False) -> np.ndarray:
    """op(r, t) (``reverse``: op(t, r)), in place in ``r`` (a fresh array) when t broadcasts
    to r's shape: numpy's fresh arrays cost as much as the operation on chunk-sized rows."""
    try:
        return op(t, r, out=r) if reverse else op(r, t, out=r)
    except (TypeError, ValueError):  # a numpy scalar r, or t broadcasts beyond r's shape
        return op(t, r) if reverse else op(r, t)


def _iadd(r: np.ndarray, t: np.ndarray) -> np.ndarray:
    """r + t, in place in ``r`` (a fresh array) when t broadcasts to r's shape."""
    return _inplace(np.add, r, t)


def _exact_rad(c: np.ndarray) -> np.ndarray:
    """Radius of one correctly rounded operation on exact operands: u|c| (+ underflow)."""
    r = np.abs(c)
    r *= _UPHI
    r += ETA
    return r


def _sum_like(c, ar, br) -> Ball:
    """Radius of a sum or difference ``c``: (ra + rb + fl(u PHI |c|)) PHI (no ETA needed:
    fl(u PHI |c|) >= u|c| bounds the midpoint's error, subnormal or not)."""
    t = np.abs(c)
    t *= _UPHI
    if ar is None and br is None:
        return _ball(c, t)
    for a in (ar, br):
        if a is not None:
            t = _iadd(t, a)
    t *= PHI
    return _ball(c, t)


def _fin(r: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Radius after a product or quotient: (``r`` (fresh) + u|c|) PHI + ETA."""
    t = np.abs(c)
    t *= U
    r = _iadd(r, t)
    r *= PHI
    r += ETA
    return r


def _div(am, ar, b: Ball) -> Ball:
    """<am, ar> / b (``ar`` None: exact numerator), b with a radius. For y in b and
    d = |mb| - rb > 0, with c = fl(am/mb), |am/mb| <= |c| (1 + u) + 2^-1075:

        |x/y - c| <= ar/d + |am/mb| rb/d + |am/mb - c|  <=  (ar/d + (|c| + ETA)(q + u)) PHI + ETA,

    q = fl(rb/d) (its underflow error is absorbed by the ETA q term). d <= 0 (a ball that
    contains 0) gives q = inf or NaN, hence an infinite or NaN radius."""
    c = am / b.m
    d = np.abs(b.m)
    d = _inplace(np.subtract, d, b.r)
    np.maximum(d, 0.0, out=d)
    q = b.r / d
    q += U
    r = np.abs(c)
    r += ETA
    r = _inplace(np.multiply, r, q)
    if ar is not None:
        r = _iadd(r, _inplace(np.divide, d, ar, reverse=True))  # ar / d
    r *= PHI
    r += ETA
    return _ball(c, r)


def _sqrt(a: Ball) -> Ball:
    """For an exact argument known to be >= 0 (the cable model takes square roots of sums of
    squares only), m > 0 and y >= 0 in the ball: |sqrt(y) - sqrt(m)| <= r / (sqrt(m) + sqrt(max(m - r, 0)))
    (the computed denominator is within (1 + u)^3 of the exact one). IEEE sqrt is correctly
    rounded: |c - sqrt(m)| <= u c. m <= 0 gives a NaN or infinite radius (unless exact)."""
    c = np.sqrt(a.m)
    if a.r is None:
        return _ball(c, _exact_rad(c))
    t = a.m - a.r
    np.maximum(t, 0.0, out=t)
    np.sqrt(t, out=t)
    t += c
    return _ball(c, _fin(_inplace(np.divide, t, a.r, reverse=True), c))


def _asinh(a: Ball) -> Ball:
    """asinh' = 1/sqrt(1 + y^2) <= 1/max(1, |y|): |asinh(y) - asinh(m)| <= r / max(1, |m| - r);
    the midpoint errs by at most ASINH_ULPS ulps (<= 2 ASINH_ULPS u |c|, or that many
    subnormal ulps: <= 4 ETA)."""
    c = np.arcsinh(a.m)
    e = np.abs(c)
    e *= 2 * ASINH_ULPS * U
    if a.r is not None:
        t = _inplace(np.subtract, np.abs(a.m), a.r)
        np.maximum(t, 1.0, out=t)
        e = _iadd(_inplace(np.divide, t, a.r, reverse=True), e)
    e *= PHI
    e += 4 * ETA
    return _ball(c, e)
