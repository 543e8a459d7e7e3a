"""Batched Newton iterations over K independent problems with per-problem masks.

Only the problems still running are evaluated at each iteration (their sub-batch is taken
with :meth:`System.take`), so the cost follows the number of unconverged rows.
"""

from __future__ import annotations

import enum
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


def newton(system: System, x0: np.ndarray, options: NewtonOptions = NewtonOptions()) -> NewtonResult:
    """Run Newton from ``x0`` (K, n) on every problem of ``system``.

    A problem converges when, after a step, its scaled residual is below ``tol`` and the
    step was below ``eps``; it fails when ``max_iter`` steps do not get there, when an
    iterate is non-finite, or (``admissible``) when the root is non-physical.
    """
    x = np.array(x0, dtype=float, copy=True)
    K = len(x)
    status = np.full(K, NewtonStatus.MAX_ITER, dtype=np.int8)
    iterations = np.zeros(K, dtype=np.int32)
    residual = np.full(K, np.inf)
    active = np.arange(K)
    sub = system
    with np.errstate(all="ignore"):
        bad = ~np.all(np.isfinite(x), axis=1)
        status[bad] = NewtonStatus.NONFINITE
        if bad.any():
            active = active[~bad]
            sub = system.take(active)
        for _ in range(options.max_iter):
            if len(active) == 0:
                break
            xa = x[active]
            du, _ = sub.newton_step(xa)
            xn = xa + du
            iterations[active] += 1
            rn = sub.scaled_residual(xn)
            step = np.max(np.abs(du) / sub.variable_scale(xn), axis=1)
            finite = np.isfinite(rn) & np.all(np.isfinite(xn), axis=1)
            done = finite & (rn < options.tol) & (step < options.eps)
            x[active] = np.where(finite[:, None], xn, xa)
            residual[active] = rn
            status[active[done]] = NewtonStatus.CONVERGED
            status[active[~finite]] = NewtonStatus.NONFINITE
            keep = finite & ~done
            if not keep.all():
                active = active[keep]
                sub = sub.take(keep)
    if options.admissible:
        conv = status == NewtonStatus.CONVERGED
        if conv.any():
            ok = system.admissible(x)
            status[conv & ~ok] = NewtonStatus.INADMISSIBLE
    return NewtonResult(x=x, status=status, iterations=iterations, residual=residual)
