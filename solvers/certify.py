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
N = pose_dim cables: 2-1 and 3-1) take a structured path, in chunks of ``CHUNK`` rows. Its
arrays are batch-last, (..., k) for the k rows of a chunk, so that numpy's loops run over
contiguous rows of k floats. Unknowns [H (p = pose_dim: the IK's L0, the DK's pose), Fx (N),
Fz (N)], equations [r_h (N), r_v (N), equilibrium (ph = p - 1 horizontal, 1 vertical)],
n = p + 2N.

- F(x) and J(X) are the model's own formulas (:mod:`solvers.cable`, and the geometry and
  equilibrium of :mod:`solvers.systems`) evaluated in midpoint-radius arithmetic
  (:class:`~solvers.interval.Ball`): a few float operations per operation, no min/max of
  four products, no ``nextafter``. The box's unknowns are made by ``Ball.box``, which measures
  their relative floor min r/|x| (about eps: the variable scales are at least |x| for the
  forces and the IK's lengths): most operations of J(X) then fold their rounding error into
  one factor. Only the nonzero blocks of J are evaluated and used: the
  per-cable catenary derivatives and, for the DK, the pose-dependent geometry; the other
  entries are exact (0, +-1, and the IK's horizontal unit vectors, which are float data of the
  system). The data w, EA and M enter as exact reals: 1/EA and M g are enclosed, not rounded. A
  finite enclosure of J(X) also proves F smooth on X (every denominator of the formulas, e.g.
  Fx^2, T_A, T_B and the DK's h, is bounded away from 0 on X, so sign(Fx) is constant there).
  Where a chunk is in the range of :mod:`solvers.catenary_bounds` (admissible rows, narrow
  boxes: the usual case), the catenary's F(x) (IK) and J(X) (IK and DK) come from there: the
  same formulas and midpoints, with one relative bound per chunk for most sub-expressions
  instead of an array of radii per operation (about a third of the array passes).
- Y is the exact product, never formed, of the float factors of the block elimination of the
  Newton step: per cable the 2x2 block [b c; e f] = d(r_h, r_v)/d(Fx, Fz) of Jm has the
  approximate inverse [P Q; R S] (its adjugate), and

      Y = [Yh; Gx Yh + Dx; Gz Yh + Dz],   Dx = [diag P, diag Q, 0],  Dz = [diag R, diag S, 0],

  Gx = -fl(P Hh + Q Hv), Gz = -fl(R Hh + S Hv) (N x p, diagonal for the IK) with Hh, Hv the
  H columns of the r_h and r_v rows of Jm, and Yh (p x n) the rows of H (the p x p Schur
  system by the adjugate: no LAPACK call per row). The accuracy of Yh, P, Q, R, S is not
  trusted: the test measures I - Y Jm. Ybar = [|Yh|; |Gx||Yh| + |Dx|; |Gz||Yh| + |Dz|] >= |Y|,
  and Yt, the magnitudes of fl(Y) = [Yh; fl(Gx Yh + Dx); fl(Gz Yh + Dz)] (for a diagonal Gx,
  |Gx_i| |Yh_ic| = |Y_ic| off the cable's own r_h_i, r_v_i columns), has
  |Y| <= Yt + gamma_{p+1} Ybar (each entry of fl(Y) sums at most p + 1 products).
- With J(X) in <Jm, Jr> and F(x) in <fm, fr> (balls), w = fr + Jr r and
  w2 = g (|fm| + |Jm| r) + gamma_{p+1} w, g = (n + p + 3) u >= gamma_{n+p+2}:

      |Y F(x)| + |I - Y J(X)| r  <=  |y| + c / (1 - u) + Yt w + Ybar w2,

  y = [yH; fl(Gx yH + P fm_h + Q fm_v); fl(Gz yH + R fm_h + S fm_v)], yH = fl(Yh fm),
  c = [t; |Gx| t + |bxx| r_Fx + |bxz| r_Fz; |Gz| t + |bzx| r_Fx + |bzz| r_Fz], t = |E| r,
  E = fl(fl(Yh Jm) - [I 0 0]) (p x n) and, on diagonal N x N blocks, bxx = fl(fl(P b + Q e) - 1),
  bxz = fl(P c + Q f), bzx = fl(R b + S e), bzz = fl(fl(R c + S f) - 1).
  Proof: |Y F(x)| <= |Y fm| + |Y| fr and |I - Y J(X)| r <= |I - Y Jm| r + |Y| Jr r, so the
  left-hand side is at most |Y fm| + |I - Y Jm| r + |Y| w. A floating-point dot product of m
  terms errs by at most gamma_m sum |terms| in any summation order, with or without FMA, and
  with its exact zero terms skipped (which only shortens it: every product by Jm skips them);
  so fl(Yh Jm) = Yh Jm + e1, |e1| <= gamma_n |Yh||Jm|, and yH = Yh fm + e2, |e2| <= gamma_n
  |Yh||fm|. The Fx rows of y then err by at most |Gx||e2| + gamma_{p+2} (|Gx||yH| + |Dx||fm|)
  <= gamma_{n+p+2} (Ybar |fm|)_Fx (gamma_a + gamma_b + gamma_a gamma_b <= gamma_{a+b}). The H rows
  of I - Y Jm are -(Yh Jm - [I 0 0]), at most |E| / (1 - u) + |e1| (the 1/(1 - u): the rounding
  of the subtraction of 1); its Fx rows are -Gx (Yh Jm - [I 0 0]) - [Gx + P Hh + Q Hv,
  diag(P b + Q e - 1), diag(P c + Q f)], where Gx + P Hh + Q Hv is the rounding error of
  fl(P Hh + Q Hv), at most gamma_2 |Dx||Jm| in those columns, and the diagonal blocks are
  within gamma_2 |Dx||Jm| of bxx (1 - u)^-1 and bxz; likewise for Fz. So |Y fm| <= |y| +
  g Ybar |fm| and |I - Y Jm| r <= c / (1 - u) + g Ybar |Jm| r.
  The right-hand side is a sum of products of nonnegative floats with fewer than 8000
  roundings (1/(1 - u) included), so its exact value is below the computed one times
  SAFE = 1 + 2^-40, plus TINY = 1e-200 for underflows (each product, and each dot product
  besides its gamma bound, off by at most n 2^-1075, times at most two later factors among
  |Gx|, |Gz|, |Yh|, P, Q, R, S, r and w, all checked below BIG = 1e50, and Yt < 4 BIG^2).
- Rows that fail with a large share c (the unpivoted elimination can be poor for a nearly
  singular per-cable block) are tried again with a dense float Y from LAPACK, in the classical
  form |fl(Y fm)| + |fl(Y Jm - I)| r / (1 - u) + |Y| (w + w2) (w + w2 >= fr + g |fm| +
  (Jr + g |Jm|) r, g >= gamma_n).

Other systems take the dense path: :class:`~solvers.interval.Interval` evaluations of
``system.residual`` / ``system.jacobian`` and a LAPACK inverse per row.

All bounds assume IEEE binary64 in round to nearest with gradual underflow;
:func:`krawczyk` checks that environment and certifies nothing where it does not hold, nor
for eps <= 0 (the argument needs r > 0: with r < 0 the terms |E| r and Jr r change sign).
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np

from . import cable
from .catenary_bounds import box_jacobian, point_residual
from .interval import Ball, Interval, U
from .robot import G
from .systems import DKSystem, IKSystem, System
from .threads import pool

__all__ = ["krawczyk", "enclosures", "CHUNK"]

#: rows per chunk, the fastest measured (2-core Xeon): smaller chunks pay more of numpy's cost per
#: call, larger ones fall out of the caches (and of glibc's heap: a page fault per 4 kB on reuse)
CHUNK = 4096
SAFE = 1.0 + 2.0 ** -40
TINY = 1e-200
BIG = 1e50


def _gamma(n: int) -> float:
    """An upper bound of gamma_n = n u / (1 - n u), exact in binary64 (n << 2^26)."""
    return (n + 1) * U


def _fp_environment_ok() -> bool:
    """Round to nearest (ties to even) and gradual underflow, as the bounds assume."""
    with np.errstate(all="ignore"):
        # 1 + 1.5u, 1 + u and their negatives: ties to even, up and down
        rn = np.array([1.0, 1.0, -1.0, -1.0]) + np.array([1.5 * U, U, -1.5 * U, -U])
        sub = np.full(2, 2.0 ** -1070) * 2.0 ** -3  # flush to zero would give 0
        sub *= np.array([1.0, 4.0])  # and DAZ a 0 again
    return bool(np.array_equal(rn, [1.0 + 2 * U, 1.0, -1.0 - 2 * U, -1.0])
                and np.array_equal(sub, [2.0 ** -1073, 2.0 ** -1071]))


def krawczyk(system: System, x: np.ndarray, eps: float, chunk: int = CHUNK,
             threads: bool = False) -> np.ndarray:
    """Rows of ``x`` (K, n) proven to hold the unique root of ``system`` in their box (K,).

    The box of row k is [x_k - r_k, x_k + r_k], r = ``eps * system.variable_scale(x)``.
    Rows with a NaN/inf, or where the test fails, come out False, and every row for eps <= 0
    (or NaN); nothing raises. ``threads`` runs the chunks on a thread pool (no faster on the
    2-core machines measured: numpy's calls on chunk-sized rows are too short to release the
    GIL for long).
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
    if not eps > 0:  # no box: a negative radius would flip the signs the bound relies on
        return out
    parts = _structured_parts(system)
    if parts is None:
        return _krawczyk_dense(system, x, eps)
    with np.errstate(all="ignore"):
        scale = system.variable_scale(x)

    def run(rows: slice) -> None:
        with np.errstate(all="ignore"):  # errstate is thread-local
            R = _batch_last(scale[rows])
            R *= eps  # r = eps * scale, on the chunk's copy
            out[rows] = _test(parts(system, rows, _batch_last(x[rows]), R), R)

    chunks = [slice(i, min(i + chunk, K)) for i in range(0, K, chunk)]
    if threads and len(chunks) > 1:
        list(pool().map(run, chunks))
    else:
        for rows in chunks:
            run(rows)
    return out


def _batch_last(a: np.ndarray) -> np.ndarray:
    """(k, ...) -> a contiguous (..., k) copy."""
    return np.ascontiguousarray(np.moveaxis(a, 0, -1))


# -- the structured path (IK, DK): F(x) and the nonzero blocks of J(X) ------------------------
class _Block(NamedTuple):
    """A nonzero block of J(X) at ``rows`` x ``cols`` (slices). ``q``: a Ball, or exact floats
    (an array, or a scalar for the whole block); (N, k) on the block's diagonal if ``diag``,
    else (rows, cols, k)."""
    rows: slice
    cols: slice
    q: Ball | np.ndarray | float
    diag: bool = False


class _Parts(NamedTuple):
    """One chunk's enclosures: F(x) in <fm, fr> (n, k); the nonzero ``blocks`` of J(X); for
    the preconditioner, the midpoints ``cable`` = (b, c, e, f) (N, k) of d(r_h, r_v)/d(Fx, Fz),
    the H columns ``Hh``, ``Hv`` of the r_h and r_v rows ((N, k) diagonals (IK: p = N) or
    (N, p, k)), the equilibrium rows' H columns ``E0`` (ph, ph, k) (None: zero) and Fx
    columns ``Nx`` (ph, N, k)."""
    fm: np.ndarray
    fr: np.ndarray
    blocks: list[_Block]
    cable: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    Hh: np.ndarray
    Hv: np.ndarray
    E0: np.ndarray | None
    Nx: np.ndarray


def _structured_parts(system: System):
    """The evaluation of F(x), J(X) for IK/DK systems with N = pose_dim cables, else None."""
    if type(system) in (IKSystem, DKSystem) and system.N == system.ph + 1:
        return _ik_parts if type(system) is IKSystem else _dk_parts
    return None


def _material(system, rows) -> tuple[Ball, Ball, Ball]:
    """w, EA (k,) as exact balls and M g (k,) enclosed."""
    return Ball(system.w[rows, 0]), Ball(system.EA[rows, 0]), Ball(system.M[rows]) * G


def _dot_exact(x: np.ndarray, n: np.ndarray) -> Ball:
    """sum_i x_i n_ji for exact floats x (N, k), n (ph, N, k): midpoints and radii (ph, k),
    gamma_N sum_i |x_i n_ji| (+ N <= 7 underflow errors of 2^-1075), any summation order."""
    p = x * n
    a = np.abs(p)
    m, r = p[:, 0].copy(), a[:, 0].copy()
    for i in range(1, x.shape[0]):
        m += p[:, i]
        r += a[:, i]
    r *= _gamma(x.shape[0] + 1) * (1.0 + 2.0 ** -40)
    r += 2.0 ** -1071
    return Ball(m, r)


def _residual_rows(rh: Ball, rv: Ball, eq_h: Ball, eq_v: Ball) -> tuple[np.ndarray, np.ndarray]:
    """F's rows [r_h (N, k), r_v (N, k), sum_i Fx_i n_i (ph, k), sum_i Fz_i + M g (k,)]:
    midpoints and radii (n, k)."""
    balls = (rh, rv, eq_h, eq_v[None])
    return (np.concatenate([b.m for b in balls]),
            np.concatenate([np.broadcast_to(b.rad(), b.m.shape) for b in balls]))


def _cable_blocks(N: int, p: int, jac) -> list[_Block]:
    """The catenary blocks d(r_h, r_v)/d(Fx, Fz), (b, c), (e, f) (N, k) on diagonals."""
    (b, c), (e, f) = jac
    h, v, X, Z = slice(0, N), slice(N, 2 * N), slice(p, p + N), slice(p + N, p + 2 * N)
    return [_Block(h, X, b, True), _Block(h, Z, c, True), _Block(v, X, e, True), _Block(v, Z, f, True)]


def _ik_parts(system: IKSystem, rows, X, R, point: bool = True) -> _Parts:
    """F(x) at the point (``point``; else over the box) and J(X) over the box for IK rows
    ``rows``, X, R (n, k) batch-last."""
    N, ph = system.N, system.ph
    p = N
    h, v = _batch_last(system.h[rows]), _batch_last(system.v[rows])
    nT = _batch_last(np.swapaxes(system.n[rows], 1, 2))  # (ph, N, k)
    w, EA, MG = _material(system, rows)
    L0, Fx, Fz = X[:N], X[N:2 * N], X[2 * N:]

    def box() -> tuple[Ball, Ball, Ball]:  # balls, where catenary_bounds is not used
        return Ball.box(L0, R[:N]), Ball.box(Fx, R[N:2 * N]), Ball.box(Fz, R[2 * N:])

    if point:
        bound = point_residual(L0, Fx, Fz, h, v, w.m, EA.m)
        if bound is None:  # outside its range: ball arithmetic
            rh, rv = cable.residual(Ball(L0), Ball(Fx), Ball(Fz), h, v, w, EA)
        else:
            rh, rv = (Ball(*b) for b in bound)
        eq_h, eq_v = _dot_exact(Fx, nT), Ball(Fz).sum(axis=0) + MG
    else:
        L0b, Fxb, Fzb = box()
        rh, rv = cable.residual(L0b, Fxb, Fzb, h, v, w, EA)
        eq_h, eq_v = (Fxb * nT).sum(axis=1), Fzb.sum(axis=0) + MG
    fm, fr = _residual_rows(rh, rv, eq_h, eq_v)
    jac = box_jacobian(L0, Fx, Fz, R[:N], R[N:2 * N], R[2 * N:], w.m, EA.m)
    (a, b, c), (d, e, f) = cable.jacobian(*box(), w, EA) if jac is None else jac
    H, hr, vr = slice(0, N), slice(0, N), slice(N, 2 * N)
    blocks = _cable_blocks(N, p, ((b, c), (e, f))) + [
        _Block(hr, H, a, True), _Block(vr, H, d, True),
        _Block(slice(2 * N, 2 * N + ph), slice(p, p + N), nT),  # sum_i Fx_i n_i
        _Block(slice(2 * N + ph, 2 * N + ph + 1), slice(p + N, p + 2 * N), 1.0)]  # sum_i Fz_i + M g
    return _Parts(fm, fr, blocks, (b.m, c.m, e.m, f.m), a.m, d.m, None, nT)


def _dk_parts(system: DKSystem, rows, X, R, point: bool = True) -> _Parts:
    """F(x) at the point (``point``; else over the box) and J(X) over the box for DK rows
    ``rows``, X, R (n, k) batch-last."""
    N, ph = system.N, system.ph
    p = ph + 1
    k = X.shape[1]
    L0 = _batch_last(system.L0[rows])
    w, EA, MG = _material(system, rows)
    Ah, Az = system.robot.horizontal_anchors, system.robot.anchors[:, 2]
    pose, Fx, Fz = X[:p], X[p:p + N], X[p + N:]

    def geometry(rad):
        """h (N, k), n (ph, N, k), v (N, k) over the pose ball of radius ``rad`` (p, k) or
        the point (None), by the formulas of :func:`solvers.systems.geometry`."""
        diff = Ball(pose[:ph, None], None if rad is None else rad[:ph, None]) - Ah.T[:, :, None]
        sq = diff[0] * diff[0]
        for j in range(1, ph):
            sq = sq + diff[j] * diff[j]
        hb = np.sqrt(sq)
        vb = Ball(pose[ph], None if rad is None else rad[ph]) - Az[:, None]
        return hb, diff / hb, vb

    fxb, fzb = Ball.box(Fx, R[p:p + N]), Ball.box(Fz, R[p + N:])
    h1, n1, v1 = geometry(R[:p])
    if point:
        h0, n0, v0 = geometry(None)
        rh, rv = cable.residual(L0, Ball(Fx), Ball(Fz), h0, v0, w, EA)
        eq_h, eq_v = (n0 * Fx).sum(axis=1), Ball(Fz).sum(axis=0) + MG
    else:
        rh, rv = cable.residual(L0, fxb, fzb, h1, v1, w, EA)
        eq_h, eq_v = (n1 * fxb).sum(axis=1), fzb.sum(axis=0) + MG
    fm, fr = _residual_rows(rh, rv, eq_h, eq_v)
    jac = box_jacobian(L0, Fx, Fz, None, R[p:p + N], R[p + N:], w.m, EA.m)
    (_, b, c), (_, e, f) = cable.jacobian(L0, fxb, fzb, w, EA) if jac is None else jac
    eh = slice(2 * N, 2 * N + ph)
    minus_n = Ball(-np.swapaxes(n1.m, 0, 1), np.swapaxes(n1.r, 0, 1))  # (N, ph, k)
    blocks = _cable_blocks(N, p, ((b, c), (e, f))) + [
        _Block(slice(0, N), slice(0, ph), minus_n),  # -dh/dB_h
        _Block(slice(N, 2 * N), slice(ph, p), -1.0),  # -dv/dz
        _Block(eh, slice(p, p + N), n1),  # sum_i Fx_i n_i
        _Block(slice(2 * N + ph, 2 * N + ph + 1), slice(p + N, p + 2 * N), 1.0)]  # sum_i Fz_i + M g
    Hh, Hv = np.zeros((N, p, k)), np.zeros((N, p, k))
    Hh[:, :ph] = minus_n.m
    Hv[:, ph] = -1.0
    E0 = None
    if ph == 2:
        # d(sum_i Fx_i n_i)/dB_h = sum_i Fx_i/h_i (I - n_i n_i^T), I - n n^T = [[ny^2, -nx ny], [., nx^2]]
        t = fxb / h1
        nx, ny = n1[0], n1[1]
        xx, xy, yy = ((t * q).sum(axis=0) for q in (ny * ny, -(nx * ny), nx * nx))
        dn = Ball(np.stack([xx.m, xy.m, xy.m, yy.m]).reshape(2, 2, k),
                  np.stack([xx.r, xy.r, xy.r, yy.r]).reshape(2, 2, k))
        blocks.append(_Block(eh, slice(0, ph), dn))
        E0 = dn.m
    # ph == 1: that derivative is Fx (1 - n^2)/h = 0 exactly, as n = +-1 wherever h = |x - A| > 0,
    # which the finite enclosure of n = diff/h proves on the whole box
    return _Parts(fm, fr, blocks, (b.m, c.m, e.m, f.m), Hh, Hv, E0, n1.m)


def enclosures(system: System, x: np.ndarray, r: np.ndarray, point: bool = False):
    """Enclosures of F and J over the boxes [x - r, x + r] (F at x if ``point``) for IK/DK
    systems: (Fm, Fr) (K, n) and (Jm, Jr) (K, n, n), midpoints and radii (for tests)."""
    parts = _structured_parts(system)
    if parts is None:
        raise TypeError(f"no structured evaluation for {type(system).__name__}")
    with np.errstate(all="ignore"):
        X, R = (_batch_last(np.asarray(a, dtype=float)) for a in (x, r))
        pt = parts(system, slice(None), X, R, point)
    return (pt.fm.T, pt.fr.T), _dense(pt)


def _dense(parts: _Parts, idx=slice(None)) -> tuple[np.ndarray, np.ndarray]:
    """The dense Jm, Jr (K, n, n) of the rows ``idx`` of a chunk."""
    n, K = parts.fm[:, idx].shape
    Jm, Jr = np.zeros((K, n, n)), np.zeros((K, n, n))
    for blk in parts.blocks:
        q = blk.q if isinstance(blk.q, Ball) else Ball(blk.q)
        m, rad = q.m, np.broadcast_to(q.rad(), q.m.shape)
        if m.ndim:
            m, rad = np.moveaxis(m[..., idx], -1, 0), np.moveaxis(rad[..., idx], -1, 0)
        if blk.diag:
            at = (slice(None), *(np.arange(a.start, a.stop) for a in (blk.rows, blk.cols)))
        else:
            at = slice(None), blk.rows, blk.cols
        Jm[at], Jr[at] = m, rad
    return Jm, Jr


# -- the structured test ---------------------------------------------------------------------
class _Elimination(NamedTuple):
    """The per-cable part of the block elimination: PQRS = (P, Q, R, S) (N, k), [P Q; R S] ~
    [b c; e f]^-1, and Gx = -fl(P Hh + Q Hv), Gz = -fl(R Hh + S Hv) in Hh's layout."""
    PQRS: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    Gx: np.ndarray
    Gz: np.ndarray


def _test(parts: _Parts, r: np.ndarray) -> np.ndarray:
    """The Krawczyk test |Y F(x)| + |I - Y J(X)| r < r (module docstring) for one chunk, r (n, k).

    The block elimination is not pivoted: a nearly singular per-cable block (a taut,
    nearly inextensible cable) can make its Y inaccurate although J is well conditioned.
    Rows that fail with a large |I - Y Jm| r are tried again with Y from LAPACK.
    """
    k = r.shape[1]
    T, c, mags, w_dense = _left_side(parts, r)
    T *= SAFE
    T += TINY
    ok = np.all(T < r, axis=0)
    if not max(a.max() for a in mags) < BIG:  # also NaN
        for a in mags:
            ok &= np.max(a.reshape(-1, k), axis=0) < BIG
    if ok.all():
        return ok
    c /= r
    retry = ~ok & ~(np.max(c, axis=0) <= 1e-6)  # also a NaN: e.g. an exactly singular 2x2 block
    if retry.any():
        idx = np.flatnonzero(retry)
        Jm = _dense(parts, idx)[0]
        ok[idx] = _dense_bound(_lapack_inverse(Jm), Jm, *(a[:, idx].T for a in (parts.fm, w_dense, r)))
    return ok


def _left_side(parts: _Parts, r: np.ndarray):
    """T = |y| + c + Yt w + Ybar w2 (n, k) (module docstring; SAFE and TINY not applied), the
    preconditioner's share c (n, k), magnitudes (..., k) whose entries are those of |Yh|,
    |Gx|, |Gz|, |P|, |Q|, |R|, |S|, r and w (to check below BIG), and w + w2 >= fr +
    g |fm| + (Jr + g |Jm|) r (n, k)."""
    n, k = r.shape
    p = len(parts.Nx) + 1
    w, w2 = _radius_terms(parts, r, _gamma(n + p + 2), _gamma(p + 1))
    elim = _eliminate(parts)
    Yh = _head_rows(parts, elim)
    T, c, mags = _bound(parts, Yh, elim, w, w2, r)
    w2 += w
    return T, c, mags + [r, w], w2


def _radius_terms(parts: _Parts, r: np.ndarray, g: float, gY: float) -> tuple[np.ndarray, np.ndarray]:
    """w = fr + Jr r and w2 = g (|fm| + |Jm| r) + gY w (n, k), over the nonzero blocks of J."""
    w = parts.fr.copy()
    a = np.abs(parts.fm)
    for blk in parts.blocks:
        if isinstance(blk.q, Ball):
            _add_product(a, blk, blk.q.mag(), r)
            if blk.q.r is not None:
                _add_product(w, blk, blk.q.r, r)
        else:
            _add_product(a, blk, np.abs(blk.q), r)
    a *= g
    w2 = w * gY
    w2 += a
    return w, w2


def _add_product(out: np.ndarray, blk: _Block, M, r: np.ndarray) -> None:
    """out[blk.rows] += M r[blk.cols] for M the block's nonnegative entries (blk.q's layout)."""
    rc = r[blk.cols]
    if blk.diag:
        out[blk.rows] += M * rc
    elif np.ndim(M) == 0:
        out[blk.rows] += M * rc.sum(axis=0)
    else:
        out[blk.rows] += np.sum(M * rc, axis=1)


def _eliminate(parts: _Parts) -> _Elimination:
    """PQRS by _cable_inverses and G from them: Gx, Gz are exactly the negated floats
    fl(P Hh + Q Hv), fl(R Hh + S Hv), so that the H columns of Y's Fx and Fz rows cancel to
    within gamma_2 |D| |Jm| whatever P, Q, R, S are (module docstring)."""
    PQRS = _cable_inverses(*parts.cable)
    P, Q, R, S = (a if parts.Hh.ndim == 2 else a[:, None] for a in PQRS)
    Gx = _sum2(P, parts.Hh, Q, parts.Hv)
    Gz = _sum2(R, parts.Hh, S, parts.Hv)
    return _Elimination(PQRS, np.negative(Gx, out=Gx), np.negative(Gz, out=Gz))


def _sum2(a, x, b, y) -> np.ndarray:
    """fl(fl(a x) + fl(b y)) (a fresh array)."""
    s = a * x
    s += b * y
    return s


def _cable_inverses(b, c, e, f) -> tuple[np.ndarray, ...]:
    """[P Q; R S] ~ [b c; e f]^-1 (N, k) by the adjugate (any floats keep the test rigorous)."""
    det = b * f
    det -= c * e
    idet = np.divide(1.0, det, out=det)
    P, S = f * idet, b * idet
    Q, R = c * idet, e * idet
    return P, np.negative(Q, out=Q), np.negative(R, out=R), S


def _gmul(Gc: np.ndarray, v: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Gc v (N, k) into ``out`` for v (p, k), Gc = Gx or Gz: (N, k) (diagonal, p = N) or (N, p, k)."""
    if Gc.ndim == 2:
        return np.multiply(Gc, v, out=out)
    return np.einsum("ilk,lk->ik", Gc, v, out=out)


def _head_rows(parts: _Parts, elim: _Elimination) -> np.ndarray:
    """Yh (p, n, k): the H rows of an approximate inverse of Jm by block elimination (any Yh
    keeps the test rigorous; its accuracy only decides whether the test passes).

    J z = g: per cable [b c; e f] (zx, zz) = (gh, gv) - (Hh, Hv) zH, i.e. (zx, zz) =
    [P Q; R S] (gh, gv) + (Gx, Gz) zH; the equilibrium rows then give the Schur system
    A zH = ge - Nx zx - Nz zz, A = E0 + Nx Gx + Nz Gz (p x p, by the adjugate; Nz = [0; 1^T]):
    zH = W (ge + M (gh, gv)), W = A^-1, M = -[Nx P, Nx Q; R^T, S^T].
    """
    (P, Q, R, S), Gx, Gz = elim
    Nx = parts.Nx
    ph, N, k = Nx.shape
    p = ph + 1
    A = np.empty((p, p, k))
    if Gx.ndim == 2:  # diagonal
        np.multiply(Nx, Gx, out=A[:ph])
        A[ph] = Gz
    else:
        np.einsum("jik,ilk->jlk", Nx, Gx, out=A[:ph])
        np.sum(Gz, axis=0, out=A[ph])
    if parts.E0 is not None:
        A[:ph, :ph] += parts.E0
    W = _inv_small(A)
    Yh = np.empty((p, p + 2 * N, k))
    Yh[:, 2 * N:] = W
    np.negative(W, out=W)
    Mn = np.empty((p, 2 * N, k))  # -M
    np.multiply(Nx, P, out=Mn[:ph, :N])
    np.multiply(Nx, Q, out=Mn[:ph, N:])
    Mn[ph, :N], Mn[ph, N:] = R, S
    np.einsum("ijk,jlk->ilk", W, Mn, out=Yh[:, :2 * N])  # (-W)(-M)
    return Yh


def _inv_small(A: np.ndarray) -> np.ndarray:
    """Approximate inverses (a fresh array) of (m, m, k) float matrices, m = 2, 3: the
    adjugate times 1/det."""
    W = np.empty(A.shape)
    if A.shape[0] == 2:
        (a, b), (c, d) = A
        W[0, 0], W[1, 1] = d, a
        np.negative(b, out=W[0, 1])
        np.negative(c, out=W[1, 0])
        det = a * d
        det -= b * c
    else:
        t = np.empty(A.shape[2:])
        for i in range(3):
            i1, i2 = (i + 1) % 3, (i + 2) % 3
            for j in range(3):
                j1, j2 = (j + 1) % 3, (j + 2) % 3
                o = np.multiply(A[j1, i1], A[j2, i2], out=W[i, j])  # the cofactor of A[j, i]
                o -= np.multiply(A[j1, i2], A[j2, i1], out=t)
        det = A[0, 0] * W[0, 0]
        for j in (1, 2):
            det += np.multiply(A[0, j], W[j, 0], out=t)
    W *= np.divide(1.0, det, out=det)
    return W


def _product(Yh: np.ndarray, blocks: list[_Block]) -> np.ndarray:
    """fl(Yh Jm) (p, n, k): entry (i, c) sums Yh[i, l] Jm[l, c] over the nonzero Jm[l, c] only.
    (The blocks' column ranges are equal or disjoint: the first term of a range is stored.)"""
    n = Yh.shape[1]
    E = np.empty(Yh.shape)
    tmp = None
    fresh = [True] * n
    for blk in blocks:
        m = blk.q.m if isinstance(blk.q, Ball) else blk.q
        Yr, dst = Yh[:, blk.rows], E[:, blk.cols]
        if blk.diag:
            terms = [(Yr, m)]
        elif np.ndim(m) == 0:  # +-1: exact products
            terms = [(Yr.sum(axis=1, keepdims=True), m)]
        else:
            terms = [(Yr[:, j, None], m[j]) for j in range(len(m))]
        for y, q in terms:
            if fresh[blk.cols.start]:
                np.multiply(y, q, out=dst)
                fresh[blk.cols] = [False] * (blk.cols.stop - blk.cols.start)
            elif np.ndim(q) == 0 and abs(q) == 1.0:
                (np.add if q > 0 else np.subtract)(dst, y, out=dst)
            else:
                if tmp is None or tmp.shape != dst.shape:
                    tmp = np.empty(dst.shape)
                dst += np.multiply(y, q, out=tmp)
    for c in np.flatnonzero(fresh):
        E[:, c] = 0.0
    return E


def _y_terms(Yh: np.ndarray, elim: _Elimination, absG, absD, w: np.ndarray, w2: np.ndarray, A: np.ndarray):
    """Yt w + Ybar w2 (n, k), Yt the magnitudes of fl(Y) = [Yh; fl(Gx Yh + Dx); fl(Gz Yh + Dz)],
    and magnitude arrays holding every entry of |Yh|. ``absG``, ``absD``: |Gx|, |Gz| and |P|,
    |Q|, |R|, |S|; ``A`` = |Yh| (overwritten)."""
    return (_y_terms_dense if elim.Gx.ndim == 3 else _y_terms_diagonal)(Yh, elim, absG, absD, w, w2, A)


def _y_terms_dense(Yh: np.ndarray, elim: _Elimination, absG, absD, w, w2, A):
    """For Gx, Gz (N, p, k): fl(Gx Yh + Dx), fl(Gz Yh + Dz) formed ((p + 1)-term sums)."""
    PQRS, Gx, Gz = elim
    p, n, k = Yh.shape
    N = (n - p) // 2
    Y = np.einsum("ilk,lnk->ink", np.concatenate([Gx, Gz]), Yh)
    flat = Y.reshape(2 * N * n, k)
    for i, d in enumerate(PQRS):  # Dx = [diag P, diag Q, 0], Dz = [diag R, diag S, 0]
        start = (i // 2) * N * n + (i % 2) * N
        flat[start:start + N * (n + 1):n + 1] += d
    out = _rows(*absG, _dot(A, w2), absD, w2[:N], w2[N:2 * N])
    out[:p] += _dot(A, w)
    out[p:] += _dot(np.abs(Y, out=Y), w)
    return out, [A]


def _y_terms_diagonal(Yh: np.ndarray, elim: _Elimination, absG, absD, w, w2, A):
    """For diagonal Gx, Gz (N, k) (IK, p = N): Y's entry (Fx_i, c) is the single product
    Gx_i Yh_ic, |Gx_i| |Yh_ic| exactly (there Yt = Ybar = |Y|), but in the cable's own columns
    r_h_i, r_v_i, where P_i, Q_i add: only those are formed (likewise for Fz_i with R_i, S_i)."""
    PQRS, Gx, Gz = elim
    p, n, k = Yh.shape
    own = slice(0, p * n, n + 1), slice(p, p * n, n + 1)  # Yh's entries (i, r_h_i), (i, r_v_i)
    both = w + w2
    flat, Aflat = Yh.reshape(p * n, k), A.reshape(p * n, k)
    y_own = [flat[s] for s in own]
    a_own = [Aflat[s].copy() for s in own]
    for s in own:
        Aflat[s] = 0.0
    rest = _dot(A, both)  # |Yh| (w + w2) over the other columns
    out = np.empty((n, k))
    t = np.empty((p, k))
    out[:p] = rest
    for a, b in zip(a_own, (both[:p], both[p:2 * p])):
        out[:p] += np.multiply(a, b, out=t)
    for Gc, aG, D, aD, o in ((Gx, absG[0], PQRS[:2], absD[:2], out[p:2 * p]),
                             (Gz, absG[1], PQRS[2:], absD[2:], out[2 * p:])):
        np.multiply(aG, rest, out=o)
        for y, ay, d, ad, wc, w2c in zip(y_own, a_own, D, aD, (w[:p], w[p:2 * p]), (w2[:p], w2[p:2 * p])):
            np.multiply(Gc, y, out=t)
            t += d
            np.abs(t, out=t)
            t *= wc  # Yt
            o += t
            np.multiply(aG, ay, out=t)
            t += ad
            t *= w2c  # Ybar
            o += t
    return out, [A, *a_own]


def _dot(A: np.ndarray, v: np.ndarray) -> np.ndarray:
    """A v for A (m, n, k), v (n, k): (m, k)."""
    return np.einsum("ijk,jk->ik", A, v)


def _rows(Gx, Gz, vH, coef, s, t) -> np.ndarray:
    """[vH; Gx vH + coef[0] s + coef[1] t; Gz vH + coef[2] s + coef[3] t] (n, k) for vH (p, k),
    s, t and the coefficients (N, k)."""
    p, k = vH.shape
    N = len(s)
    out = np.empty((p + 2 * N, k))
    out[:p] = vH
    tmp = np.empty((N, k))
    for Gc, a, b, o in ((Gx, coef[0], coef[1], out[p:p + N]), (Gz, coef[2], coef[3], out[p + N:])):
        _gmul(Gc, vH, o)
        o += np.multiply(a, s, out=tmp)
        o += np.multiply(b, t, out=tmp)
    return out


def _beta_mags(cable, PQRS) -> list[np.ndarray]:
    """|bxx|, |bxz|, |bzx|, |bzz| (N, k): bxx = fl(fl(P b + Q e) - 1), bxz = fl(P c + Q f),
    bzx = fl(R b + S e), bzz = fl(fl(R c + S f) - 1)."""
    b, c, e, f = cable
    P, Q, R, S = PQRS
    out = []
    for (x, y), (s, t), one in (((P, Q), (b, e), True), ((P, Q), (c, f), False),
                                ((R, S), (b, e), False), ((R, S), (c, f), True)):
        m = _sum2(x, s, y, t)
        if one:
            m -= 1.0
        out.append(np.abs(m, out=m))
    return out


def _bound(parts: _Parts, Yh, elim: _Elimination, w, w2, r):
    """T = |y| + c + Yt w + Ybar w2 (n, k), the preconditioner's share c (n, k) (module
    docstring) and the magnitudes of Yh, Gx, Gz, P, Q, R, S (arrays (..., k))."""
    PQRS, Gx, Gz = elim
    p, n, k = Yh.shape
    N = (n - p) // 2
    h, v, X, Z = slice(0, N), slice(N, 2 * N), slice(p, p + N), slice(p + N, n)
    absG, absD = [np.abs(Gx), np.abs(Gz)], [np.abs(d) for d in PQRS]
    T = _rows(Gx, Gz, _dot(Yh, parts.fm), PQRS, parts.fm[h], parts.fm[v])
    np.abs(T, out=T)
    E = _product(Yh, parts.blocks)
    E.reshape(p * n, k)[:(n + 1) * p:n + 1] -= 1.0  # fl(Yh Jm - [I 0 0])
    share = _rows(*absG, _dot(np.abs(E, out=E), r), _beta_mags(parts.cable, PQRS), r[X], r[Z])
    T += share
    yt, mags = _y_terms(Yh, elim, absG, absD, w, w2, np.abs(Yh, out=E))
    T += yt
    return T, share, mags + absG + absD


def _dense_bound(Y, Jm, fm, w, r) -> np.ndarray:
    """The test for a dense float Y (m, n, n): |fl(Y fm)| + |fl(Y Jm - I)| r + |Y| w < r
    (times SAFE, + TINY), fm, w, r (m, n)."""
    m, n = fm.shape
    C = Y @ Jm
    C.reshape(m, n * n)[:, ::n + 1] -= 1.0
    absY = np.abs(Y)
    T = np.abs(_matvec(Y, fm)) + _matvec(np.abs(C), r) + _matvec(absY, w)
    T *= SAFE
    T += TINY
    return np.all(T < r, axis=1) & (np.max(absY.reshape(m, -1), axis=1) < BIG) & (np.max(r, axis=1) < BIG)


def _matvec(A: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.matmul(A, v[..., None])[..., 0]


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
