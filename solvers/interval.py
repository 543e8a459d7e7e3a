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

import math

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
#: a ball whose radii are at least RHO_MIN |m| (a relative floor, :class:`Ball`) folds the
#: rounding error of each operation into the final factor PHI_FAST instead of adding u|c|
RHO_MIN = 2.0 ** -40
PHI_FAST = 1.0 + 2.0 ** -9
_SHRINK = 1.0 - 2.0 ** -40  # (1 + u)^-k for every k <= 2^12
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

    A ball also knows (``pos``) when its midpoints are all > 0, +0 or NaN (never -0.0), so
    that m is ``np.abs(m)`` (NaN stays NaN): the results of squares, and of sums, products,
    quotients, square roots, asinh and ``where`` of such balls and of scalars >= +0 (IEEE
    754: +0 + +0 = +0 in round to nearest, the sign of a product or quotient is the exclusive
    or of the signs, sqrt(+0) = +0, asinh(+0) = +0). Their |m| (:meth:`mag`) costs nothing:
    the radius formulas, and the rounding error u|c| of a nonnegative result, use m itself.
    Balls made by the constructor are not marked.

    Relative floor. A ball made by :meth:`box` carries ``rho`` > 0 with r >= rho |m| in every
    element (0: nothing known). An operation's propagated radius P (its radius formula without
    the rounding term) is then at least rho' |c| - 2 rho' 2^-1075 for the rho' below (S = 1 -
    2^-40 <= (1 + u)^-k for k <= 2^12 absorbs the roundings of |c| against the exact result):

    - x y: P >= ra |b| + |a| rb >= (rho_a + rho_b) |a b|, rho' = (rho_a + rho_b) S (an exact
      operand: rho 0); x x: 2 rho S; x / y: ar/d >= rho_a |a/b| and |c| rb/d >= rho_b |c|
      (d <= |mb|), rho' = (rho_a + rho_b) S;
    - x +- y (both balls): P = ra + rb >= min(rho_a, rho_b)(|a| + |b|), rho' = min S (with an
      exact operand: 0); a sum of n <= 8 terms alike; ``where``: the min of the branches;
    - sqrt: P >= r / (2 sqrt(m)) >= (rho / 2) sqrt(m), rho' = rho S / 2; asinh: P >= rho
      min(|m|, 1) >= rho |asinh(m)| / 711 (|asinh| < 711 on floats), rho' = rho S / 711.

    Where rho' >= RHO_MIN = 2^-40, the rounding term (u|c|, at most 8 u|c| for asinh, n u
    sum|m| for a sum) is below 2^-10 P + 2^-13 2^-1074, so r' = fl(fl(P) PHI_FAST) + ETA,
    PHI_FAST = 1 + 2^-9, covers P, that term and the roundings and underflows of P's few
    products (the ETA), and keeps r' >= rho' |c|. rho is capped at 1.

    ``r`` may carry extra *leading* axes that ``m`` lacks (``r.shape == lead + m.shape``):
    several radii around the same midpoints in one pass.
    Only what :mod:`solvers.cable` needs is implemented: ``+ - * /`` with balls and floats
    (plain floats and arrays are exact), ``sqrt`` and ``arcsinh`` (monotonic; bounded through
    their derivative), ``mid``, ``where``, indexing and ``sum``. Balls are values: their
    arrays are never written to.
    """

    __array_priority__ = 1000
    __slots__ = ("m", "r", "pos", "rho")

    def __init__(self, m, r=None):
        self.m = np.asarray(m, dtype=float)
        if r is not None:
            r = np.asarray(r, dtype=float)
            if r.ndim < self.m.ndim or r.shape[r.ndim - self.m.ndim:] != self.m.shape:
                r = np.broadcast_to(r, np.broadcast_shapes(r.shape, self.m.shape))
        self.r = r
        self.pos = False  # not known to be nonnegative
        self.rho = 0.0  # no relative floor known

    @classmethod
    def box(cls, m, r) -> "Ball":
        """The ball <m, r> with its relative floor rho = min r/|m| (one pass; rows that are
        NaN are skipped: they only ever carry their own NaN)."""
        b = cls(m, r)
        with np.errstate(all="ignore"):
            q = np.divide(b.r, np.abs(b.m))
            floor = np.fmin.reduce(q, axis=None) if q.size else np.nan  # NaN only if all are
        # fl(r/|m|) <= (1 + u) r/|m|: one more (1 - 2^-50) and its rounding stay below r/|m|
        b.rho = min(float(floor) * (1.0 - 2.0 ** -50), 1.0) if floor > 0 else 0.0
        return b

    @property
    def shape(self):
        return self.m.shape

    def rad(self) -> np.ndarray:
        """The radii as an array (zeros for an exact ball)."""
        return np.zeros(self.m.shape) if self.r is None else self.r

    def mid(self) -> np.ndarray:
        return self.m

    def mag(self) -> np.ndarray:
        """``np.abs(m)`` (``m`` itself for a nonnegative ball: read only)."""
        return self.m if self.pos else np.abs(self.m)

    def lo(self) -> np.ndarray:
        """Lower bounds of the balls, rounded outward."""
        return np.nextafter(self.m - self.rad(), -_INF)

    def hi(self) -> np.ndarray:
        """Upper bounds of the balls, rounded outward."""
        return np.nextafter(self.m + self.rad(), _INF)

    def __getitem__(self, idx) -> "Ball":
        """Indexing of the midpoints (balls without extra leading radius axes)."""
        r = None if self.r is None else np.broadcast_to(self.r, self.m.shape)[idx]
        return _ball(self.m[idx], r, self.pos, self.rho)

    def sum(self, axis: int) -> "Ball":
        """Sum along ``axis`` (no extra leading radius axes):
        |fl(sum m) - sum m| <= gamma_{n-1} sum |m| <= n u sum |m| in any order."""
        n = self.m.shape[axis]
        c = _add_slices(np.moveaxis(self.m, axis, 0))  # short axes: explicit adds beat numpy's reduction machinery
        rho = self.rho * _SHRINK if n <= 8 else 0.0
        if self.r is not None and rho >= RHO_MIN:
            t = _add_slices(np.moveaxis(np.broadcast_to(self.r, self.m.shape), axis, 0))
            return _ball(c, _fast(t), self.pos, rho)
        t = c.copy() if self.pos else _add_slices(np.abs(np.moveaxis(self.m, axis, 0)))
        t *= n * U
        if self.r is not None:
            t += _add_slices(np.moveaxis(np.broadcast_to(self.r, self.m.shape), axis, 0))
        t *= PHI
        t += ETA
        return _ball(c, t, self.pos)

    def where(self, cond, other) -> "Ball":
        """Elementwise choice (``cond`` is usually computed from midpoints: both branches must
        then enclose the same function, as in :func:`solvers.cable._evaluate`)."""
        o = other if isinstance(other, Ball) else Ball(other)
        mask = _select_mask(cond)
        m = _select(mask, self.m, o.m)
        pos = self.pos and o.pos
        if self.r is None and o.r is None:
            return _ball(m, None, pos)
        r = _select(mask, 0.0 if self.r is None else self.r, 0.0 if o.r is None else o.r)
        return _ball(m, r, pos, min(self.rho, o.rho))

    def __repr__(self) -> str:
        return f"Ball(m={self.m!r}, r={self.r!r})"

    # -- arithmetic ---------------------------------------------------------------------
    def __neg__(self) -> "Ball":
        return _ball(-self.m, self.r, False, self.rho)

    def __add__(self, other) -> "Ball":
        if isinstance(other, Ball):
            return _sum_like(self.m + other.m, self, other, self.pos and other.pos)
        return _sum_like(self.m + other, self, None, self.pos and _nonneg(other))

    __radd__ = __add__

    def __sub__(self, other) -> "Ball":
        if isinstance(other, Ball):
            return _sum_like(self.m - other.m, self, other)
        return _sum_like(self.m - other, self, None)

    def __rsub__(self, other) -> "Ball":
        return _sum_like(other - self.m, self, None)

    def __mul__(self, other) -> "Ball":
        if other is self:
            return _square(self)
        ar = self.r
        if isinstance(other, Ball):
            bm, br, bpos, brho = other.m, other.r, other.pos, other.rho
        else:
            bm, br, bpos, brho = other, None, _nonneg(other), 0.0
        c = self.m * bm
        pos = self.pos and bpos
        if ar is None and br is None:
            return _ball(c, _exact_rad(c, pos), pos)
        if br is None:  # |x b - a b| <= ra |b|
            r = _scaled_mag(other, ar)
        elif ar is None:
            r = _scaled_mag(self, br)
        else:  # |x y - a b| <= ra (|b| + rb) + |a| rb
            r = _inplace(np.multiply, _shifted_mag(other, br), ar)
            r = _iadd(r, _scaled_mag(self, br))
        rho = _floor(self.rho + brho)
        return _ball(c, _fin(r, c, pos, rho), pos, rho)

    __rmul__ = __mul__

    def __truediv__(self, other) -> "Ball":
        if isinstance(other, Ball) and other.r is not None:
            return _div(self.m, self.r, self.pos, self.rho, other)
        c = self.m / (other.m if isinstance(other, Ball) else other)
        pos = self.pos and (other.pos if isinstance(other, Ball) else _nonneg(other))
        if self.r is None:
            return _ball(c, _exact_rad(c, pos), pos)
        r = _scaled_mag(other, self.r, np.divide)  # |x/b - a/b| <= ra/|b|
        rho = _floor(self.rho)
        return _ball(c, _fin(r, c, pos, rho), pos, rho)

    def __rtruediv__(self, other) -> "Ball":
        if self.r is not None:
            return _div(other, None, _nonneg(other), 0.0, self)
        c = other / self.m
        pos = self.pos and _nonneg(other)
        return _ball(c, _exact_rad(c, pos), pos)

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


def _ball(m, r, pos: bool = False, rho: float = 0.0) -> Ball:
    """Internal constructor (no checks: ``r`` is None or covers ``m``'s shape; ``pos``: every
    midpoint is +0, > 0 or NaN; ``rho``: r >= rho |m| everywhere)."""
    b = Ball.__new__(Ball)
    b.m = m
    b.r = r
    b.pos = pos
    b.rho = rho
    return b


def _floor(rho: float) -> float:
    """rho' = rho S, capped at 1 (see :class:`Ball`)."""
    return min(rho * _SHRINK, 1.0)


