"""Interval Krawczyk certificate: a unique root within a small box around a Newton result.

For a box X = [x - r, x + r] and any real matrix Y, Krawczyk's operator

    K(X) = x - Y F(x) + (I - Y J(X)) (X - x)

satisfies: K(X) inside the interior of X  =>  F has exactly one root in X. It is enough that,
componentwise,

    |Y F(x)| + |I - Y J(X)| r  <  r,

where F(x) is enclosed at the point and J(X) over the whole box. The box radius is
``eps * variable_scale(x)`` per unknown, i.e. the Newton step threshold; the box is the exact
real set [x - r, x + r] (a ball needs no rounding of its endpoints).

IK and DK systems (:class:`~solvers.systems.IKSystem`, :class:`~solvers.systems.DKSystem`
with N = pose_dim cables, i.e. 2-1 and 3-1) take a structured path, in chunks of ``CHUNK``
rows on a thread pool:

- F(x) and J(X) come from the model's own formulas (:mod:`solvers.cable`) evaluated in
  midpoint-radius arithmetic (:class:`~solvers.interval.Ball`), which costs a few float
  operations per operation for boxes this small. Only the entries that depend on the
  unknowns are evaluated so: the per-cable catenary derivatives (and, for the DK, the
  pose-dependent geometry); the constant equilibrium coefficients are exact float data.
  Parameters (w, EA, M g) enter as exact reals (1/EA and M g are enclosed, not rounded).
- Y is an approximate inverse of J(x) built from the same block elimination as the Newton
  step (per-cable 2x2 blocks, then a pose_dim x pose_dim system): no LAPACK call per row.
  Its accuracy does not matter for rigour: the test measures C = I - Y Jm.
- With J(X) in <Jm, Jr> and F(x) in <fm, fr>,

      |Y F(x)|       <= |fl(Y fm)| + |Y| (fr + g |fm|)
      |I - Y J(X)| r <= |fl(I - Y Jm)| r / (1 - u) + |Y| (Jr r + g |Jm| r)

  with g = gamma_{n+1} (the a-priori error bound of a floating-point dot product of length
  n, in any summation order, FMA or not). The right-hand side is a sum of products of
  nonnegative floats with fewer than 8000 roundings, so its exact value is below the computed
  one times SAFE = 1 + 2^-40, plus TINY = 1e-200 for underflowing products (valid when
  |Y| and r are below BIG = 1e100, which is checked).

Other systems take the dense path: :class:`~solvers.interval.Interval` evaluation of
``system.residual`` / ``system.jacobian`` and a LAPACK inverse per row.

Rounding-error bounds assume IEEE binary64 in round to nearest with gradual underflow;
:func:`krawczyk` checks that environment and certifies nothing where it does not hold.
"""

from __future__ import annotations

import os
import warnings
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from . import cable
from .interval import Ball, Interval, U, concatenate
from .robot import G
from .systems import DKSystem, IKSystem, System

__all__ = ["krawczyk", "CHUNK"]

#: rows per chunk: the temporaries of a chunk stay in cache (see benchmarks/certify_rate.py)
CHUNK = 2048
SAFE = 1.0 + 2.0 ** -40
TINY = 1e-200
BIG = 1e100
_POOL: ThreadPoolExecutor | None = None


def _pool() -> ThreadPoolExecutor:
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=min(4, os.cpu_count() or 1))
    return _POOL


def _gamma(n: int) -> float:
    """An upper bound of gamma_n = n u / (1 - n u), exact in binary64 (n << 2^26)."""
    return (n + 1) * U


def _fp_environment_ok() -> bool:
    """Round to nearest (ties to even) and gradual underflow, as the bounds assume."""
    one = np.ones(2)
    tiny = np.full(2, 2.0 ** -1070)
    with np.errstate(all="ignore"):
        rn = np.all(one + 1.5 * U == 1.0 + 2 * U) and np.all(one + U == 1.0) \
            and np.all(-one - 1.5 * U == -1.0 - 2 * U) and np.all(-one - U == -1.0)
        sub = tiny * 2.0 ** -3  # flush to zero would give 0
        subnormal = np.all(sub == 2.0 ** -1073) and np.all(sub * 4.0 == 2.0 ** -1071)  # and DAZ
    return bool(rn and subnormal)


