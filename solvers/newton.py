"""Batched Newton iterations over K independent problems with per-problem masks.

Only the problems still running are evaluated at each iteration, so the cost follows the
number of unconverged rows: systems with a fused kernel (the IK of the 2-1 and 3-1 robots)
compact their chunk's arrays as rows stop and solve single problems on Python floats; the
others take the sub-batch of the running rows with :meth:`System.take`. By default Newton is
*interior* (:class:`NewtonOptions`): iterates stay inside the sign bounds of the unknowns,
where the non-physical roots are not.
"""

from __future__ import annotations

import enum
import math
import operator
from dataclasses import dataclass

import numpy as np

from .systems import System, boundary_fraction, bounded_rows
from .threads import WORKERS, pool

__all__ = ["NewtonOptions", "NewtonStatus", "NewtonResult", "newton"]


class NewtonStatus(enum.IntEnum):
    """Why Newton stopped on a problem."""

    CONVERGED = 0
    MAX_ITER = 1  # the paper's "failure": no convergence within the iteration threshold
    NONFINITE = 2  # a NaN/inf residual or step (singular Jacobian, overflow)
    INADMISSIBLE = 3  # converged to a non-physical root (L0_i <= 0 or Fx_i <= 0)

    @property
    def message(self) -> str:
        return _MESSAGES[self]


_MESSAGES = {
    NewtonStatus.CONVERGED: "converged",
    NewtonStatus.MAX_ITER: "no convergence within the iteration threshold",
    NewtonStatus.NONFINITE: "non-finite residual or step",
    NewtonStatus.INADMISSIBLE: "converged to a non-physical root (L0 <= 0 or Fx <= 0)",
}


# plain ints for array comparisons and writes (numpy is slow with IntEnum scalars)
_CONVERGED, _MAX_ITER, _NONFINITE, _INADMISSIBLE = (int(s) for s in NewtonStatus)


@dataclass(frozen=True)
class NewtonOptions:
    """Newton settings, recorded with every result.

    max_iter: iteration threshold (a problem not converged after it has *failed*).
    tol: scaled residual threshold (max over equations of |F| / scale, see System).
    eps: relative step threshold (max over unknowns of |du| / scale); also the radius of
        the certified ball.
    admissible: count a converged non-physical root as a failure.
    interior: None for plain Newton (the paper's); a fraction tau in (0, 1) for interior
        Newton: the guess is first moved inside a region that holds every admissible root
        (:meth:`~solvers.systems.System.move_inside`: Fx_i > 0, L0_i > 0; for the DK also B
        below the winches and between their verticals), ``INTERIOR_MARGIN`` from its
        boundary, and every step is cut to at most tau of the way to the sign bounds
        (:meth:`~solvers.systems.System.signs`, :func:`~solvers.systems.boundary_fraction`;
        the fraction-to-the-boundary rule of interior-point methods). Iterates then never cross to the mirrored,
        non-physical roots (Fx < 0) that attract plain Newton; near an interior root the
        full step is taken, so convergence stays quadratic.
    """

    max_iter: int = 30
    tol: float = 1e-11
    eps: float = 1e-8
    admissible: bool = True
    interior: float | None = 0.5

    def __post_init__(self):
        if self.max_iter < 1 or not self.tol > 0 or not self.eps > 0:
            raise ValueError(f"invalid Newton options {self}")
        if self.interior is not None and not 0 < self.interior < 1:
            raise ValueError(f"Newton's interior fraction must be in (0, 1) or None, got {self.interior}")


@dataclass
class NewtonResult:
    """Per-problem outcome: ``x`` (K, n), ``status`` (K,) NewtonStatus codes,
    ``iterations`` (K,), ``residual`` (K,) scaled residual norm at ``x``."""

    x: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    residual: np.ndarray

    @property
    def converged(self) -> np.ndarray:
        return self.status == _CONVERGED

    @property
    def success(self) -> np.ndarray:
        return self.converged


#: rows per chunk: small enough for the temporaries of a step to stay in cache
CHUNK = 8192
#: batches up to this size are solved problem by problem on Python floats (kernel systems)
SCALAR_MAX = 2
#: threads only for chunks of at least this many rows: numpy releases the GIL in each call,
#: and handing it back and forth costs microseconds, more than smaller calls gain
THREAD_ROWS = 10_000
#: interior Newton's starting margin from each bound, relative to the unknown's variable scale
INTERIOR_MARGIN = 1e-2
#: a chunk hands its rows still running to one merged batch once fewer than 1/DEFER of
#: them are left (a step costs ~200 numpy calls, whatever the number of rows)
DEFER = 16