def _nonneg(x) -> bool:
    """Whether an exact operand is a scalar >= +0 (arrays are not examined: False)."""
    if isinstance(x, (float, int, np.floating, np.integer)):
        return bool(x > 0 or (x == 0 and math.copysign(1.0, x) > 0))
    return False


def _scaled_mag(x, s, op=np.multiply) -> np.ndarray:
    """|x| s (``op`` np.divide: s / |x|), a fresh array, for a ball or an exact operand."""
    if isinstance(x, Ball):
        a, own = (x.m, False) if x.pos else (np.abs(x.m), True)
    else:
        a, own = np.abs(x), np.ndim(x) > 0
    reverse = op is np.divide
    if own:
        return _inplace(op, a, s, reverse)
    return op(s, a) if reverse else op(a, s)


def _shifted_mag(x: Ball, s, op=np.add) -> np.ndarray:
    """|x| + s (``op`` np.subtract: |x| - s), a fresh array."""
    return op(x.m, s) if x.pos else _inplace(op, np.abs(x.m), s)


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


def _select_mask(cond) -> np.ndarray:
    """int64 -1 where ``cond``, 0 elsewhere: the bit mask of :func:`_select`."""
    return np.negative(np.asarray(cond, dtype=bool), dtype=np.int64)


def _select(mask: np.ndarray, a, b) -> np.ndarray:
    """np.where(mask != 0, a, b) for floats, by their bits: b ^ ((a ^ b) & mask). Exact (any
    float, NaN and -0.0 included) and branch free: np.where mispredicts on mixed conditions."""
    ai, bi = (np.asarray(v, dtype=float).view(np.int64) for v in (a, b))
    out = np.bitwise_and(np.bitwise_xor(ai, bi), mask)
    out ^= bi
    return out.view(float)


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


