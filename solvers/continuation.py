"""Robust ground truth: homotopy continuation that needs no good initial guess (paper IV).

IK: the material homotopy of the paper. At t = 0 the cable weight is ``w * 10^-decades`` and
the stiffness ``EA * 10^decades``, so the rigid guess S_r is (almost) exact; ``t`` then moves
to 1 in adaptive steps with a secant predictor and a short Newton corrector, shrinking the
step where the corrector fails. Every problem carries its own t and step (batched).

DK: a length homotopy that reuses the IK. A start pose B0 (the rigid pose, clipped into the
workspace) is solved exactly by the IK continuation, giving lengths L0(B0); the DK is then
tracked from L0(B0) to the target lengths. Along the path the pose must stay admissible
(below the winches, away from the vertical planes, tensions below ``max_strain * EA``): a
path that leaves that set means the target lengths have no admissible equilibrium (status
*invalid*), while a corrector that stalls inside it is a solver failure (status *failed*).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .guesses import rigid_ik, rigid_pose
from .newton import NewtonOptions, newton
from .robot import Robot
from .systems import DKSystem, IKSystem, System, geometry

__all__ = ["ContinuationOptions", "TrackResult", "track", "solve_ik_robust", "solve_dk_robust"]


@dataclass(frozen=True)
class ContinuationOptions:
    """decades: orders of magnitude of the material homotopy (w / 10^d, EA * 10^d at t=0).
    first_step, min_step, max_step: bounds of the adaptive step in t.
    corrector_iter: Newton iterations allowed per step.
    max_steps: steps per problem before it is declared failed.
    max_strain: tension cap of the admissible set, as a strain (tension / EA).
    margin: relative distance (to the robot size) under which a DK path point counts as
        having reached the workspace boundary.
    """

    decades: float = 6.0
    first_step: float = 0.05
    min_step: float = 1e-6
    max_step: float = 0.25
    corrector_iter: int = 8
    max_steps: int = 2000
    max_strain: float = 0.05
    margin: float = 1e-4


@dataclass
class TrackResult:
    """x (K, n) at t = 1 where ``ok``; ``ok`` (K,); ``boundary`` (K,) the path stopped at the
    admissible set's boundary; ``t`` (K,) last accepted parameter; ``steps`` (K,)."""

    x: np.ndarray
    ok: np.ndarray
    boundary: np.ndarray
    t: np.ndarray
    steps: np.ndarray


def track(
    system_at: Callable[[np.ndarray, np.ndarray], System],
    x0: np.ndarray,
    options: ContinuationOptions = ContinuationOptions(),
    outside: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    newton_options: NewtonOptions = NewtonOptions(),
) -> TrackResult:
    """Follow the roots of ``system_at(idx, t)`` from t = 0 (where ``x0`` solves it) to t = 1.

    ``system_at(idx, t)`` builds the systems of problems ``idx`` at parameters ``t`` (len(idx),).
    ``outside(x, idx)`` flags accepted points that left the admissible set (stop there).
    """
    K = len(x0)
    x = np.array(x0, dtype=float, copy=True)
    x_prev = x.copy()
    t = np.zeros(K)
    t_prev = np.zeros(K)
    dt = np.full(K, options.first_step)
    steps = np.zeros(K, dtype=int)
    ok = np.zeros(K, dtype=bool)
    boundary = np.zeros(K, dtype=bool)
    active = np.arange(K)
    corr = NewtonOptions(max_iter=options.corrector_iter, tol=newton_options.tol,
                         eps=newton_options.eps, admissible=True)
    while len(active):
        ta, dta = t[active], dt[active]
        tn = np.minimum(ta + dta, 1.0)
        # secant predictor along the last accepted step
        span = ta - t_prev[active]
        slope = np.where((span > 0)[:, None], (x[active] - x_prev[active]) / np.where(span > 0, span, 1)[:, None], 0)
        guess = x[active] + slope * (tn - ta)[:, None]
        res = newton(system_at(active, tn), guess, corr)
        good = res.converged
        steps[active] += 1
        acc = active[good]
        x_prev[acc], t_prev[acc] = x[acc], t[acc]
        x[acc], t[acc] = res.x[good], tn[good]
        dt[acc] = np.minimum(dt[acc] * 2.0, options.max_step)
        rej = active[~good]
        dt[rej] = dt[rej] * 0.25
        if outside is not None and len(acc):
            out = outside(x[acc], acc)
            boundary[acc[out]] = True
        ok[acc[(t[acc] >= 1.0) & ~boundary[acc]]] = True
        stop = ok[active] | boundary[active] | (dt[active] < options.min_step) | (steps[active] >= options.max_steps)
        active = active[~stop]
    return TrackResult(x=x, ok=ok, boundary=boundary, t=t, steps=steps)