def krawczyk(system: System, x: np.ndarray, eps: float, chunk: int = CHUNK,
             threads: bool = True) -> np.ndarray:
    """Rows of ``x`` (K, n) proven to hold the unique root of ``system`` in their box (K,).

    The box of row k is [x_k - r_k, x_k + r_k], r = ``eps * system.variable_scale(x)``.
    Rows with a NaN/inf, or where the test fails, come out False; nothing raises.
    """
    x = np.asarray(x, dtype=float)
    K, n = x.shape
    out = np.zeros(K, dtype=bool)
    if K == 0:
        return out
    if not _fp_environment_ok():
        warnings.warn("floating-point environment is not round-to-nearest with gradual underflow: "
                      "nothing is certified", RuntimeWarning, stacklevel=2)
        return out
    kernel = _structured_kernel(system)
    if kernel is None:
        return _krawczyk_dense(system, x, eps)
    with np.errstate(all="ignore"):
        r = eps * system.variable_scale(x)
    parts = [slice(i, min(i + chunk, K)) for i in range(0, K, chunk)]

    def run(rows: slice) -> None:
        with np.errstate(all="ignore"):  # errstate is thread-local
            out[rows] = kernel(rows, x[rows], r[rows])

    if threads and len(parts) > 1:
        list(_pool().map(run, parts))
    else:
        for rows in parts:
            run(rows)
    return out


# -- the structured path (IK, DK) ------------------------------------------------------------
def _structured_kernel(system: System):
    """A function (rows, x, r) -> certified (k,) for IK/DK systems with N = pose_dim, else None."""
    if isinstance(system, (IKSystem, DKSystem)) and type(system) in (IKSystem, DKSystem) \
            and system.N == system.ph + 1:
        parts = _ik_parts if isinstance(system, IKSystem) else _dk_parts
        return lambda rows, x, r: _test(*parts(system, rows, x, r), r)
    return None


def _material(system, rows) -> tuple[Ball, Ball, Ball]:
    """w, EA (k, 1) as exact point balls and M g (k,) enclosed."""
    return Ball(system.w[rows]), Ball(system.EA[rows]), Ball(system.M[rows]) * G


def _ik_parts(system: IKSystem, rows, x, r):
    """F(x) at the point and the blocks of J(X) over the box for IK rows (see :func:`_test`)."""
    N, ph = system.N, system.ph
    h, v, n = system.h[rows], system.v[rows], system.n[rows]
    w, EA, MG = _material(system, rows)
    L0, Fx, Fz = x[:, :N], x[:, N:2 * N], x[:, 2 * N:]
    rh, rv = cable.residual(Ball(L0), Ball(Fx), Ball(Fz), h, v, w, EA)
    eq_h = (Ball(Fx)[:, None, :] * np.swapaxes(n, 1, 2)).sum(axis=2)  # (k, ph)
    eq_v = Ball(Fz).sum(axis=1) + MG
    (a, b, c), (d, e, f) = cable.jacobian(Ball(L0, r[:, :N]), Ball(Fx, r[:, N:2 * N]),
                                          Ball(Fz, r[:, 2 * N:]), w, EA)
    return (rh, rv, eq_h, eq_v), (a, d), None, np.swapaxes(n, 1, 2), (b, c, e, f)


def _dk_parts(system: DKSystem, rows, x, r):
    """F(x) at the point and the blocks of J(X) over the box for DK rows (see :func:`_test`)."""
    N, ph = system.N, system.ph
    p = ph + 1
    L0 = system.L0[rows]
    w, EA, MG = _material(system, rows)
    Ah, Az = system.robot.horizontal_anchors, system.robot.anchors[:, 2]
    pose, Fx, Fz = x[:, :p], x[:, p:p + N], x[:, p + N:]

    def geometry(rad):
        """h (k, N), n (k, ph, N), v (k, N) over the pose ball of radius ``rad`` (k, p),
        by the formulas of :func:`solvers.systems.geometry`."""
        diff = Ball(pose[:, :ph, None], rad[:, :ph, None]) - Ah.T[None]  # (k, ph, N)
        hb = np.sqrt((diff * diff).sum(axis=1)) if ph > 1 else np.sqrt((diff * diff)[:, 0])
        return hb, diff / hb[:, None, :], Ball(pose[:, ph:], rad[:, ph:]) - Az[None]

    h0, n0, v0 = geometry(np.zeros_like(pose))
    rh, rv = cable.residual(L0, Ball(Fx), Ball(Fz), h0, v0, w, EA)
    eq_h = (Ball(Fx)[:, None, :] * n0).sum(axis=2)
    eq_v = Ball(Fz).sum(axis=1) + MG
    h1, n1, _ = geometry(r[:, :p])
    fxb = Ball(Fx, r[:, p:p + N])
    (_, b, c), (_, e, f) = cable.jacobian(L0, fxb, Ball(Fz, r[:, p + N:]), w, EA)
    E0 = None
    if ph == 2:  # d(sum_i Fx_i n_i)/dB_h = sum_i Fx_i/h_i (I - n_i n_i^T); I - n n^T = [[ny^2, -nx ny], [., nx^2]]
        t = fxb / h1
        nx, ny = n1[:, 0], n1[:, 1]
        dxx, dyy, dxy = ((t * q).sum(axis=1) for q in (ny * ny, nx * nx, -(nx * ny)))
        zero = np.zeros((len(x), 1))
        E0 = concatenate([concatenate([dxx[:, None], dxy[:, None], zero], 1)[:, None],
                          concatenate([dxy[:, None], dyy[:, None], zero], 1)[:, None]], 1)  # (k, ph, p)
    # ph == 1: the derivative is Fx (1 - n^2)/h = 0 exactly: n = +-1 wherever h = |x - A| > 0,
    # which the finite enclosure of n = diff/h proves on the whole box
    return (rh, rv, eq_h, eq_v), None, E0, n1, (b, c, e, f)