def _indices(rows: np.ndarray | slice, K: int) -> np.ndarray:
    return np.arange(K)[rows] if isinstance(rows, slice) else rows


def newton(system: System, x0: np.ndarray, options: NewtonOptions = NewtonOptions(),
           chunk: int = CHUNK, threads: bool | None = None) -> NewtonResult:
    """Run Newton from ``x0`` (K, n) on every problem of ``system``.

    A problem converges when its scaled residual is below ``tol`` after a step below
    ``eps``; it fails when ``max_iter`` steps do not get there, when an iterate is
    non-finite, or (``admissible``) when the root is non-physical. Problems are independent:
    each runs exactly the same floating-point operations whatever the batch, its chunking
    and threading. Systems with a :meth:`~solvers.systems.System.newton_kernel` run their
    chunks of ``chunk`` rows through all the iterations and single problems on Python floats;
    other systems iterate over the rows still running. ``threads`` runs chunks on the thread
    pool; None: where it paid on the 2-core machines measured (the generic path, 1.15x
    faster; not the kernel's, whose many small numpy calls made two threads 1.4-1.8x slower).
    With ``options.interior`` (the default) every path runs interior Newton, with the same bits.
    """
    x = np.array(x0, dtype=float, copy=True)
    K = len(x)
    kernel = system.newton_kernel()
    if options.interior is not None and (kernel is None or K > SCALAR_MAX):
        system.move_inside(x, INTERIOR_MARGIN)  # single problems of a kernel move inside on floats
    status = np.full(K, _MAX_ITER, dtype=np.int8)
    iterations = np.zeros(K, dtype=np.int32)
    residual = np.full(K, np.inf)
    out = (x, status, iterations, residual)
    measures1 = system.newton_measures1() if kernel is None and K == 1 else None
    if measures1 is not None:
        _newton_measured1(system, measures1, out, options)
    elif kernel is None:
        _newton_generic(system, out, options, chunk, threads is not False)
    elif K <= SCALAR_MAX:
        for j in range(K):
            _newton_one(kernel, j, out, options)
    else:
        _newton_batched(kernel, out, options, chunk, bool(threads))
    if options.admissible:
        bad = status == _CONVERGED
        if np.count_nonzero(bad):
            bad &= ~system.admissible(x)
            if np.count_nonzero(bad):
                status[bad] = _INADMISSIBLE
    return NewtonResult(x=x, status=status, iterations=iterations, residual=residual)


def _newton_one(kernel, j: int, out, options: NewtonOptions, u: list | None = None, it0: int = 0,
                last: float = math.inf) -> None:
    """Newton on problem ``j`` alone, on Python floats, from x[j] (or from the iterate ``u``
    after ``it0`` steps, the last of size ``last``); a division by zero (where arrays give
    inf/NaN) sends it through the batch path instead, which computes the same."""
    x, status, iterations, residual = out
    tol, eps, max_iter, interior = options.tol, options.eps, options.max_iter, options.interior
    start, last0 = u, last
    if interior is not None:
        bounded = bounded_rows(kernel.system.signs())  # a slice: the kernels' L0 and Fx rows
    try:
        data = kernel.data1(j)
        if u is None:
            u = x[j].tolist()
            if interior is not None:
                u = kernel.inside1(u, data, INTERIOR_MARGIN)
            start = u  # where the batch path starts after an ArithmeticError
        for it in range(it0, max_iter + 1):
            final = it == max_iter
            # after a step below eps, the residual alone (the same rn) usually ends it
            rn, du, dstep = kernel.step1(u, data, not (final or last < eps))
            code = _stop1(rn, u, last, final, tol, eps)
            if code is not None:
                break
            if du is None:
                rn, du, dstep = kernel.step1(u, data)
            last = dstep
            if interior is not None:
                du = _cut_step1(bounded, u, du, interior)
            u = list(map(operator.add, u, du))
    except ArithmeticError:
        rows = slice(j, j + 1)
        U = np.array(start, dtype=float)[:, None]
        with np.errstate(all="ignore"):
            _newton_rows(kernel, U, kernel.pack(rows), np.arange(j, j + 1), np.full(1, it0, dtype=np.int32),
                         np.full(1, last0), out, options, False, tail=False)
        return
    x[j] = u
    status[j], iterations[j], residual[j] = code, it, rn