def solve_ik_robust(system: IKSystem, options: ContinuationOptions = ContinuationOptions(),
                    newton_options: NewtonOptions = NewtonOptions()) -> TrackResult:
    """IK of every problem of ``system`` by the material homotopy from the rigid case."""
    robot = system.robot
    w, EA = system.w[:, 0], system.EA[:, 0]

    def at(idx, t):
        tau = 10.0 ** (-options.decades * (1.0 - t))
        return system.take(idx).with_material(w[idx] * tau, EA[idx] / tau)

    x0 = rigid_ik(robot, system.pose, system.M)
    start = newton(at(np.arange(system.K), np.zeros(system.K)), x0, newton_options)
    x0 = np.where(start.converged[:, None], start.x, x0)
    res = track(at, x0, options, newton_options=newton_options)
    res.ok &= start.converged
    return res


def start_pose(robot: Robot, L0: np.ndarray, margin: float = 0.05) -> np.ndarray:
    """A start pose for the DK homotopy: the rigid pose, clipped into the workspace.

    ``margin`` is a fraction of the robot size kept from the vertical planes and the winch plane.
    """
    pose, _ = rigid_pose(robot, L0)
    size = np.ptp(robot.anchors[:, :2], axis=0).max()
    Ah = robot.horizontal_anchors
    ph = robot.pose_dim - 1
    if robot.planar:
        pose[:, 0] = np.clip(pose[:, 0], Ah[0, 0] + margin * size, Ah[1, 0] - margin * size)
    else:
        # pull the horizontal position into the triangle shrunk towards its centroid
        lam = _barycentric(Ah, pose[:, :ph])
        lo = margin * 3.0
        lam = np.clip(lam, lo, None)
        lam /= lam.sum(axis=1, keepdims=True)
        pose[:, :ph] = lam @ Ah
    pose[:, ph] = np.minimum(pose[:, ph], -margin * size)
    return pose


def _barycentric(tri: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (K, 3) of points p (K, 2) in the triangle tri (3, 2)."""
    T = np.stack([tri[0] - tri[2], tri[1] - tri[2]], axis=1)  # (2, 2)
    l12 = np.linalg.solve(T, (p - tri[2]).T).T
    return np.concatenate([l12, 1.0 - l12.sum(axis=1, keepdims=True)], axis=1)


def solve_dk_robust(system: DKSystem, options: ContinuationOptions = ContinuationOptions(),
                    newton_options: NewtonOptions = NewtonOptions()) -> TrackResult:
    """DK of every problem of ``system`` by the length homotopy from an exactly solved IK."""
    robot = system.robot
    N = robot.n_cables
    pose0 = start_pose(robot, system.L0)
    ik = IKSystem(robot, pose0, system.M, system.w[:, 0], system.EA[:, 0])
    ik_res = solve_ik_robust(ik, options, newton_options)
    L0s = ik_res.x[:, :N]
    x0 = np.concatenate([pose0, ik_res.x[:, N:]], axis=1)
    target = system.L0
    size = np.ptp(robot.anchors[:, :2], axis=0).max()
    cap = options.max_strain * system.EA[:, 0]

    def at(idx, t):
        L0 = L0s[idx] + t[:, None] * (target[idx] - L0s[idx])
        return DKSystem(robot, L0, system.M[idx], system.w[idx, 0], system.EA[idx, 0])

    def outside(x, idx):
        s = system.take(idx)
        pose, Fx, Fz = s.split(x)
        h, _, _ = geometry(robot, pose)
        near_plane = pose[:, -1] > -options.margin * size
        if robot.planar:
            near_plane |= np.min(h, axis=1) < options.margin * size
        else:
            lam = _barycentric(robot.horizontal_anchors, pose[:, :2])
            near_plane |= np.min(lam, axis=1) < options.margin
        t_a = np.hypot(Fx, Fz - system.w[idx] * target[idx])
        too_taut = np.max(np.maximum(np.hypot(Fx, Fz), t_a), axis=1) > cap[idx]
        return near_plane | too_taut

    res = track(at, x0, options, outside=outside, newton_options=newton_options)
    res.ok &= ik_res.ok
    return res
