"""Irvine's elastic catenary for one cable, vectorized, with its analytic Jacobian.

Frame: the vertical plane through the winch point A and the platform point B. ``h`` (m) is
the horizontal distance from A to B, ``v`` (m) is z_B - z_A. Unknowns per cable: ``L0`` (m,
unstretched length), ``Fx`` (N, horizontal force exerted on the cable at B, pointing away
from A, > 0 for a physical cable), ``Fz`` (N, vertical force at B, up positive).
``w = mu * g`` (N/m) is the weight per unit length, ``EA`` (N) the axial stiffness.

    h = Fx L0/EA + Fx/w (asinh(Fz/Fx) - asinh((Fz - w L0)/Fx))
    v = Fz L0/EA - w L0^2/(2 EA) + (T_B - T_A)/w

Every formula is written in a cancellation-free form, so it stays accurate in the rigid
limit (w -> 0, EA -> inf), for Fx -> 0, for tiny loads and for cables hundreds of metres long:
with c = Fz - w L0 and s = T_A T_B - Fz c (>= Fx^2, computed without cancellation),

    T_B - T_A                 = w L0 (2 Fz - w L0) / (T_A + T_B)
    asinh(a) - asinh(b)       = sign(Fx) asinh(w L0 (Fx^2 + s) / (Fx^2 (T_A + T_B)))

(the second is the identity asinh(a) - asinh(b) = asinh(a sqrt(1+b^2) - b sqrt(1+a^2))).

All functions take numpy arrays (broadcast together) and also :class:`solvers.interval.Interval`
arrays, so the certificate evaluates exactly these formulas with outward rounding.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "residual",
    "jacobian",
    "residual_and_jacobian",
    "tensions",
    "lowest_point",
    "shape",
    "rigid_leg",
]


def _where(cond, a, b):
    """``np.where`` that also selects between intervals (which own a ``where`` method)."""
    if hasattr(a, "where"):
        return a.where(cond, b)
    return np.where(cond, a, b)


def _mid(x):
    return x.mid() if hasattr(x, "mid") else x


# Python floats take math.sqrt in _evaluate (correctly rounded like np.sqrt, and stays a Python
# float); arcsinh stays numpy's (math.asinh rounds differently), converted back to a Python
# float. Every other type (arrays, intervals, balls) goes through the numpy ufuncs.
def _arcsinh(x):
    return float(np.arcsinh(x)) if type(x) is float else np.arcsinh(x)


def _sign(x):
    if type(x) is float:  # np.sign's values: +-1, 0.0 for +-0, NaN for NaN
        return 1.0 if x > 0.0 else -1.0 if x < 0.0 else 0.0 if x == 0.0 else x
    return np.sign(x)


def residual(L0, Fx, Fz, h, v, w, EA):
    """Catenary residuals ``(r_h, r_v)`` in metres: model(L0, Fx, Fz) minus (h, v)."""
    return _evaluate(L0, Fx, Fz, h, v, w, EA, jacobian=False)[0]


def jacobian(L0, Fx, Fz, w, EA):
    """Partial derivatives of ``(r_h, r_v)`` with respect to ``(L0, Fx, Fz)``.

    Returns a tuple ``((dh_dL0, dh_dFx, dh_dFz), (dv_dL0, dv_dFx, dv_dFz))`` of arrays.
    ``dr/dh = -1`` and ``dr/dv = -1`` are left to the caller.
    """
    return _evaluate(L0, Fx, Fz, 0.0, 0.0, w, EA, jacobian=True, residual=False)[1]


def residual_and_jacobian(L0, Fx, Fz, h, v, w, EA):
    """``(residual(...), jacobian(...))`` sharing their sub-expressions (one Newton step's work)."""
    return _evaluate(L0, Fx, Fz, h, v, w, EA, jacobian=True)


def _evaluate(L0, Fx, Fz, h, v, w, EA, jacobian: bool, residual: bool = True):
    """The model's formulas, for numpy arrays (broadcast together), intervals, balls and
    Python floats (which may raise ZeroDivisionError where arrays give inf/NaN).

    Shared sub-expressions: w L0, c, T_A, T_B, T_A T_B, s = T_A T_B - Fz c (stable), Fx^2."""
    wl = w * L0
    c = Fz - wl
    floats = type(c) is float and type(Fx) is float  # Python floats: so is every term below
    sqrt = math.sqrt if floats else np.sqrt
    fx2 = Fx * Fx
    fz2 = Fz * Fz
    ta2 = fx2 + c * c
    tb = sqrt(fx2 + fz2)
    ta = sqrt(ta2)
    fzc = Fz * c
    tatb = ta * tb
    # For Fz c > 0, T_A T_B - Fz c cancels; (T_A T_B)^2 - (Fz c)^2 = Fx^2 (Fx^2 + c^2 + Fz^2).
    if floats:  # only the branch taken
        s = fx2 * (ta2 + fz2) / (tatb + fzc) if fzc > 0 else tatb - fzc
        sgn = _sign(Fx)
    else:
        s = _where(_mid(fzc) > 0, fx2 * (ta2 + fz2) / (tatb + fzc), tatb - fzc)
        sgn = _sign(_mid(Fx))
    sum_t = ta + tb
    fs = fx2 + s
    d_asinh = sgn * _arcsinh(wl * fs / (fx2 * sum_t))  # asinh(Fz/Fx) - asinh(c/Fx)
    inv_ea = 1.0 / EA
    r_h = r_v = None
    if residual:
        r_h = Fx * L0 * inv_ea + Fx * d_asinh / w - h
        r_v = (Fz * L0 - 0.5 * wl * L0) * inv_ea + L0 * (2.0 * Fz - wl) / sum_t - v
    if not jacobian:
        return (r_h, r_v), None
    absfx = Fx * sgn
    q = L0 * fs / (sum_t * tatb)  # (Fz/T_B - c/T_A)/w, without cancellation
    cross = L0 * (wl - 2.0 * Fz) / (tatb * sum_t)  # (1/T_B - 1/T_A)/w
    l_ea = L0 * inv_ea
    jac = (
        (Fx * inv_ea + absfx / ta, l_ea + d_asinh / w - sgn * q, absfx * cross),
        (c * (inv_ea + 1.0 / ta), Fx * cross, l_ea + q),
    )
    return (r_h, r_v), jac


def tensions(L0, Fx, Fz, w):
    """Cable tensions (N) at B and at A: ``(T_B, T_A)``."""
    c = Fz - w * L0
    return np.hypot(Fx, Fz), np.hypot(Fx, c)


def lowest_point(L0, Fx, Fz, w, EA):
    """Lowest point of the cable relative to B: ``(dh, dz)`` in metres.

    ``dh`` is the horizontal distance from A to the lowest point and ``dz`` its altitude
    minus z_B: ``dz < 0`` exactly when Fz > 0 (the cable dips below B). When Fz <= 0 the
    lowest point is B itself (dz = 0); when Fz >= w L0 the cable rises all the way and the
    lowest point is A.
    """
    L0, Fx, Fz = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (L0, Fx, Fz)))
    s_low = np.clip(L0 - np.clip(Fz, 0.0, None) / w, 0.0, L0)  # arc coordinate from A
    x_low, z_low = _point_at(s_low, L0, Fx, Fz, w, EA)
    x_b, z_b = _point_at(L0, L0, Fx, Fz, w, EA)
    return x_low, z_low - z_b