def _abs_times(c: np.ndarray, s: float, pos: bool) -> np.ndarray:
    """|c| s (a fresh array); |c| = c for a nonnegative result."""
    if pos:
        return np.multiply(c, s)
    t = np.abs(c)
    t *= s
    return t


def _exact_rad(c: np.ndarray, pos: bool = False) -> np.ndarray:
    """Radius of one correctly rounded operation on exact operands: u|c| (+ underflow)."""
    r = _abs_times(c, _UPHI, pos)
    r += ETA
    return r


def _fast(r: np.ndarray) -> np.ndarray:
    """The radius from a propagated radius ``r`` (fresh) above RHO_MIN |c|: r PHI_FAST + ETA."""
    r *= PHI_FAST
    r += ETA
    return r


def _sum_like(c, a: Ball, b: Ball | None, pos: bool = False) -> Ball:
    """Radius of a sum or difference ``c`` of ``a`` and ``b`` (None: an exact operand):
    (ra + rb + fl(u PHI |c|)) PHI (no ETA needed: fl(u PHI |c|) >= u|c| bounds the midpoint's
    error, subnormal or not), or fast (:class:`Ball`) (ra + rb) PHI_FAST + ETA."""
    ar, br = a.r, None if b is None else b.r
    rho = _floor(min(a.rho, b.rho)) if b is not None else 0.0
    if ar is not None and br is not None and rho >= RHO_MIN:
        return _ball(c, _fast(np.add(ar, br)), pos, rho)
    t = _abs_times(c, _UPHI, pos)
    if ar is None and br is None:
        return _ball(c, t, pos)
    for s in (ar, br):
        if s is not None:
            t = _iadd(t, s)
    t *= PHI
    return _ball(c, t, pos)


