"""The fused Newton kernels (batched cable-major arrays, single problems on Python floats)
against the generic path through System.newton_step: the same problems give the same bits."""

import numpy as np
import pytest

from solvers import load_robot
from solvers.guesses import rigid_ik
from solvers.newton import NewtonStatus, newton
from solvers.problem import make_system

from helpers import random_masses, random_poses


def _problems(robot_name: str, n: int, seed: int = 3):
    robot = load_robot(robot_name)
    rng = np.random.default_rng(seed)
    X = np.column_stack([random_poses(robot, n, rng), random_masses(robot, n, rng)])
    system = make_system(robot, "ik", X)
    x0 = rigid_ik(robot, X[:, :-1], X[:, -1])
    return system, x0


def _generic(system, x0, **kw):
    system.newton_kernel = lambda: None  # instance attribute: this system only
    return newton(system, x0, **kw)


@pytest.mark.parametrize("robot_name, n, chunk", [("cdpr21", 3000, 512), ("cdpr31", 3000, 512),
                                                  ("cdpr31", 24_000, 8192)])  # the last on threads
def test_kernel_matches_the_generic_newton_path(robot_name, n, chunk):
    system, x0 = _problems(robot_name, n)
    assert system.newton_kernel() is not None
    fused = newton(system, x0, chunk=chunk)  # several chunks, deferred tails merged
    plain = _generic(system.take(np.arange(len(x0))), x0)
    assert (fused.status == NewtonStatus.CONVERGED).mean() > 0.5
    np.testing.assert_array_equal(fused.status, plain.status)
    np.testing.assert_array_equal(fused.iterations, plain.iterations)
    ok = fused.converged
    np.testing.assert_allclose(fused.x[ok], plain.x[ok], rtol=1e-12, atol=1e-12)
    # a converged root is a root: residuals of the system itself, not of the kernel
    sub = system.take(np.flatnonzero(ok))
    assert np.all(sub.scaled_residual(fused.x[ok]) < 1e-9)
    np.testing.assert_array_equal(fused.residual[ok], sub.scaled_residual(fused.x[ok]))


@pytest.mark.parametrize("robot_name", ["cdpr21", "cdpr31"])
def test_single_problems_on_floats_match_the_batch(robot_name):
    system, x0 = _problems(robot_name, 60, seed=5)
    batch = newton(system, x0)
    for j in range(len(x0)):
        one = newton(system.take(np.array([j])), x0[j:j + 1])
        assert one.status[0] == batch.status[j] and one.iterations[0] == batch.iterations[j]
        np.testing.assert_array_equal(one.x[0], batch.x[j])


def test_non_finite_start_fails_row_by_row():
    system, x0 = _problems("cdpr31", 8)
    x0[2] = np.nan
    x0[5, 0] = 0.0  # zero length: divisions by zero, on floats and on arrays
    for K in (1, 8):
        rows = np.arange(K) if K == 8 else np.array([2])
        res = newton(system.take(rows), x0[rows])
        assert res.status[np.flatnonzero(rows == 2)[0]] == NewtonStatus.NONFINITE
        assert res.converged.sum() >= K - 2
