"""Batched Newton iterations over K independent problems with per-problem masks.

Only the problems still running are evaluated at each iteration (their sub-batch is taken
with :meth:`System.take`), so the cost follows the number of unconverged rows.
"""

from __future__ import annotations

import enum
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from .systems import System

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


@dataclass(frozen=True)
class NewtonOptions:
    """Newton settings, recorded with every result.

    max_iter: iteration threshold (a problem not converged after it has *failed*).
    tol: scaled residual threshold (max over equations of |F| / scale, see System).
    eps: relative step threshold (max over unknowns of |du| / scale); also the radius of
        the certified ball.
    admissible: count a converged non-physical root as a failure.
    """

    max_iter: int = 30
    tol: float = 1e-11
    eps: float = 1e-8
    admissible: bool = True

    def __post_init__(self):
        if self.max_iter < 1 or not self.tol > 0 or not self.eps > 0:
            raise ValueError(f"invalid Newton options {self}")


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
        return self.status == NewtonStatus.CONVERGED

    @property
    def success(self) -> np.ndarray:
        return self.converged


#: rows per chunk: small enough for the temporaries of a step to stay in cache (~5x faster
#: than whole-batch arrays at K = 1e5, measured in benchmarks/solve_rate.py)
CHUNK = 2048
_POOL: ThreadPoolExecutor | None = None


def _pool() -> ThreadPoolExecutor:
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=min(4, os.cpu_count() or 1))
    return _POOL


def _indices(rows: np.ndarray | slice, K: int) -> np.ndarray:
    return np.arange(K)[rows] if isinstance(rows, slice) else rows


def newton(system: System, x0: np.ndarray, options: NewtonOptions = NewtonOptions(),
           chunk: int = CHUNK, threads: bool = True) -> NewtonResult:
    """Run Newton from ``x0`` (K, n) on every problem of ``system``.

    A problem converges when its scaled residual is below ``tol`` after a step below
    ``eps``; it fails when ``max_iter`` steps do not get there, when an iterate is
    non-finite, or (``admissible``) when the root is non-physical. Each iteration works on
    the rows still running, in chunks of ``chunk`` rows (on a thread pool when ``threads``).
    """
    x = np.array(x0, dtype=float, copy=True)
    K = len(x)
    status = np.full(K, NewtonStatus.MAX_ITER, dtype=np.int8)
    iterations = np.zeros(K, dtype=np.int32)
    residual = np.full(K, np.inf)
    last_step = np.full(K, np.inf)

    def iterate(rows: np.ndarray, final: bool) -> np.ndarray:
        """One Newton iteration on ``rows``; returns the mask of rows that keep running."""
        with np.errstate(all="ignore"):  # in every thread: errstate is thread-local
            return _iterate(rows, final)

    def _iterate(rows: np.ndarray | slice, final: bool) -> np.ndarray:
        sub = system if isinstance(rows, slice) and rows == slice(0, K) else system.take(rows)
        xa = x[rows]
        du, r = sub.newton_step(xa)  # r is the residual at xa
        rn = sub.scaled_residual(xa, r)
        residual[rows] = rn
        finite = np.isfinite(rn) & np.all(np.isfinite(xa), axis=1)
        done = finite & (rn < options.tol) & (last_step[rows] < options.eps)
        idx = _indices(rows, K)
        status[idx[done]] = NewtonStatus.CONVERGED
        status[idx[~finite]] = NewtonStatus.NONFINITE
        keep = finite & ~done
        if not final:
            last_step[rows] = np.max(np.abs(du) / sub.variable_scale(xa), axis=1)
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
            if threads and len(parts) > 1:
                keeps = list(_pool().map(lambda rows: iterate(rows, final), parts))
            else:
                keeps = [iterate(rows, final) for rows in parts]
            active = np.concatenate([_indices(rows, K)[k] for rows, k in zip(parts, keeps)])
    if options.admissible:
        conv = status == NewtonStatus.CONVERGED
        if conv.any():
            ok = system.admissible(x)
            status[conv & ~ok] = NewtonStatus.INADMISSIBLE
    return NewtonResult(x=x, status=status, iterations=iterations, residual=residual)
