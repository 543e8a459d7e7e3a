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
from .systems import DKSystem, IKSystem, System
from .validate import barycentric

__all__ = ["ContinuationOptions", "TrackResult", "track", "solve_ik_robust", "solve_dk_robust"]


@dataclass(frozen=True)
class ContinuationOptions:
    """decades: orders of magnitude of the material homotopy (w / 10^d, EA * 10^d at t=0).
    first_step, min_step, max_step: bounds of the adaptive step in t.
    corrector_iter: Newton iterations allowed per step.
    max_steps: steps per problem before it is declared failed.
    margin: height (relative to the robot size) below the winch plane under which a DK
        path point counts as having reached the boundary of the admissible set.
    """

    decades: float = 6.0
    first_step: float = 0.05
    min_step: float = 1e-6
    max_step: float = 0.25
    corrector_iter: int = 8
    max_steps: int = 2000
    margin: float = 1e-4


@dataclass
class TrackResult:
    """x (K, n) at t = 1 where ``ok``; ``ok`` (K,); ``boundary`` (K,) the path stopped at the
    admissible set's boundary; ``t`` (K,) last accepted parameter; ``steps`` (K,) Newton
    calls (continuation steps); ``iterations`` (K,) Newton iterations over all steps."""

    x: np.ndarray
    ok: np.ndarray
    boundary: np.ndarray
    t: np.ndarray
    steps: np.ndarray
    iterations: np.ndarray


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
    iterations = np.zeros(K, dtype=int)
    ok = np.zeros(K, dtype=bool)
    boundary = np.zeros(K, dtype=bool)
    active = np.arange(K)
    # plain Newton correctors: the predicted points follow the path, which may start at a
    # slack leg (Fx = 0) or B below a winch, where interior Newton's start would move them
    corr = NewtonOptions(max_iter=options.corrector_iter, tol=newton_options.tol,
                         eps=newton_options.eps, admissible=True, interior=None)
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
        iterations[active] += res.iterations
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
    return TrackResult(x=x, ok=ok, boundary=boundary, t=t, steps=steps, iterations=iterations)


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


def start_pose(robot: Robot, L0: np.ndarray, margin: float = 0.01) -> np.ndarray:
    """A start pose for the DK homotopy: the rigid pose with 0 to N-1 slack legs (paper IV).

    Candidates, in order: all legs taut (the lower sphere intersection with positive rigid
    tensions); two taut legs (the lowest point of their circle, 3-1); one taut leg (B hanging
    below its winch); the first whose slack legs are not longer than their chords wins.
    The pose is then pulled into the workspace by ``margin`` (a fraction of the robot size,
    in barycentric coordinates for 3-1) so that its IK is well posed.
    """
    L0 = np.atleast_2d(L0)
    K, N = L0.shape
    A = robot.anchors
    pose, found = rigid_pose(robot, L0)
    ph = robot.pose_dim - 1
    with np.errstate(all="ignore"):
        found &= np.all(rigid_ik(robot, pose, np.ones(K))[:, N:2 * N] > 0, axis=1)
    for taut in _taut_sets(N):
        B, ok = _hanging_point(A, L0, taut)
        slack = [k for k in range(N) if k not in taut]
        for k in slack:
            ok &= np.linalg.norm(B - A[k], axis=1) <= L0[:, k]
        use = ok & ~found
        coords = B[:, [0, 2]] if robot.planar else B
        pose[use] = coords[use]
        found |= ok
    size = np.ptp(A[:, :2], axis=0).max()
    Ah = robot.horizontal_anchors
    if robot.planar:
        pose[:, 0] = np.clip(pose[:, 0], Ah[0, 0] + margin * size, Ah[1, 0] - margin * size)
    else:
        lam = np.clip(barycentric(robot, pose[:, :ph]), 0.0, None)
        lam = lam / lam.sum(axis=1, keepdims=True) * (1.0 - N * margin) + margin
        pose[:, :ph] = lam @ Ah
    pose[:, ph] = np.minimum(pose[:, ph], -margin * size)
    return pose


def _taut_sets(N: int) -> list[tuple[int, ...]]:
    """Sets of taut legs with 1 to N-1 members, larger sets first."""
    from itertools import combinations

    return [c for n in range(N - 1, 0, -1) for c in combinations(range(N), n)]


def _hanging_point(A: np.ndarray, L0: np.ndarray, taut: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Lowest point (K, 3) reachable with straight legs ``taut`` (1 or 2 of them) and a flag."""
    K = len(L0)
    if len(taut) == 1:
        i = taut[0]
        B = np.tile(A[i], (K, 1))
        B[:, 2] -= L0[:, i]
        return B, np.ones(K, dtype=bool)
    i, j = taut
    d = np.linalg.norm(A[j] - A[i])
    e = (A[j] - A[i]) / d
    a = (L0[:, i] ** 2 - L0[:, j] ** 2 + d * d) / (2 * d)  # distance from A_i to the circle centre
    r2 = L0[:, i] ** 2 - a * a
    ok = (r2 > 0) & (a > 0) & (a < d)  # the lowest point lies between the winches: both legs pull
    B = A[i] + a[:, None] * e
    B[:, 2] -= np.sqrt(np.where(ok, r2, 0.0))
    return B, ok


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

    def at(idx, t):
        L0 = L0s[idx] + t[:, None] * (target[idx] - L0s[idx])
        return DKSystem(robot, L0, system.M[idx], system.w[idx, 0], system.EA[idx, 0], system.max_strain)

    def outside(x, idx):
        s = at(idx, np.ones(len(idx)))
        near_winch_plane = x[:, robot.pose_dim - 1] > -options.margin * size
        too_taut = s.max_tension(x) > 0.99 * system.max_strain * s.EA[:, 0]
        return near_winch_plane | too_taut

    res = track(at, x0, options, outside=outside, newton_options=newton_options)
    res.ok &= ik_res.ok
    return res