def _point_at(s, L0, Fx, Fz, w, EA):
    """Position (horizontal, vertical) relative to A of the unstretched arc coordinate s."""
    c = Fz - w * L0  # vertical force at A
    vs = c + w * s
    ta = np.hypot(Fx, c)
    ts = np.hypot(Fx, vs)
    x = Fx * s / EA + Fx / w * (np.arcsinh(vs / Fx) - np.arcsinh(c / Fx))
    # (ts - ta)/w = s (vs + c)/(ts + ta): no cancellation for small w
    z = (c * s + 0.5 * w * s * s) / EA + s * (vs + c) / (ts + ta)
    return x, z


def shape(L0, Fx, Fz, w, EA, n: int = 200):
    """Sampled cable profile from A to B: arrays ``(x, z)`` of shape ``(..., n)`` in metres."""
    L0, Fx, Fz = (np.asarray(a, dtype=float)[..., None] for a in (L0, Fx, Fz))
    s = L0 * np.linspace(0.0, 1.0, n)
    return _point_at(s, L0, Fx, Fz, w, EA)


def rigid_leg(L0, Fx, Fz):
    """Rigid-limit model (E -> inf, mu -> 0): ``(h, v) = L0 (Fx, Fz) / |F|``."""
    t = np.hypot(Fx, Fz)
    return L0 * Fx / t, L0 * Fz / t