def _newton_batched(kernel, out, options: NewtonOptions, chunk: int, threads: bool) -> None:
    """Chunks of rows, each iterated to the end (or until few of its rows are left, which
    then run as one merged batch)."""
    x = out[0]
    K = len(x)
    workers = WORKERS if threads else 1
    if workers > 1 and K >= 2 * THREAD_ROWS:
        chunk = max(chunk, THREAD_ROWS)
    else:
        threads, workers = False, 1
    size = _part_size(K, chunk, workers)
    slices = [slice(i, min(i + size, K)) for i in range(0, K, size)]
    defer = len(slices) > 1

    def start(rows: slice):
        with np.errstate(all="ignore"):  # in every thread: errstate is thread-local
            k = rows.stop - rows.start
            return _newton_rows(kernel, x[rows].T.copy(), kernel.pack(rows), np.arange(rows.start, rows.stop),
                                np.zeros(k, dtype=np.int32), np.full(k, np.inf), out, options, defer)

    left = _map(start, slices, threads)
    left = [state for state in left if state is not None]
    if not left:
        return
    U, D = (np.concatenate([state[i] for state in left], axis=1) for i in (0, 1))
    idx, its, last = (np.concatenate([state[i] for state in left]) for i in (2, 3, 4))
    step = _part_size(len(idx), size, workers)

    def finish(i: int):
        with np.errstate(all="ignore"):
            p = slice(i, i + step)
            _newton_rows(kernel, U[:, p].copy(), D[:, p].copy(), idx[p], its[p].copy(), last[p].copy(),
                         out, options, False)

    _map(finish, range(0, len(idx), step), threads)


