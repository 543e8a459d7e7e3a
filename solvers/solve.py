"""One entry point for batches of IK and DK problems (in the spirit of scipy.optimize.root)."""

from __future__ import annotations

import dataclasses

import numpy as np

from .continuation import ContinuationOptions
from .newton import NewtonOptions
from .robot import Robot
from .strategy import SolveResult, Strategy

__all__ = ["solve", "solve_ik", "solve_dk"]


def solve(problem: str, robot: Robot, X, strategy: Strategy | None = None, fallback: bool = True,
          certify: bool = True, newton: NewtonOptions | None = None,
          continuation: ContinuationOptions = ContinuationOptions()) -> SolveResult:
    """Solve the ``problem`` ("ik" | "dk") of every row of ``X`` (K, n_in).

    Columns of X are :func:`~solvers.problem.input_names` (IK: ``x, [y,] z, M`` in m and kg;
    DK: ``L0_1..L0_N`` in m, ``M``). Without a strategy the guess is S_r; the robust
    continuation solver is the fallback unless ``fallback=False``. Bad rows are reported with
    ``status='invalid'`` and a message; nothing raises for bad values.
    """
    if strategy is None:
        strategy = Strategy(problem=problem, robot=robot.name, cable=robot.cable.name,
                            newton=NewtonOptions() if newton is None else newton)
    elif newton is not None:  # the caller's strategy stays as it is
        strategy = dataclasses.replace(strategy, newton=newton)
    if strategy.problem != problem:
        raise ValueError(f"strategy solves {strategy.problem!r}, not {problem!r}")
    return strategy.solve(X, robot=robot, fallback=fallback, certify=certify, continuation=continuation)


def solve_ik(robot: Robot, pose, M, **kwargs) -> SolveResult:
    """IK of poses (K, pose_dim) (m) with load masses M (K,) (kg). See :func:`solve`."""
    pose = np.atleast_2d(np.asarray(pose, dtype=float))
    M = np.broadcast_to(np.asarray(M, dtype=float), (len(pose),))
    return solve("ik", robot, np.column_stack([pose, M]), **kwargs)


def solve_dk(robot: Robot, L0, M, **kwargs) -> SolveResult:
    """DK of unstretched lengths L0 (K, N) (m) with load masses M (K,) (kg). See :func:`solve`."""
    L0 = np.atleast_2d(np.asarray(L0, dtype=float))
    M = np.broadcast_to(np.asarray(M, dtype=float), (len(L0),))
    return solve("dk", robot, np.column_stack([L0, M]), **kwargs)