def _inv_small(A: np.ndarray) -> np.ndarray:
    """Approximate inverses of (k, m, m) float matrices, m = 2, 3 by the adjugate (no LAPACK)."""
    m = A.shape[-1]
    if m == 2:
        a, b, c, d = A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1]
        adj = np.stack([np.stack([d, -b], 1), np.stack([-c, a], 1)], 1)
        return adj / (a * d - b * c)[:, None, None]
    i1, i2 = np.array([1, 2, 0]), np.array([2, 0, 1])
    cof = A[:, i1[:, None], i1[None, :]] * A[:, i2[:, None], i2[None, :]] \
        - A[:, i1[:, None], i2[None, :]] * A[:, i2[:, None], i1[None, :]]
    det = np.sum(A[:, 0, :] * cof[:, 0, :], axis=1)
    return np.swapaxes(cof, 1, 2) / det[:, None, None]


def _solve_small(A: Ball, g: Ball) -> Ball:
    """An enclosure of {A^-1 g} for every matrix in A (k, p, p) and vector in g (k, p), by
    Cramer's rule; a determinant enclosure that contains 0 gives an infinite radius."""
    p = A.shape[-1]
    if p == 2:
        a, b, c, d = A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1]
        det = a * d - b * c
        return concatenate([((d * g[:, 0] - b * g[:, 1]) / det)[:, None],
                            ((a * g[:, 1] - c * g[:, 0]) / det)[:, None]], 1)
    if p == 3:
        i1, i2 = np.array([1, 2, 0]), np.array([2, 0, 1])
        cof = A[:, i1[:, None], i1[None, :]] * A[:, i2[:, None], i2[None, :]] \
            - A[:, i1[:, None], i2[None, :]] * A[:, i2[:, None], i1[None, :]]  # cofactors
        det = (A[:, 0, :] * cof[:, 0, :]).sum(axis=1)
        return (cof * g[:, :, None]).sum(axis=1) / det[:, None]  # adj = cof^T
    raise ValueError(f"no structured solve for pose_dim {p}")