def _part_size(K: int, size: int, workers: int) -> int:
    """Rows per part when K rows are cut into parts of at most ``size`` rows, their number
    rounded up to a multiple of ``workers`` (balanced over the threads)."""
    parts = -(-K // max(1, size))
    if workers > 1 and parts > 1:
        parts = -(-parts // workers) * workers
    return -(-K // parts)


def _map(fn, items, threads: bool) -> list:
    items = list(items)
    if threads and len(items) > 1:
        return list(pool().map(fn, items))
    return [fn(item) for item in items]


def _newton_rows(kernel, U, D, idx, its, last, out, options: NewtonOptions, defer: bool, tail: bool = True):
    """Iterate the rows ``idx`` (unknowns U (n, k) and data D (C, k) in the kernel's
    layout, iteration numbers ``its``, last step sizes ``last``) until each stops, writing
    their results into ``out``; with ``defer``, return the state of the rows still running
    once fewer than 1/DEFER of them are left. With ``tail``, the last SCALAR_MAX rows
    finish on Python floats (a step on arrays costs ~100 us whatever the number of rows)."""
    x, status, iterations, residual = out
    tol, eps, max_iter, interior = options.tol, options.eps, options.max_iter, options.interior
    bounded = bounded_rows(kernel.system.signs())  # a kernel's region: its sign bounds
    k0 = len(idx)
    while True:
        final = its == max_iter
        n_final = np.count_nonzero(final)
        rn, du, dstep = kernel.step(U, D, jacobian=n_final < len(idx))
        if interior is not None and du is not None:
            du *= boundary_fraction(bounded, U, du, interior)
        finite = np.isfinite(rn)
        finite &= np.isfinite(U).all(axis=0)
        done = rn < tol
        done &= last < eps
        done &= finite
        keep = finite & ~done
        if n_final:
            keep &= ~final
        n_keep = np.count_nonzero(keep)
        if n_keep < len(idx):
            stop = ~keep
            rows = idx[stop]
            status[idx[done]] = _CONVERGED
            status[idx[~finite]] = _NONFINITE
            residual[rows] = rn[stop]
            iterations[rows] = its[stop]
            x[rows] = U[:, stop].T
            if not n_keep:
                return None
            U += du  # the stopped rows' new values are dropped with them
            U, D = np.compress(keep, U, axis=1), np.compress(keep, D, axis=1)
            idx, dstep, its = idx[keep], dstep[keep], its[keep]
        else:
            U += du
        its += 1
        last = dstep
        if defer and n_keep * DEFER < k0:
            return U, D, idx, its, last
        if tail and n_keep <= SCALAR_MAX:
            for r, j in enumerate(idx.tolist()):
                _newton_one(kernel, j, out, options, U[:, r].tolist(), int(its[r]), float(last[r]))
            return None


def _newton_generic(system: System, out, options: NewtonOptions, chunk: int, threads: bool) -> None:
    """Newton through :meth:`System.newton_step`: each iteration on the rows still running,
    in chunks (each a sub-batch taken with :meth:`System.take`)."""
    x, status, iterations, residual = out
    K = len(x)
    last_step = np.full(K, np.inf)
    bounded = bounded_rows(system.signs())  # the same for every sub-batch
    tol, eps, interior = options.tol, options.eps, options.interior

    def iterate(rows: np.ndarray | slice, final: bool) -> np.ndarray:
        """One Newton iteration on ``rows``; returns the mask of rows that keep running."""
        with np.errstate(all="ignore"):  # in every thread: errstate is thread-local
            return _iterate(rows, final)

    def _iterate(rows: np.ndarray | slice, final: bool) -> np.ndarray:
        sub = system if isinstance(rows, slice) and rows == slice(0, K) else system.take(rows)
        xa = x[rows]
        du, rn, step = sub.newton_measures(xa)
        residual[rows] = rn
        finite = np.isfinite(rn)
        finite &= np.isfinite(xa).all(axis=1)
        done = rn < tol
        done &= last_step[rows] < eps
        done &= finite
        keep = finite & ~done
        every = np.count_nonzero(keep) == len(keep)
        if not every:
            idx = _indices(rows, K)
            status[idx[done]] = _CONVERGED
            status[idx[~finite]] = _NONFINITE
        if not final:
            last_step[rows] = step
            if interior is not None:
                du *= boundary_fraction(bounded, xa.T, du.T, interior)[:, None]
            if every:  # the common case, without fancy indexing
                x[rows] = xa + du
                iterations[rows] += 1
            else:
                x[idx[keep]] = xa[keep] + du[keep]
                iterations[idx[keep]] += 1
        return keep

    active = np.arange(K)
    with np.errstate(all="ignore"):
        for it in range(options.max_iter + 1):
            if len(active) == 0:
                break
            contiguous = len(active) == active[-1] - active[0] + 1
            parts = [slice(active[0] + i, active[0] + min(i + chunk, len(active))) if contiguous
                     else active[i:i + chunk] for i in range(0, len(active), chunk)]
            final = it == options.max_iter
            run = iterate if threads and len(parts) > 1 else _iterate  # one thread: errstate set above
            keeps = _map(lambda rows: run(rows, final), parts, threads)
            kept = [_indices(rows, K)[k] for rows, k in zip(parts, keeps)]
            active = kept[0] if len(kept) == 1 else np.concatenate(kept)


def _stop1(rn: float, u: list, last: float, final: bool, tol: float, eps: float) -> int | None:
    """Why Newton stops at the iterate u (floats) of scaled residual rn, reached by a step of
    size ``last`` (None: it goes on)."""
    if not (math.isfinite(rn) and all(map(math.isfinite, u))):
        return _NONFINITE
    if rn < tol and last < eps:
        return _CONVERGED
    return _MAX_ITER if final else None


def _newton_measured1(system: System, measures1, out, options: NewtonOptions) -> None:
    """The generic path's iterations for a one-problem system on Python floats, through its
    :meth:`~solvers.systems.System.newton_measures1`: the same operations in the same order;
    a division by zero (where arrays give inf/NaN) runs the generic path from the start instead."""
    x, status, iterations, residual = out
    tol, eps, max_iter, interior = options.tol, options.eps, options.max_iter, options.interior
    bounded = bounded_rows(system.signs()) if interior is not None else None
    u, last = x[0].tolist(), math.inf
    try:
        for it in range(max_iter + 1):
            du, rn, step = measures1(u)
            code = _stop1(rn, u, last, it == max_iter, tol, eps)
            if code is not None:
                break
            last = step
            if interior is not None:
                du = _cut_step1(bounded, u, du, interior)
            u = list(map(operator.add, u, du))
    except ArithmeticError:
        _newton_generic(system, out, options, CHUNK, False)
        return
    x[0] = u
    status[0], iterations[0], residual[0] = code, it, rn


def _cut_step1(bounded: slice, u: list, du: list, tau: float) -> list:
    """:func:`~solvers.systems.boundary_fraction` applied to one problem's step (floats, the
    same operations, a NaN rate included); ``bounded``: the contiguous rows of
    :func:`~solvers.systems.bounded_rows`."""
    rates = list(map(operator.truediv, du[bounded], u[bounded]))
    m = -min(rates)  # a NaN rate makes numpy's m NaN: no cut
    return [d * (tau / m) for d in du] if m > tau and not any(map(math.isnan, rates)) else du
