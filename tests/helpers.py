"""Random problems over the workspaces of the physics-core issue (shared by the tests)."""

from __future__ import annotations

import functools

import mpmath
import numpy as np
import pytest

from solvers import load_robot, solve_dk, solve_ik
from solvers.robot import Robot
from solvers.systems import DKSystem, IKSystem
from solvers.validate import barycentric

LD = np.longdouble
#: references that need a wider format than binary64 (x87 extended on x86-64 Linux)
needs_long_double = pytest.mark.skipif(np.finfo(LD).nmant < 63, reason="np.longdouble is binary64 here")
#: the robots and problems the certificate's tests run over, and their box radius
CASES = [("cdpr31", "ik"), ("cdpr31", "dk"), ("cdpr21", "ik"), ("cdpr21", "dk")]
EPS = 1e-8


def random_poses(robot: Robot, n: int, rng: np.random.Generator, plane_distance: float = 0.05) -> np.ndarray:
    """3-1: inside the triangle (a quarter of them within 0.05..0.5 m of a vertical plane),
    z in [-25, -2]; 2-1 (d = 10): x in [0.05, 9.95], z in [-5, -0.5]."""
    if robot.planar:
        d = robot.anchors[1, 0]
        x = rng.uniform(0.005 * d, 0.995 * d, n)
        return np.column_stack([x, rng.uniform(-5.0, -0.5, n)])
    A = robot.horizontal_anchors
    pts = []
    while sum(len(p) for p in pts) < n:
        xy = rng.uniform(A.min(axis=0), A.max(axis=0), (4 * n, 2))
        lam = barycentric(robot, xy)
        # distance to the sides: barycentric coordinate times the triangle's height on that side
        heights = 2 * _area(A) / np.array([np.linalg.norm(A[2] - A[1]), np.linalg.norm(A[2] - A[0]), np.linalg.norm(A[1] - A[0])])
        dist = lam * heights
        pts.append(xy[np.all(dist >= plane_distance, axis=1)])
    xy = np.concatenate(pts)[:n]
    near = rng.random(n) < 0.25
    if near.any():  # pull a quarter of them to 0.05..0.5 m from a random side
        side = rng.integers(0, 3, near.sum())
        target = rng.uniform(plane_distance, 0.5, near.sum())
        lam = barycentric(robot, xy[near])
        rows = np.arange(near.sum())
        lam_side = target / heights[side]
        rest = 1.0 - lam_side
        others = lam.copy()
        others[rows, side] = 0.0
        others = others / others.sum(axis=1, keepdims=True) * rest[:, None]
        others[rows, side] = lam_side
        xy[near] = others @ A
    return np.column_stack([xy, rng.uniform(-25.0, -2.0, n)])


def random_masses(robot: Robot, n: int, rng: np.random.Generator) -> np.ndarray:
    """Log-uniform: 3-1 0.01..500 kg, 2-1 0.1..200 kg."""
    lo, hi = (0.1, 200.0) if robot.planar else (0.01, 500.0)
    return np.exp(rng.uniform(np.log(lo), np.log(hi), n))


def _area(A: np.ndarray) -> float:
    return 0.5 * abs((A[1, 0] - A[0, 0]) * (A[2, 1] - A[0, 1]) - (A[2, 0] - A[0, 0]) * (A[1, 1] - A[0, 1]))


def catenary_mp(L0, Fx, Fz, w, EA, dps=60):
    """(h, v) (m) of the catenary in the naive textbook form, evaluated with ``dps`` significant
    digits from the exact values of the floats given (mpmath numbers)."""
    with mpmath.workdps(dps):
        L0, Fx, Fz, w, EA = (mpmath.mpf(a) for a in (L0, Fx, Fz, w, EA))
        h = Fx * L0 / EA + Fx / w * (mpmath.asinh(Fz / Fx) - mpmath.asinh((Fz - w * L0) / Fx))
        v = Fz * L0 / EA - w * L0**2 / (2 * EA) + (mpmath.sqrt(Fx**2 + Fz**2) - mpmath.sqrt(Fx**2 + (Fz - w * L0) ** 2)) / w
        return h, v


@functools.lru_cache(maxsize=None)
def converged_roots(robot_name: str, problem: str, n: int = 400):
    """A system and its converged roots (solve_* without certification) at random problems."""
    robot = load_robot(robot_name)
    rng = np.random.default_rng(2024 + len(robot_name) + (problem == "dk"))
    pose, M = random_poses(robot, n, rng), random_masses(robot, n, rng)
    ik = solve_ik(robot, pose, M, certify=False)
    ok = ik.status == "ok"
    if problem == "ik":
        return IKSystem(robot, pose[ok], M[ok]), ik.x[ok]
    L0, M = ik.x[ok, :robot.n_cables], M[ok]
    dk = solve_dk(robot, L0, M, certify=False)
    ok = dk.status == "ok"
    return DKSystem(robot, L0[ok], M[ok]), dk.x[ok]