def _test(F, head, E0, Nx, cat, r) -> np.ndarray:
    """Interval Newton: N(X) = x - J(X)^-1 F(x) inside the interior of X.

    If every matrix A in the enclosure J(X) is nonsingular and an enclosure z of
    {A^-1 F(x)} satisfies |mid z| + rad z < r, then F has exactly one root in X: the mean-value
    slope S(y) = int_0^1 J(x + t (y - x)) dt lies in J(X), y -> x - S(y)^-1 F(x) maps X into
    N(X) inside X (Brouwer: a root), and S(y1, y2) in J(X) nonsingular excludes a second root.

    z is the block elimination of the Newton step (as in IKSystem/DKSystem.newton_step)
    evaluated in ball arithmetic, so it encloses A^-1 F(x) for every A in J(X); the
    divisions by the per-cable 2x2 determinants and by the pose_dim x pose_dim Schur
    determinant succeed only if those enclosures exclude 0, which proves every A nonsingular
    (det A = +-prod det(B_i) det(Schur)).

    Layout: rows [r_h (N), r_v (N), equilibrium (ph horizontal, 1 vertical)], columns
    [head (IK: L0 (N), DK: pose (p)), Fx (N), Fz (N)]. F = (rh, rv, eq_h, eq_v) balls;
    ``head`` = (a, d) diagonal head blocks (IK) or None (DK: -n_i and -e_z); E0 (k, p, p) the
    equilibrium x head block or None (0); Nx (k, ph, N) equilibrium x Fx (the vertical row has
    1 in the Fz columns); cat = (b, c, e, f) the catenary balls d(r_h, r_v)/d(Fx, Fz) (k, N).
    """
    gh, gv, ge, gs = F
    b, c, e, f = cat
    # Precondition each cable's rows by the float inverse Mi of its midpoint block [b c; e f]
    # (and below the Schur complement by the inverse of its midpoint): the solution set is
    # unchanged, and the balls to eliminate are near the identity, so the elimination does
    # not amplify their radii by the cancellation of nearly singular blocks (taut cables).
    dm = b.m * f.m - c.m * e.m
    Pm, Qm, Rm, Sm = f.m / dm, -c.m / dm, -e.m / dm, b.m / dm
    b, c, e, f = b * Pm + e * Qm, c * Pm + f * Qm, b * Rm + e * Sm, c * Rm + f * Sm
    gh, gv = gh * Pm + gv * Qm, gh * Rm + gv * Sm
    det = b * f - c * e
    P, Q, R, S = f / det, -c / det, -e / det, b / det  # [b c; e f]^-1
    al, ga = P * gh + Q * gv, R * gh + S * gv  # (k, N)
    # per cable: (zx, zz) = (al, ga) + G zH with G = -[b c; e f]^-1 Mi (Hh, Hv); stored (k, p, N)
    if head is not None:  # IK: (Hh, Hv)_i = (a_i, d_i) e_i: G_i = (beta_i, eta_i) e_i
        a, d = head
        a, d = a * Pm + d * Qm, a * Rm + d * Sm
        be, et = -(P * a + Q * d), -(R * a + S * d)
        A_h, A_v = Nx * be[:, None, :], et[:, None, :]  # equilibrium rows of the Schur complement
    else:  # DK: (Hh, Hv)_i = ((-n_i, 0), (0, -1)): Mi (Hh, Hv)_i = -((Pm n_i, Qm), (Rm n_i, Sm))
        Hh = concatenate([Nx * Pm[:, None, :], Qm[:, None, :]], 1)
        Hv = concatenate([Nx * Rm[:, None, :], Sm[:, None, :]], 1)
        Gx = Hh * P[:, None, :] + Hv * Q[:, None, :]
        Gz = Hh * R[:, None, :] + Hv * S[:, None, :]
        A_h = (Nx[:, :, None, :] * Gx[:, None, :, :]).sum(axis=3)  # (k, ph, p)
        A_v = Gz.sum(axis=2)[:, None, :]
    if E0 is not None:
        A_h = A_h + E0
    A = concatenate([A_h, A_v], 1)  # (k, p, p)
    rhs = concatenate([ge - (Nx * al[:, None, :]).sum(axis=2), (gs - ga.sum(axis=1))[:, None]], 1)
    W = _inv_small(A.m)[:, :, :, None]
    A = (W * A[:, None, :, :]).sum(axis=2)
    rhs = (W[..., 0] * rhs[:, None, :]).sum(axis=2)
    zH = _solve_small(A, rhs)  # the Newton step is -z
    if head is not None:
        zx, zz = al + be * zH, ga + et * zH
    else:
        zx = al + (Gx * zH[:, :, None]).sum(axis=1)
        zz = ga + (Gz * zH[:, :, None]).sum(axis=1)
    z = concatenate([zH, zx, zz], 1)
    T = np.abs(z.m)
    T += np.broadcast_to(z.r, T.shape)
    T *= SAFE
    return np.all(T < r, axis=1)


# -- the dense path (any system) -----------------------------------------------------------
def _mid_rad(a: Interval) -> tuple[np.ndarray, np.ndarray]:
    """Midpoint and a radius that encloses [lo, hi] around it."""
    m = 0.5 * (a.lo + a.hi)
    r = np.nextafter(np.maximum(a.hi - m, m - a.lo), np.inf)
    return m, r


def _krawczyk_dense(system: System, x: np.ndarray, eps: float) -> np.ndarray:
    """The Krawczyk test through Interval evaluations of ``system.residual`` / ``jacobian``."""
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
        yf = np.abs(np.einsum("kij,kj->ki", Y, fm)) + np.einsum("kij,kj->ki", absY, fr + g * np.abs(fm))
        C = np.eye(n)[None] - Y @ Jm
        mag = np.abs(C) + absY @ (Jr + g * np.abs(Jm)) + g
        lhs = (yf + np.einsum("kij,kj->ki", mag, r)) * SAFE + TINY
        cert = ok & np.all(lhs < r, axis=1) & (np.max(absY, axis=(1, 2)) < BIG)
    out[idx] = cert
    return out
