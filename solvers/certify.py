"""Interval Krawczyk certificate: a unique root within a small box around a Newton result.

For a box X = [x - r, x + r] and any real matrix Y, Krawczyk's operator

    K(X) = x - Y F(x) + (I - Y J(X)) (X - x)

satisfies: K(X) inside the interior of X  =>  F has exactly one root in X (and Y and every
J(y), y in X, are nonsingular). It is enough that, componentwise,

    |Y F(x)| + |I - Y J(X)| r  <  r,

with F(x) enclosed at the point and J(X) enclosing J(y) for every y in X. The box radius is
``eps * variable_scale(x)`` per unknown, i.e. the Newton step threshold; the box is exactly the
real set [x - r, x + r] (a ball <x, r> needs no rounding of its endpoints).

IK and DK systems (:class:`~solvers.systems.IKSystem`, :class:`~solvers.systems.DKSystem` with
N = pose_dim cables: 2-1 and 3-1) take a structured path, in chunks of ``CHUNK`` rows on a
thread pool:

- F(x) and J(X) are the model's own formulas (:mod:`solvers.cable`, and the geometry and
  equilibrium of :mod:`solvers.systems`) evaluated in midpoint-radius arithmetic
  (:class:`~solvers.interval.Ball`): a few float operations per operation, no min/max of
  four products, no ``nextafter``. Only the nonzero blocks of J are evaluated: the per-cable
  catenary derivatives and, for the DK, the pose-dependent geometry; the other entries are
  exact (0, +-1, and the IK's horizontal unit vectors, which are float data of the system).
  The data w, EA and M enter as exact reals: 1/EA and M g are enclosed, not rounded. A finite
  enclosure of J(X) also proves F smooth on X (every denominator of the formulas, e.g. Fx^2,
  T_A, T_B and the DK's h, is bounded away from 0 on X, so sign(Fx) is constant there).
- Y is an approximate inverse of J(x) by the block elimination of the Newton step (per-cable
  2x2 blocks, then the pose_dim x pose_dim Schur system by the adjugate): no LAPACK call per
  row. Its accuracy is not trusted: the test measures I - Y Jm.
- With J(X) in <Jm, Jr> and F(x) in <fm, fr> (balls), and Y the float matrix,

      |Y F(x)|       <= |fl(Y fm)| + |Y| (fr + g |fm|)
      |I - Y J(X)| r <= |fl(I - Y Jm)| r / (1 - u) + |Y| ((Jr + g |Jm|) r)

  where g = (n + 2) u >= gamma_{n+1} bounds the error of a floating-point dot product of
  length n in any summation order, with or without FMA (the products are numpy matmuls). The
  right-hand side is a sum of products of nonnegative floats with fewer than 8000 roundings
  (1/(1 - u) included), so its exact value is below the computed one times SAFE = 1 + 2^-40,
  plus TINY = 1e-200 for products that underflow (each off by <= 2^-1075, times at most
  |Y| r < BIG^2: |Y| and r below BIG = 1e50 are checked).

Other systems take the dense path: :class:`~solvers.interval.Interval` evaluations of
``system.residual`` / ``system.jacobian`` and a LAPACK inverse per row.

All bounds assume IEEE binary64 in round to nearest with gradual underflow;
:func:`krawczyk` checks that environment and certifies nothing where it does not hold.
"""

from __future__ import annotations

import os
import threading
import warnings
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from . import cable
from .interval import Ball, Interval, U
from .robot import G
from .systems import DKSystem, IKSystem, System

__all__ = ["krawczyk", "enclosures", "CHUNK"]

#: rows per chunk: the Ball temporaries (chunk x N floats) stay in cache
CHUNK = 2048
SAFE = 1.0 + 2.0 ** -40
TINY = 1e-200
BIG = 1e50
_POOL: ThreadPoolExecutor | None = None
_TLS = threading.local()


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
    parts = _structured_parts(system)
    if parts is None:
        return _krawczyk_dense(system, x, eps)
    with np.errstate(all="ignore"):
        r = eps * system.variable_scale(x)

    def run(rows: slice) -> None:
        with np.errstate(all="ignore"):  # errstate is thread-local
            out[rows] = _test(*parts(system, rows, x[rows], r[rows]), r[rows])

    chunks = [slice(i, min(i + chunk, K)) for i in range(0, K, chunk)]
    if threads and len(chunks) > 1:
        list(_pool().map(run, chunks))
    else:
        for rows in chunks:
            run(rows)
    return out