def _fin(r: np.ndarray, c: np.ndarray, pos: bool = False, rho: float = 0.0) -> np.ndarray:
    """Radius after a product or quotient: (``r`` (fresh) + u|c|) PHI + ETA, or fast (rho >=
    RHO_MIN, :class:`Ball`) r PHI_FAST + ETA."""
    if rho >= RHO_MIN:
        return _fast(r)
    r = _iadd(r, _abs_times(c, U, pos))
    r *= PHI
    r += ETA
    return r


def _square(a: Ball) -> Ball:
    """a * a: |y^2 - m^2| <= r (2|m| + r); the result is nonnegative."""
    c = a.m * a.m
    if a.r is None:
        return _ball(c, _exact_rad(c, True), True)
    r = _scaled_mag(a, 2.0)
    r = _iadd(r, a.r)
    rho = _floor(2.0 * a.rho)
    return _ball(c, _fin(_inplace(np.multiply, r, a.r), c, True, rho), True, rho)


def _div(am, ar, apos: bool, arho: float, b: Ball) -> Ball:
    """<am, ar> / b (``ar`` None: exact numerator; ``apos``, ``arho``: the numerator's sign
    and relative floor), b with a radius. For y in b and d = |mb| - rb > 0, with c =
    fl(am/mb), |am/mb| <= |c| (1 + u) + 2^-1075:

        |x/y - c| <= ar/d + |am/mb| rb/d + |am/mb - c|  <=  (ar/d + (|c| + ETA)(q + u)) PHI + ETA,

    q = fl(rb/d) (its underflow error is absorbed by the ETA q term); fast (:class:`Ball`):
    (ar/d + (|c| + ETA) q) PHI_FAST + ETA. d <= 0 (a ball that contains 0) gives q = inf or
    NaN, hence an infinite or NaN radius."""
    c = am / b.m
    pos = apos and b.pos
    rho = _floor(arho + b.rho)
    d = _shifted_mag(b, b.r, np.subtract)
    np.maximum(d, 0.0, out=d)
    q = b.r / d
    fast = rho >= RHO_MIN
    if not fast:
        q += U
    r = np.add(c, ETA) if pos else _iadd(np.abs(c), ETA)
    r = _inplace(np.multiply, r, q)
    if ar is not None:
        r = _iadd(r, _inplace(np.divide, d, ar, reverse=True))  # ar / d
    if fast:
        return _ball(c, _fast(r), pos, rho)
    r *= PHI
    r += ETA
    return _ball(c, r, pos)


def _sqrt(a: Ball) -> Ball:
    """For an exact argument known to be >= 0 (the cable model takes square roots of sums of
    squares only), m > 0 and y >= 0 in the ball: |sqrt(y) - sqrt(m)| <= r / (sqrt(m) + sqrt(max(m - r, 0)))
    (the computed denominator is within (1 + u)^3 of the exact one). IEEE sqrt is correctly
    rounded: |c - sqrt(m)| <= u c. m <= 0 gives a NaN or infinite radius (unless exact)."""
    c = np.sqrt(a.m)
    if a.r is None:
        return _ball(c, _exact_rad(c, a.pos), a.pos)
    t = a.m - a.r
    np.maximum(t, 0.0, out=t)
    np.sqrt(t, out=t)
    t += c
    rho = _floor(0.5 * a.rho)
    return _ball(c, _fin(_inplace(np.divide, t, a.r, reverse=True), c, a.pos, rho), a.pos, rho)


def _asinh(a: Ball) -> Ball:
    """asinh' = 1/sqrt(1 + y^2) <= 1/max(1, |y|): |asinh(y) - asinh(m)| <= r / max(1, |m| - r);
    the midpoint errs by at most ASINH_ULPS ulps (<= 2 ASINH_ULPS u |c|, or that many
    subnormal ulps: <= 4 ETA)."""
    c = np.arcsinh(a.m)
    rho = _floor(a.rho / 711.0)
    if a.r is None:
        e = _abs_times(c, 2 * ASINH_ULPS * U, a.pos)
    else:
        t = _shifted_mag(a, a.r, np.subtract)
        np.maximum(t, 1.0, out=t)
        t = _inplace(np.divide, t, a.r, reverse=True)
        if rho >= RHO_MIN:
            t *= PHI_FAST
            t += 4 * ETA
            return _ball(c, t, a.pos, rho)
        e = _iadd(t, _abs_times(c, 2 * ASINH_ULPS * U, a.pos))
    e *= PHI
    e += 4 * ETA
    return _ball(c, e, a.pos)
