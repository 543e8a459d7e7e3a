"""Mass limit of the 2-1 robot (paper V.A.2).

At a pose, the sagging cable k (the one farther from B horizontally) dips below B exactly
when Fz_k > 0; as M grows Fz_k decreases, and the mass at which Fz_k = 0 (its lowest point
reaches B's altitude) solves the system S_M (:class:`~solvers.systems.MassLimitSystem`).
Over the workspace x in [x_min, d - x_min], z in [-d/2, -1] the limit M_l(d, x_min) is the
largest such mass: above it no cable dips below B anywhere in the workspace.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from .newton import NewtonOptions, newton
from .robot import G, Robot
from .systems import MassLimitSystem, geometry

__all__ = ["sagging_cable", "mass_limit_guess", "mass_at_pose", "MassAtPose", "workspace_mass_limit"]


def sagging_cable(robot: Robot, x: np.ndarray) -> np.ndarray:
    """0-based index of the cable farther from B horizontally (K,); cable 2 at x = d/2."""
    d = robot.anchors[1, 0]
    return np.where(np.asarray(x) <= 0.5 * d, 1, 0)


def _vertex_parameter(h: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Catenary parameter a > 0 with a (cosh(h/a) - 1) = depth (vectorized bisection in log a)."""
    lo, hi = np.log(h * 1e-4), np.log(h * 1e6)
    with np.errstate(over="ignore"):
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            a = np.exp(mid)
            too_deep = a * (np.cosh(h / a) - 1.0) > depth
            lo, hi = np.where(too_deep, mid, lo), np.where(too_deep, hi, mid)
    return np.exp(0.5 * (lo + hi))


def mass_limit_guess(robot: Robot, pose: np.ndarray, sagging: np.ndarray) -> np.ndarray:
    """Guess for S_M: cable k an inextensible catenary with its vertex at B, cable j straight."""
    pose = np.atleast_2d(pose)
    K = len(pose)
    h, _, v = geometry(robot, pose)
    rows = np.arange(K)
    k, j = sagging, 1 - sagging
    w = robot.cable.w
    a = _vertex_parameter(h[rows, k], -v[rows, k])
    Fx = w * a
    L0 = np.empty((K, 2))
    L0[rows, k] = a * np.sinh(h[rows, k] / a)
    L0[rows, j] = np.hypot(h[rows, j], v[rows, j])
    Fz = np.zeros((K, 2))
    Fz[rows, j] = Fx * v[rows, j] / h[rows, j]
    M = -Fz[rows, j] / G
    return np.concatenate([L0, np.stack([Fx, Fx], axis=1), Fz, M[:, None]], axis=1)


@dataclass
class MassAtPose:
    """M (K,) the mass limit at each pose (NaN where Newton failed), the S_M solutions
    u (K, 7), ``converged`` (K,), ``iterations`` (K,), ``sagging`` (K,) 0-based cable k."""

    M: np.ndarray
    u: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray
    sagging: np.ndarray


def mass_at_pose(robot: Robot, pose, options: NewtonOptions = NewtonOptions(max_iter=60)) -> MassAtPose:
    """Mass at which the sagging cable's lowest point reaches B, at poses (K, 2)."""
    pose = np.atleast_2d(np.asarray(pose, dtype=float))
    k = sagging_cable(robot, pose[:, 0])
    system = MassLimitSystem(robot, pose, k)
    res = newton(system, mass_limit_guess(robot, pose, k), options)
    M = np.where(res.converged, res.x[:, 6], np.nan)
    return MassAtPose(M=M, u=res.x, converged=res.converged, iterations=res.iterations, sagging=k)


def workspace_mass_limit(robot: Robot, x_min: float, n_grid: int = 41) -> tuple[float, float, float]:
    """M_l(d, x_min) and where it is attained: ``(M_l, x, z)``.

    The workspace is x in [x_min, d - x_min], z in [-d/2, -1]; by the mirror symmetry of the
    robot only x <= d/2 is searched: a grid, then a bounded local refinement of its best point.
    """
    d = robot.anchors[1, 0]
    if not 0 < x_min < 0.5 * d:
        raise ValueError(f"x_min must lie in (0, d/2) = (0, {0.5 * d}), got {x_min}")
    z_lo, z_hi = -0.5 * d, -1.0
    if not z_lo < z_hi:
        raise ValueError(f"the workspace z in [-d/2, -1] is empty for d = {d}")
    xs = np.linspace(x_min, 0.5 * d, n_grid)
    zs = np.linspace(z_lo, z_hi, n_grid)
    X, Z = np.meshgrid(xs, zs, indexing="ij")
    M = mass_at_pose(robot, np.stack([X.ravel(), Z.ravel()], axis=1)).M
    best = int(np.nanargmax(M))
    x0 = np.array([X.ravel()[best], Z.ravel()[best]])

    def neg_mass(p):
        m = mass_at_pose(robot, p[None]).M[0]
        return -m if np.isfinite(m) else 0.0

    opt = minimize(neg_mass, x0, method="L-BFGS-B", bounds=[(x_min, 0.5 * d), (z_lo, z_hi)])
    if -opt.fun >= M[best]:
        return float(-opt.fun), float(opt.x[0]), float(opt.x[1])
    return float(M[best]), float(x0[0]), float(x0[1])