# -- the structured path (IK, DK) ------------------------------------------------------------
def _structured_parts(system: System):
    """The evaluation of F(x), J(X) for IK/DK systems with N = pose_dim cables, else None."""
    if type(system) in (IKSystem, DKSystem) and system.N == system.ph + 1:
        return _ik_parts if type(system) is IKSystem else _dk_parts
    return None


def _material(system, rows) -> tuple[Ball, Ball, Ball]:
    """w, EA (k, N) as exact balls and M g (k,) enclosed. The per-cable copies of w and EA
    are contiguous: numpy's loops are several times slower on a broadcast (k, 1) operand."""
    N = system.N
    return (Ball(np.repeat(system.w[rows], N, axis=1)), Ball(np.repeat(system.EA[rows], N, axis=1)),
            Ball(system.M[rows]) * G)


def _cols(x, a, b):
    """Contiguous copy of columns a:b (strided (k, N) views make numpy loop over N)."""
    return np.ascontiguousarray(x[:, a:b])


def _dot_exact(x: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """sum_i x_i n_ij for exact floats x (k, N), n (k, N, ph): midpoints and radii (k, ph),
    gamma_N sum_i |x_i n_ij| (+ N <= 7 underflow errors of 2^-1075), any summation order."""
    p = x[:, :, None] * n
    m = p[:, 0].copy()
    a = np.abs(p)
    r = a[:, 0].copy()
    for i in range(1, x.shape[1]):
        m += p[:, i]
        r += a[:, i]
    r *= _gamma(x.shape[1] + 1) * (1.0 + 2.0 ** -40)
    r += 2.0 ** -1071
    return m, r


def _ik_parts(system: IKSystem, rows, x, r, point: bool = True):
    """F(x) at the point (``point``; else over the box) and the nonzero blocks of J(X) over
    the box, for IK rows: see :func:`_test`."""
    N, ph = system.N, system.ph
    p = N
    i = np.arange(N)
    h, v = system.h[rows], system.v[rows]
    nT = np.swapaxes(system.n[rows], 1, 2)  # (k, ph, N)
    w, EA, MG = _material(system, rows)
    L0, Fx, Fz = _cols(x, 0, N), _cols(x, N, 2 * N), _cols(x, 2 * N, 3 * N)
    box = Ball(L0, _cols(r, 0, N)), Ball(Fx, _cols(r, N, 2 * N)), Ball(Fz, _cols(r, 2 * N, 3 * N))
    if point:
        rh, rv = cable.residual(Ball(L0), Ball(Fx), Ball(Fz), h, v, w, EA)
        eq_m, eq_r = _dot_exact(Fx, system.n[rows])  # sum_i Fx_i n_i (k, ph)
        eq_h = Ball(eq_m, eq_r)
    else:
        rh, rv = cable.residual(*box, h, v, w, EA)
        eq_h = (box[1][:, None, :] * nT).sum(axis=2)
    eq_v = (box[2] if not point else Ball(Fz)).sum(axis=1) + MG
    fm = np.concatenate([rh.m, rv.m, eq_h.m, eq_v.m[:, None]], axis=1)
    fr = np.concatenate([rh.rad(), rv.rad(), eq_h.rad(), eq_v.rad()[:, None]], axis=1)
    (a, b, c), (d, e, f) = cable.jacobian(*box, w, EA)
    entries = [(i, p + i, b), (i, p + N + i, c), (N + i, p + i, e), (N + i, p + N + i, f),
               (i, i, a), (N + i, i, d),
               ((2 * N + np.arange(ph))[:, None], (p + i)[None, :], nT),  # sum_i Fx_i n_i
               (2 * N + ph, p + N + i, 1.0)]  # sum_i Fz_i + M g
    return fm, fr, entries, ("ik", b.m, c.m, e.m, f.m, nT)


def _dk_parts(system: DKSystem, rows, x, r, point: bool = True):
    """F(x) at the point (``point``; else over the box) and the nonzero blocks of J(X) over
    the box, for DK rows: see :func:`_test`."""
    N, ph = system.N, system.ph
    p = ph + 1
    i = np.arange(N)
    L0 = system.L0[rows]
    w, EA, MG = _material(system, rows)
    Ah, Az = system.robot.horizontal_anchors, system.robot.anchors[:, 2]
    pose, Fx, Fz = x[:, :p], _cols(x, p, p + N), _cols(x, p + N, p + 2 * N)

    def geometry(rad):
        """h (k, N), n (k, ph, N), v (k, N) over the pose ball of radius ``rad`` (k, p) or the
        point (None), by the formulas of :func:`solvers.systems.geometry`."""
        diff = Ball(pose[:, :ph, None], None if rad is None else rad[:, :ph, None]) - Ah.T[None]
        sq = diff * diff
        hb = np.sqrt(sq.sum(axis=1) if ph > 1 else sq[:, 0])
        vb = Ball(pose[:, ph:], None if rad is None else rad[:, ph:]) - Az[None]
        return hb, diff / hb[:, None, :], vb

    fxb, fzb = Ball(Fx, _cols(r, p, p + N)), Ball(Fz, _cols(r, p + N, p + 2 * N))
    h1, n1, v1 = geometry(r[:, :p])
    if point:
        h0, n0, v0 = geometry(None)
        rh, rv = cable.residual(L0, Ball(Fx), Ball(Fz), h0, v0, w, EA)
        eq_h = (n0 * Fx[:, None, :]).sum(axis=2)
        eq_v = Ball(Fz).sum(axis=1) + MG
    else:
        rh, rv = cable.residual(L0, fxb, fzb, h1, v1, w, EA)
        eq_h = (n1 * fxb[:, None, :]).sum(axis=2)
        eq_v = fzb.sum(axis=1) + MG
    fm = np.concatenate([rh.m, rv.m, eq_h.m, eq_v.m[:, None]], axis=1)
    fr = np.concatenate([rh.rad(), rv.rad(), eq_h.rad(), eq_v.rad()[:, None]], axis=1)
    (_, b, c), (_, e, f) = cable.jacobian(L0, fxb, fzb, w, EA)
    ks = np.arange(ph)
    entries = [(i, p + i, b), (i, p + N + i, c), (N + i, p + i, e), (N + i, p + N + i, f),
               (i[:, None], ks[None, :], Ball(-np.swapaxes(n1.m, 1, 2), np.swapaxes(n1.r, 1, 2))),  # -dh/dB_h
               (N + i, ph, -1.0),  # -dv/dz
               ((2 * N + ks)[:, None], (p + i)[None, :], n1),  # sum_i Fx_i n_i
               (2 * N + ph, p + N + i, 1.0)]  # sum_i Fz_i + M g
    if ph == 2:
        # d(sum_i Fx_i n_i)/dB_h = sum_i Fx_i/h_i (I - n_i n_i^T), I - n n^T = [[ny^2, -nx ny], [., nx^2]]
        t = fxb / h1
        nx, ny = n1[:, 0], n1[:, 1]
        xx, xy, yy = ((t * q).sum(axis=1) for q in (ny * ny, -(nx * ny), nx * nx))
        entries += [(2 * N, 0, xx), (2 * N, 1, xy), (2 * N + 1, 0, xy), (2 * N + 1, 1, yy)]
    # ph == 1: that derivative is Fx (1 - n^2)/h = 0 exactly, as n = +-1 wherever h = |x - A| > 0,
    # which the finite enclosure of n = diff/h proves on the whole box
    return fm, fr, entries, ("dk", b.m, c.m, e.m, f.m, n1.m)


def _inv_small(A: np.ndarray) -> np.ndarray:
    """Approximate inverses of (k, m, m) float matrices, m = 2, 3, by the adjugate."""
    if A.shape[-1] == 2:
        a, b, c, d = A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1]
        adj = np.stack([d, -b, -c, a], axis=1).reshape(-1, 2, 2)
        return adj / (a * d - b * c)[:, None, None]
    i1, i2 = np.array([1, 2, 0]), np.array([2, 0, 1])
    cof = A[:, i1[:, None], i1[None, :]] * A[:, i2[:, None], i2[None, :]] \
        - A[:, i1[:, None], i2[None, :]] * A[:, i2[:, None], i1[None, :]]
    det = A[:, 0, 0] * cof[:, 0, 0] + A[:, 0, 1] * cof[:, 0, 1] + A[:, 0, 2] * cof[:, 0, 2]
    return np.swapaxes(cof, 1, 2) / det[:, None, None]


