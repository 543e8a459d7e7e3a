"""Interval Krawczyk certificate: a unique root within a small box around a Newton result.

For a box X = [x - r, x + r] and Y ~ J(x)^-1, Krawczyk's operator

    K(X) = x - Y F(x) + (I - Y J(X)) (X - x)

satisfies: K(X) inside the interior of X  =>  F has exactly one root in X. F(x) and J(X) are
enclosed by evaluating the model's own formulas on :class:`Interval` arrays (outward
rounding); the two float matrix products are enclosed with the standard a-priori bound
|fl(A B) - A B| <= gamma_n |A| |B|, gamma_n = n u / (1 - n u). The test is vectorized over rows.
The box radius is ``eps * variable_scale(x)`` per unknown, i.e. the Newton step threshold.
"""

from __future__ import annotations

import numpy as np

from .interval import Interval
from .systems import System

__all__ = ["krawczyk"]

_U = np.finfo(float).eps / 2


def _gamma(n: int) -> float:
    return n * _U / (1 - n * _U)


def _mid_rad(a: Interval) -> tuple[np.ndarray, np.ndarray]:
    """Midpoint and a radius that encloses [lo, hi] around it."""
    m = 0.5 * (a.lo + a.hi)
    r = np.nextafter(np.maximum(a.hi - m, m - a.lo), np.inf)
    return m, r


def krawczyk(system: System, x: np.ndarray, eps: float) -> np.ndarray:
    """Rows of ``x`` (K, n) proven to hold the unique root of ``system`` in their box (K,)."""
    K, n = x.shape
    out = np.zeros(K, dtype=bool)
    finite = np.all(np.isfinite(x), axis=1)
    if not finite.any():
        return out
    idx = np.flatnonzero(finite)
    sys, x = (system.take(idx), x[idx]) if len(idx) < K else (system, x)
    with np.errstate(all="ignore"):
        r = eps * sys.variable_scale(x)
        Jx = sys.jacobian(x)
        ok = np.all(np.isfinite(Jx), axis=(1, 2)) & (np.abs(np.linalg.det(Jx)) > 0)
        Jx[~ok] = np.eye(n)
        Y = np.linalg.inv(Jx)
        absY = np.abs(Y)
        fm, fr = _mid_rad(sys.residual(Interval(x)))
        Jm, Jr = _mid_rad(sys.jacobian(Interval.around(x, r)))
        g = _gamma(n + 2)
        # |Y F(x)| bound
        yf = np.abs(np.einsum("kij,kj->ki", Y, fm)) + np.einsum("kij,kj->ki", absY, fr + g * np.abs(fm))
        # magnitude of I - Y J(X)
        C = np.eye(n)[None] - Y @ Jm
        mag = np.abs(C) + absY @ (Jr + g * np.abs(Jm)) + g
        lhs = (yf + np.einsum("kij,kj->ki", mag, r)) * (1 + 4 * n * _U)
        cert = ok & np.all(lhs < r, axis=1) & np.all(np.isfinite(lhs), axis=1)
    out[idx] = cert
    return out
