"""The catenary's residual at a point and its Jacobian over a box, with cheap rigorous bounds.

The Krawczyk certificate (:mod:`solvers.certify`) needs F(x) enclosed at the Newton result x
and J enclosed over a small box X around it. Ball arithmetic
(:class:`~solvers.interval.Ball`) bounds every operation's error with an array; here most
errors are *relative* and bounded by one number for a whole chunk of rows, so that only the
quantities whose sign may change inside the box, or that may cancel, carry arrays: about a
third of the ball evaluation's array passes. The midpoints are those of
:func:`solvers.cable.residual` and :func:`solvers.cable.jacobian`, bit for bit (the same
operations in the same order; tested), and the notation is theirs.

Relative bounds. A computed x^ of the values x of a quantity (at the point, or anywhere in the
box) is *e-accurate* when |x - x^| <= e |x^|, e a scalar. IEEE operations in round to nearest
give fl(a op b) = (a op b) / (1 + d), |d| <= u = 2^-53, where the result is normal (a sum or
difference is exact where it is subnormal). For e-accurate operands with e <= 2^-10 and
normal results, the result of a product, a quotient, a square root or a sum of two
nonnegative numbers is ``grow(ea + eb, 1)``-accurate, and numpy's arcsinh (within ASINH_ULPS
ulps: at most 2 ASINH_ULPS u relative) ``grow(e, 2 ASINH_ULPS)``, with

    grow(s, k) = (s + k u) (1 + 2^-8):

the exact bounds are (1 + u)(1 + ea)(1 + eb) - 1 for a product, (1 + u)(1 + ea) / (1 - eb) - 1
for a quotient, (1 + u)(1 + e) - 1 for a square root (|sqrt(1 + a) - 1| <= |a|), (1 + u)(1 +
max(ea, eb)) - 1 for the sum, and for arcsinh, as |asinh(y) - asinh(z^)| <= e |z^| / sqrt(1 +
z^2 (1 - e)^2) <= e / (1 - e) asinh(|z^|) (asinh(t) >= t / sqrt(1 + t^2)), (e / (1 - e) +
8 u) / (1 - 8 u); the factor 1 + 2^-8 covers their second-order terms and the few roundings of
computing the bound itself. The data w, EA are exact, 1/EA is e1 = grow(0)-accurate.

Absolute bounds, per row (arrays E): Fz, whose box may contain 0, and the differences that
may cancel, c = Fz - w L0, w L0 - 2 Fz, 2 Fz - w L0, Fz L0 - w L0^2 / 2, and the entries
of J and F that subtract. For |a - a^| <= Ea, |b - b^| <= Eb: |(a + b) - fl(a^ + b^)| <= Ea +
Eb + u |fl(a^ + b^)|, and a product with an e-accurate b errs by at most |b^|(1 + e) Ea + (e +
u)(1 + u) |fl(a^ b^)|. A nonnegative sum of such terms gets its relative bound back as a chunk
maximum: T_A^2 = Fx^2 + c^2, T_B^2 = Fx^2 + Fz^2, and both branches of s = T_A T_B - Fz c
(:mod:`solvers.cable`), through kappa = max E(Fz c) / (T_A T_B) (both branches' sums are at
least T_A T_B). The relative bounds stay small unless a cable hangs with almost no
horizontal force (kappa is about (u + e) (w L0 + |Fz|) / T_A) or a box is wide.

Range. The evaluation takes rows with L0, Fx, w, EA in [2^-60, 2^60] (so sign(Fx) = 1),
|Fz| <= 2^60 (and >= 2^-60 at a point) and box radii >= 2^-400 (relative to L0 and Fx at
most 2^-14): there every product, quotient, square root and arcsinh is normal (the
smallest, the arcsinh argument, is above 2^-490; a difference of such floats is 0 or above
2^-172), nothing overflows, and where Fz underflows in the box its error is far below
R_Fz^2 >= 2^-800, which the bounds contain. A chunk outside that range, or whose relative
bounds exceed 2^-40 at a point (the enclosure would be wider than ball arithmetic's by
orders of magnitude) or 2^-12 over a box (the rules need 2^-10; the chunk maximum then
comes from rows with little horizontal force), gives None: the caller falls back to ball
arithmetic.

The final radii are sums of products of nonnegative floats with fewer than 200 roundings on
any path, so their exact values are below the computed ones times SAFE = 1 + 2^-40, plus ETA
where a term may underflow.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .interval import ASINH_ULPS, ETA, U, Ball

__all__ = ["point_residual", "box_jacobian"]

_GROW = 1.0 + 2.0 ** -8
_SAFE = 1.0 + 2.0 ** -40
_LO, _HI = 2.0 ** -60, 2.0 ** 60
_R_MIN = 2.0 ** -400
#: the largest relative bound of an input (box radius / midpoint), and the largest accepted
#: for the residual at a point and for the Jacobian over a box (module docstring)
_E_IN, _E_POINT, _E_BOX = 2.0 ** -14, 2.0 ** -40, 2.0 ** -12
_E1 = U * _GROW  # grow(0): one rounding on exact operands


def _grow(s: float, k: float = 1.0) -> float:
    """The relative bound of an operation's result from the sum ``s`` of its operands' bounds."""
    return (s + k * U) * _GROW


def _positive_in_range(*arrays) -> bool:
    """Every entry in [2^-60, 2^60] (False for NaN)."""
    return all(a.min() >= _LO and a.max() <= _HI for a in arrays)


def _rel(radius, mid) -> float:
    """max radius / mid (0.0 for an exact input, ``radius`` None), rounded up."""
    return 0.0 if radius is None else float((radius / mid).max()) * _GROW


def _max_ratio(num: np.ndarray, den: np.ndarray) -> float:
    """max num / den (num fresh, overwritten)."""
    return float(np.divide(num, den, out=num).max())


class _Chain(NamedTuple):
    """The sub-expressions shared by the residual and the Jacobian (``cable._evaluate``), with
    their bounds: ``e_*`` relative (scalars), ``E_c`` absolute (N, k)."""
    wl: np.ndarray
    c: np.ndarray
    ta: np.ndarray
    tatb: np.ndarray
    sum_t: np.ndarray
    fs: np.ndarray
    d_asinh: np.ndarray
    inv_ea: np.ndarray
    E_c: np.ndarray
    e_L: float
    e_x: float
    e_wl: float
    e_ta: float
    e_tatb: float
    e_sum_t: float
    e_fs: float
    e_d: float


def _chain(L0, Fx, Fz, RL, Rx, Rz, w, EA, e_max: float) -> _Chain | None:
    """The shared sub-expressions over the box L0 +- RL, Fx +- Rx, Fz +- Rz (radii (N, k), or
    None: an exact float), or None outside the range (module docstring) or where a relative
    bound exceeds ``e_max``."""
    if not _positive_in_range(L0, Fx, w, EA):
        return None
    aFz = np.abs(Fz)
    if not aFz.max() <= _HI or (Rz is None and not aFz.min() >= _LO):
        return None
    if any(R is not None and not R.min() >= _R_MIN for R in (RL, Rx, Rz)):
        return None
    e_L, e_x = _rel(RL, L0), _rel(Rx, Fx)
    if not max(e_L, e_x) <= _E_IN:
        return None
    wl = w * L0
    e_wl = _grow(e_L)
    c = Fz - wl
    E_c = np.abs(c)
    E_c *= U
    E_c += e_wl * wl
    if Rz is not None:
        E_c += Rz
    fx2 = Fx * Fx
    e_fx2 = _grow(2.0 * e_x)
    fz2 = Fz * Fz
    cc = c * c
    ta2 = fx2 + cc
    # |c^2 - cc^| <= E_c (2 |c^| + E_c) + u cc^: e(T_A^2) from (e_fx2 fx2 + that) / ta2
    t = np.abs(c)
    t *= 2.0
    t += E_c
    t *= E_c
    t += U * cc
    t += e_fx2 * fx2
    e_ta2 = _grow(_max_ratio(t, ta2))
    tb2 = fx2 + fz2
    if Rz is None:
        e_tb2 = _grow(e_fx2 + _E1)
    else:  # |Fz^2 - fz2^| <= Rz (2 |Fz^| + Rz) + u fz2^
        t = np.multiply(aFz, 2.0, out=aFz)
        t += Rz
        t *= Rz
        t += U * fz2
        t += e_fx2 * fx2
        e_tb2 = _grow(_max_ratio(t, tb2))
    tb = np.sqrt(tb2)
    ta = np.sqrt(ta2)
    fzc = Fz * c
    tatb = ta * tb
    e_ta, e_tb = _grow(e_ta2), _grow(e_tb2)
    e_tatb = _grow(e_ta + e_tb)
    # kappa = max E(Fz c) / tatb^, E(Fz c) = |Fz^| E_c + Rz (|c^| + E_c) + u |fzc^|
    t = aFz if Rz is None else np.abs(Fz, out=aFz)
    t *= E_c
    t += U * np.abs(fzc)
    if Rz is not None:
        t += Rz * (np.abs(c) + E_c)
    kappa = _max_ratio(t, tatb) * _GROW
    s = np.where(fzc > 0, fx2 * (ta2 + fz2) / (tatb + fzc), tatb - fzc)
    e_s2 = _grow(e_tatb + kappa)  # tatb - fzc^ >= tatb for fzc^ <= 0; tatb + fzc^ too, for fzc^ > 0
    e_s = max(_grow(_grow(e_fx2 + _grow(e_ta2 + e_tb2)) + e_s2), e_s2)
    sgn = np.sign(Fx)  # 1
    sum_t = ta + tb
    e_sum_t = _grow(e_ta + e_tb)
    fs = fx2 + s
    e_fs = _grow(e_fx2 + e_s)
    d_asinh = sgn * np.arcsinh(wl * fs / (fx2 * sum_t))
    e_z = _grow(_grow(e_wl + e_fs) + _grow(e_fx2 + e_sum_t))
    e_d = _grow(e_z, 2 * ASINH_ULPS)
    if not e_d <= e_max:  # the largest of the chain's bounds (also NaN)
        return None
    return _Chain(wl, c, ta, tatb, sum_t, fs, d_asinh, 1.0 / EA, E_c,
                  e_L, e_x, e_wl, e_ta, e_tatb, e_sum_t, e_fs, e_d)


def point_residual(L0, Fx, Fz, h, v, w, EA):
    """``(r_h, r_v)`` of :func:`solvers.cable.residual` (m) at exact floats L0, Fx, Fz, h, v
    (N, k), w, EA (k,), with radii bounding their rounding errors: ``((r_h, rad_h), (r_v,
    rad_v))``; None outside the range (module docstring)."""
    ch = _chain(L0, Fx, Fz, None, None, None, w, EA, _E_POINT)
    if ch is None:
        return None
    t1 = Fx * L0 * ch.inv_ea
    t2 = Fx * ch.d_asinh / w
    r_h = t1 + t2 - h
    e_t1, e_t2 = _grow(_E1 + _E1), _grow(_grow(ch.e_d))
    # |r_h - r_h^| <= (e_t1 + u (1 + u)) |t1| + (e_t2 + u (1 + u)) |t2| + u |r_h^|
    rad_h = np.abs(t1)
    rad_h *= (e_t1 + U) * _GROW * _SAFE
    rad_h += np.multiply(np.abs(t2, out=t2), (e_t2 + U) * _GROW * _SAFE, out=t2)
    rad_h += np.multiply(np.abs(r_h), U * _SAFE, out=t2)
    rad_h += ETA

    wl, sum_t = ch.wl, ch.sum_t
    A = Fz * L0
    B = 0.5 * wl * L0
    d = A - B
    t3 = d * ch.inv_ea
    g = 2.0 * Fz - wl
    t4 = L0 * g / sum_t
    r_v = t3 + t4 - v
    # E(d) = e1 |A^| + e(B) |B^| + u |d^|, e(B) = grow(e_wl); E(g) = e_wl wl + u |g^|;
    # |r_v - r_v^| <= [inv_ea E(d) + L0 E(g) / sum_t + (e1 + 2u) |t3| + (e_sum_t + 3u) |t4|] GROW + u |r_v^|
    rad_v = np.abs(A)
    rad_v *= _E1
    rad_v += np.multiply(np.abs(B, out=B), _grow(ch.e_wl), out=B)
    rad_v += np.multiply(np.abs(d, out=d), U, out=d)
    rad_v *= ch.inv_ea
    Eg = np.abs(g)
    Eg *= U
    Eg += np.multiply(wl, ch.e_wl, out=g)
    Eg *= L0
    Eg /= sum_t
    rad_v += Eg
    rad_v += np.multiply(np.abs(t3, out=t3), _E1 + 2 * U, out=t3)
    rad_v += np.multiply(np.abs(t4, out=t4), ch.e_sum_t + 3 * U, out=t4)
    rad_v *= _GROW * _SAFE
    rad_v += np.multiply(np.abs(r_v), U * _SAFE, out=t4)
    rad_v += ETA
    return (r_h, rad_h), (r_v, rad_v)


def box_jacobian(L0, Fx, Fz, RL, Rx, Rz, w, EA):
    """Enclosures of :func:`solvers.cable.jacobian` over the box L0 +- RL, Fx +- Rx, Fz +- Rz
    (midpoints exact floats (N, k), radii (N, k) or None for exact L0; w, EA (k,) exact):
    ``((a, b, c), (d, e, f))`` as :class:`~solvers.interval.Ball`, the derivatives of (r_h, r_v)
    by (L0, Fx, Fz); None outside the range (module docstring)."""
    ch = _chain(L0, Fx, Fz, RL, Rx, Rz, w, EA, _E_BOX)
    if ch is None:
        return None
    inv_ea, e_x, e_ta = ch.inv_ea, ch.e_x, ch.e_ta
    absfx = Fx  # sgn = 1
    den = ch.sum_t * ch.tatb  # = tatb * sum_t, bit for bit
    e_den = _grow(ch.e_sum_t + ch.e_tatb)
    q = L0 * ch.fs / den
    e_q = _grow(_grow(ch.e_L + ch.e_fs) + e_den)
    # cross = L0 g' / den, g' = w L0 - 2 Fz: E(g') = e_wl wl + 2 Rz + u |g'^|;
    # E(L0 g') <= [L0 E(g') + (e_L + u) |L0 g'^|] GROW; E(cross) <= [E(L0 g') / den + (e_den + u) |cross^|] GROW
    g = ch.wl - 2.0 * Fz
    Lg = L0 * g
    cross = Lg / den
    E = np.abs(g, out=g)
    E *= U
    E += ch.e_wl * ch.wl
    E += 2.0 * Rz
    E *= L0
    E += np.multiply(np.abs(Lg, out=Lg), ch.e_L + U, out=Lg)
    E /= den
    E += np.multiply(np.abs(cross), (e_den + U) * _GROW, out=Lg)
    E *= _GROW
    l_ea = L0 * inv_ea
    e_lea = _grow(ch.e_L + _E1)
    a = Fx * inv_ea + absfx / ch.ta
    e_a = _grow(_grow(e_x + _E1) + _grow(e_x + e_ta))
    t_d = ch.d_asinh / w
    sum1 = l_ea + t_d
    e_sum1 = _grow(e_lea + _grow(ch.e_d))
    b = sum1 - q
    # E(b) = e_sum1 sum1 + e_q q + u |b^|
    Eb = np.multiply(sum1, e_sum1, out=sum1)
    Eb += np.multiply(q, e_q, out=t_d)
    Eb += U * np.abs(b)
    c = absfx * cross
    # E(Fx cross) <= [Fx E(cross) + (e_x + u) |c^|] GROW
    Ec = np.multiply(Fx, E, out=E)
    Ec += np.multiply(np.abs(c), e_x + U, out=cross)
    Ec *= _GROW * _SAFE
    inv_ta = 1.0 / ch.ta
    p = inv_ea + inv_ta
    e_p = _grow(_E1 + _grow(e_ta))
    d = ch.c * p
    # E(c p) <= [E_c p + (e_p + u) |d^|] GROW
    Ed = np.multiply(ch.E_c, p, out=p)
    Ed += np.multiply(np.abs(d), e_p + U, out=inv_ta)
    Ed *= _GROW * _SAFE
    f = l_ea + q
    e_f = _grow(e_lea + e_q)
    if not max(e_a, e_sum1, e_q, e_f) <= _E_BOX:
        return None
    Eb *= _SAFE
    cb = Ball(c, Ec)
    rel = (1.0 + 2.0 ** -50) * _SAFE  # fl(e m) >= e m (1 - u)
    return ((_positive(a, e_a * rel), Ball(b, Eb), cb),
            (Ball(d, Ed), cb, _positive(f, e_f * rel)))


def _positive(m: np.ndarray, e: float) -> Ball:
    """The ball <m, e m> of positive midpoints m."""
    b = Ball(m, m * e)
    b.pos = True
    return b