def _matvec(A: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.matmul(A, v[..., None])[..., 0]


def _workspace(kind: str, k: int, n: int) -> tuple[np.ndarray, ...]:
    """Per-thread (k, n, n) buffers Jm, Jr, Y, C reused across chunks (fresh multi-MB arrays
    per chunk cost a page fault per 4 kB). Jm and Jr keep the zero pattern of ``kind``."""
    spaces = _TLS.__dict__.setdefault("spaces", {})
    ws = spaces.get(kind)
    if ws is None or len(ws[0]) < k or ws[0].shape[1] != n:
        cap = max(k, CHUNK)
        ws = (np.zeros((cap, n, n)), np.zeros((cap, n, n)), np.empty((cap, n, n)), np.empty((cap, n, n)))
        spaces[kind] = ws
    return tuple(buf[:k] for buf in ws)


def _fill(Jm: np.ndarray, Jr: np.ndarray, entries) -> None:
    """Write the nonzero blocks (rows, cols, Ball or exact float) into Jm and Jr (which
    must be zero where no block has a radius)."""
    for rows, cols, q in entries:
        if isinstance(q, Ball):
            Jm[:, rows, cols] = q.m
            if q.r is not None:
                Jr[:, rows, cols] = q.r
        else:
            Jm[:, rows, cols] = q


def enclosures(system: System, x: np.ndarray, r: np.ndarray, point: bool = False):
    """Enclosures of F and J over the boxes [x - r, x + r] (F at x if ``point``) for IK/DK
    systems: (Fm, Fr) (K, n) and (Jm, Jr) (K, n, n), midpoints and radii (for tests)."""
    parts = _structured_parts(system)
    if parts is None:
        raise TypeError(f"no structured evaluation for {type(system).__name__}")
    with np.errstate(all="ignore"):
        fm, fr, entries, _ = parts(system, slice(None), np.asarray(x, float), np.asarray(r, float), point)
    K, n = fm.shape
    Jm, Jr = np.zeros((K, n, n)), np.zeros((K, n, n))
    _fill(Jm, Jr, entries)
    return (fm, fr), (Jm, Jr)


def _test(fm, fr, entries, blocks, r) -> np.ndarray:
    """The Krawczyk test |Y F(x)| + |I - Y J(X)| r < r (module docstring) for one chunk.

    F(x) in <fm, fr> (k, n), rows [r_h (N), r_v (N), equilibrium (ph horizontal, 1 vertical)];
    unknowns [head (IK: L0 (N), DK: pose (p)), Fx (N), Fz (N)]; ``entries``: the nonzero
    blocks of J(X) as (rows, cols, Ball or exact float); ``blocks`` = (kind, b, c, e, f, nT):
    the midpoints of d(r_h, r_v)/d(Fx, Fz) (k, N) and of the horizontal equilibrium rows in
    the Fx columns (k, ph, N), for the approximate inverse.

    The block elimination is not pivoted: a nearly singular per-cable block (a taut,
    nearly inextensible cable) can make its Y inaccurate although J is well conditioned.
    Rows that fail with a large |I - Y Jm| r are tried again with Y from LAPACK.
    """
    kind, b, c, e, f, nT = blocks
    k, n = fm.shape
    N = b.shape[1]
    p = n - 2 * N
    g = _gamma(n + 1)
    Jm, Jr, Y, C = _workspace(kind, k, n)
    _fill(Jm, Jr, entries)
    _approx_inverse(Y, kind, Jm, b, c, e, f, nT, N, p)
    # w = fr + g |fm| + (Jr + g |Jm|) r: all but the preconditioner's share
    np.abs(Jm, out=C)
    C *= g
    C += Jr
    w = _matvec(C, r)
    w += fr
    t = np.abs(fm)
    t *= g
    w += t
    ok, c_share = _bound(Y, Jm, C, fm, w, r)
    retry = ~ok & ~(c_share <= 1e-6)  # also a NaN: e.g. an exactly singular 2x2 block
    if retry.any():
        idx = np.flatnonzero(retry)
        Yl = _lapack_inverse(Jm[idx])
        ok[idx], _ = _bound(Yl, Jm[idx], np.empty_like(Yl), fm[idx], w[idx], r[idx])
    return ok


def _bound(Y, Jm, C, fm, w, r) -> tuple[np.ndarray, np.ndarray]:
    """T = |fl(Y fm)| + |fl(Y Jm - I)| r + |Y| w, the test T SAFE + TINY < r (k,), and the
    largest share max_i (|fl(Y Jm - I)| r)_i / r_i of the preconditioner's inaccuracy.
    Overwrites ``Y`` with |Y| and ``C`` (k, n, n)."""
    k, n = fm.shape
    T = np.abs(_matvec(Y, fm))  # |fl(Y fm)|
    np.matmul(Y, Jm, out=C)
    C.reshape(k, n * n)[:, ::n + 1] -= 1.0  # fl(Y Jm - I) (C is contiguous)
    np.abs(C, out=C)
    Cr = _matvec(C, r)  # |fl(I - Y Jm)| r
    T += Cr
    np.abs(Y, out=Y)
    T += _matvec(Y, w)  # |Y| (fr + g |fm| + (Jr + g |Jm|) r)
    T *= SAFE
    T += TINY
    ok = np.all(T < r, axis=1)
    big = max(np.max(Y), np.max(r))
    if not big < BIG:  # also NaN
        ok &= (np.max(Y.reshape(k, -1), axis=1) < BIG) & (np.max(r, axis=1) < BIG)
    Cr /= r
    return ok, np.max(Cr, axis=1)


def _lapack_inverse(A: np.ndarray) -> np.ndarray:
    """Inverses by LU with partial pivoting; singular or non-finite rows give NaN."""
    good = np.all(np.isfinite(A), axis=(1, 2))
    A = np.where(good[:, None, None], A, np.eye(A.shape[-1]))
    try:
        Y = np.linalg.inv(A)
    except np.linalg.LinAlgError:
        Y = np.full(A.shape, np.nan)
        for j in range(len(A)):
            try:
                Y[j] = np.linalg.inv(A[j])
            except np.linalg.LinAlgError:
                pass
    Y[~good] = np.nan
    return Y


def _approx_inverse(Y, kind, Jm, b, c, e, f, nT, N, p) -> None:
    """Y ~ J(x)^-1 (k, n, n) by block elimination of the midpoint Jacobian ``Jm``, into ``Y``
    (any Y keeps the test rigorous; its accuracy only decides whether the test passes).

    J z = g: per cable [b c; e f] (zx, zz) = (gh, gv) - (Hh, Hv) zH, i.e. (zx, zz) =
    [P Q; R S] (gh, gv) + (Gx, Gz) zH; the equilibrium rows then give the Schur system
    A zH = ge - Mh gh - Mv gv, A = E0 + [nT; 0] Gx + [0; 1^T] Gz (p x p, by the adjugate):
    zH = W (ge - [Mh Mv] (gh, gv)) with W = A^-1, Mh = [nT P; R^T], Mv = [nT Q; S^T].
    """
    k = len(Y)
    ph = p - 1
    n = p + 2 * N
    i = np.arange(N)
    idet = 1.0 / (b * f - c * e)
    P, Q, R, S = f * idet, -c * idet, -e * idet, b * idet
    A = np.empty((k, p, p))
    if kind == "ik":  # Hh = diag(a), Hv = diag(d): G = diag(beta), diag(eta)
        a, d = Jm[:, i, i], Jm[:, N + i, i]
        be, et = -(P * a + Q * d), -(R * a + S * d)
        A[:, :ph] = nT * be[:, None, :]
        A[:, ph] = et
    else:  # Hh_i = (-n_i, 0), Hv_i = (0, -1): G_i = (P n_i, Q), (R n_i, S), stored (k, N, p)
        Gx, Gz = np.empty((k, N, p)), np.empty((k, N, p))
        Gx[:, :, :ph] = np.swapaxes(nT, 1, 2) * P[..., None]
        Gx[:, :, ph] = Q
        Gz[:, :, :ph] = np.swapaxes(nT, 1, 2) * R[..., None]
        Gz[:, :, ph] = S
        A[:, :ph] = nT @ Gx + Jm[:, 2 * N:2 * N + ph, :p]
        A[:, ph] = Gz.sum(axis=1)
    W = _inv_small(A)
    M = np.empty((k, p, 2 * N))  # -[Mh Mv]
    M[:, :ph, :N] = nT * (-P)[:, None, :]
    M[:, :ph, N:] = nT * (-Q)[:, None, :]
    M[:, ph, :N] = -R
    M[:, ph, N:] = -S
    YH = np.empty((k, p, n))
    np.matmul(W, M, out=YH[:, :, :2 * N])
    YH[:, :, 2 * N:] = W
    if kind == "ik":
        Yx, Yz = be[:, :, None] * YH, et[:, :, None] * YH
    else:
        Yx, Yz = Gx @ YH, Gz @ YH
    Yx[:, i, i] += P
    Yx[:, i, N + i] += Q
    Yz[:, i, i] += R
    Yz[:, i, N + i] += S
    np.concatenate([YH, Yx, Yz], axis=1, out=Y)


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
        cert = ok & np.all(lhs < r, axis=1) & (np.max(absY, axis=(1, 2)) < BIG) & (np.max(r, axis=1) < BIG)
    out[idx] = cert
    return out
