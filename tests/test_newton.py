"""The fused Newton kernels (batched cable-major arrays, single problems on Python floats)
against the generic path through System.newton_step: the same problems give the same bits."""

import numpy as np
import pytest

from solvers import load_robot
from solvers.guesses import rigid_dk, rigid_ik
from solvers.newton import NewtonOptions, NewtonStatus, newton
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


PLAIN, INTERIOR = NewtonOptions(interior=None), NewtonOptions(interior=0.5)
both_newtons = pytest.mark.parametrize("options", [PLAIN, INTERIOR], ids=["plain", "interior"])


@both_newtons
@pytest.mark.parametrize("robot_name, n, chunk", [("cdpr21", 3000, 512), ("cdpr31", 3000, 512),
                                                  ("cdpr31", 24_000, 8192)])  # the last on threads
def test_kernel_matches_the_generic_newton_path(robot_name, n, chunk, options):
    system, x0 = _problems(robot_name, n)
    assert system.newton_kernel() is not None
    fused = newton(system, x0, options, chunk=chunk, threads=True)  # several chunks, deferred tails merged
    plain = _generic(system.take(np.arange(len(x0))), x0, options=options)
    assert (fused.status == NewtonStatus.CONVERGED).mean() > 0.5
    np.testing.assert_array_equal(fused.status, plain.status)
    np.testing.assert_array_equal(fused.iterations, plain.iterations)
    ok = fused.converged
    np.testing.assert_allclose(fused.x[ok], plain.x[ok], rtol=1e-12, atol=1e-12)
    # a converged root is a root: residuals of the system itself, not of the kernel
    sub = system.take(np.flatnonzero(ok))
    assert np.all(sub.scaled_residual(fused.x[ok]) < 1e-9)
    np.testing.assert_array_equal(fused.residual[ok], sub.scaled_residual(fused.x[ok]))


@both_newtons
@pytest.mark.parametrize("robot_name", ["cdpr21", "cdpr31"])
def test_single_problems_on_floats_match_the_batch(robot_name, options):
    system, x0 = _problems(robot_name, 60, seed=5)
    batch = newton(system, x0, options)
    for j in range(len(x0)):
        one = newton(system.take(np.array([j])), x0[j:j + 1], options)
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


@pytest.mark.parametrize("robot_name, plain_max, interior_min", [("cdpr21", 0.95, 0.97), ("cdpr31", 0.6, 0.98)])
def test_interior_newton_keeps_to_the_admissible_region_and_finds_the_same_roots(robot_name, plain_max,
                                                                                 interior_min):
    """DK from S_r over the physics-core workspace: plain Newton often crosses to Fx < 0 and
    converges to mirrored, non-physical roots (or starts from a rigid pose outside the winches'
    span, as for about half the 2-1 rows); interior Newton starts B between the winches and never
    leaves Fx > 0, z < 0: it solves nearly every row, and where both converge they agree."""
    robot = load_robot(robot_name)
    rng = np.random.default_rng(8)
    pose, M = random_poses(robot, 2000, rng), random_masses(robot, 2000, rng)
    ik = newton(make_system(robot, "ik", np.column_stack([pose, M])), rigid_ik(robot, pose, M))
    ok = ik.converged
    N = robot.n_cables
    L0, pose, M = ik.x[ok, :N], pose[ok], M[ok]
    system = make_system(robot, "dk", np.column_stack([L0, M]))
    x0 = rigid_dk(robot, L0, M)
    plain, inside = newton(system, x0, PLAIN), newton(system, x0, INTERIOR)
    assert plain.converged.mean() < plain_max and inside.converged.mean() > interior_min
    assert not np.any(inside.status == NewtonStatus.INADMISSIBLE)
    both = plain.converged & inside.converged
    np.testing.assert_allclose(inside.x[both], plain.x[both], rtol=1e-8, atol=1e-8)
    good = inside.converged
    p = robot.pose_dim
    np.testing.assert_allclose(inside.x[good, :p], pose[good], rtol=1e-8, atol=1e-8)  # the IK's pose
    assert system.take(np.flatnonzero(good)).scaled_residual(inside.x[good]).max() < 1e-9


def test_dk_start_moves_between_the_winches():
    """A DK guess with B outside the winches' span (2-1) or triangle (3-1) starts inside it,
    with the straight-leg forces of the moved pose; a guess inside is only sign-clamped."""
    from solvers.systems import POSE_MARGIN
    from solvers.validate import barycentric

    for robot_name, L0 in (("cdpr21", [[1.5, 26.2]]), ("cdpr31", [[3.0, 30.0, 30.0]])):
        robot = load_robot(robot_name)
        system = make_system(robot, "dk", np.column_stack([L0, [40.0]]))
        u = rigid_dk(robot, L0, [40.0])
        ph = robot.pose_dim - 1
        P, q = robot.barycentric_map
        assert (u[:, :ph] @ P + q).min() < 0  # the rigid pose lies outside
        moved = u.copy()
        system.move_inside(moved, 1e-2)
        lam = moved[:, :ph] @ P + q
        assert lam.min() >= POSE_MARGIN - 1e-12
        if not robot.planar:
            np.testing.assert_allclose(barycentric(robot, moved[:, :2]), lam)
        assert np.all(moved[:, ph + 1:ph + 1 + robot.n_cables] > 0)  # pulling legs at the moved pose
        inside = newton(system, u, INTERIOR)
        assert inside.converged.all()


def test_interior_steps_stop_short_of_the_bounds():
    """A step that would cross a bound is cut to tau of the way to it; others are kept."""
    from solvers.newton import _cut_step1
    from solvers.systems import boundary_fraction as _boundary_fraction, bounded_rows as _bounded

    signs = np.array([1.0, -1.0, 0.0])  # u_0 > 0, u_1 < 0, u_2 free
    u = np.array([[2.0, 1.0], [-1.0, -1.0], [5.0, 5.0]])  # (n, k): two problems
    du = np.array([[-4.0, 1.0], [0.5, 0.5], [-100.0, -100.0]])
    assert _bounded(signs) == slice(0, 2) and list(_bounded(np.array([1.0, 0.0, -1.0]))) == [0, 2]
    t = _boundary_fraction(_bounded(signs), u, du, 0.5)
    # problem 0: u_0 would reach 2 - 4 = -2, cut to 2 - 4 t = 1 (half-way to 0); problem 1: u_1
    # goes exactly half-way (-1 -> -0.5), allowed; the free u_2 never limits the step
    np.testing.assert_array_equal(t, [0.25, 1.0])
    for j in range(2):
        one = _cut_step1(_bounded(signs), u[:, j].tolist(), du[:, j].tolist(), 0.5)
        np.testing.assert_array_equal(one, du[:, j] * t[j])
    np.testing.assert_array_equal(_boundary_fraction(_bounded(np.zeros(3)), u, du, 0.5), [1.0, 1.0])


@both_newtons
@pytest.mark.parametrize("robot_name", ["cdpr21", "cdpr31"])
def test_generic_dk_path_is_the_same_in_any_chunks(robot_name, options):
    """The DK runs the generic path: chunks of a few rows (on threads, non-contiguous once
    rows stop, single rows on Python floats) give every row the bits of one chunk."""
    robot = load_robot(robot_name)
    rng = np.random.default_rng(9)
    pose, M = random_poses(robot, 600, rng), random_masses(robot, 600, rng)
    N = robot.n_cables
    L0 = newton(make_system(robot, "ik", np.column_stack([pose, M])), rigid_ik(robot, pose, M)).x[:, :N]
    L0[::5] *= 1.05  # some rows without an admissible root
    system = make_system(robot, "dk", np.column_stack([L0, M]))
    x0 = rigid_dk(robot, L0, M)
    x0[7, 0] = np.nan
    whole = newton(system, x0, options)
    parts = newton(system, x0, options, chunk=5, threads=True)
    assert len(set(whole.status.tolist())) >= 3 and len(set(whole.iterations.tolist())) > 5
    for field in ("x", "status", "iterations", "residual"):
        np.testing.assert_array_equal(getattr(parts, field), getattr(whole, field))


@both_newtons
@pytest.mark.parametrize("robot_name", ["cdpr21", "cdpr31"])
def test_single_dk_problems_on_floats_match_the_batch(robot_name, options):
    """A DK problem alone iterates on Python floats (System.newton_measures1) with the bits of
    its row in a batch: converged, failed and non-finite rows, and rows whose floats divide by
    zero (Fx = 0 for plain Newton), which take the arrays from the start."""
    robot = load_robot(robot_name)
    rng = np.random.default_rng(21)
    pose, M = random_poses(robot, 80, rng), random_masses(robot, 80, rng)
    N, p = robot.n_cables, robot.pose_dim
    L0 = newton(make_system(robot, "ik", np.column_stack([pose, M])), rigid_ik(robot, pose, M)).x[:, :N]
    L0[::7] *= 1.05  # some rows without an admissible root
    system = make_system(robot, "dk", np.column_stack([L0, M]))
    x0 = rigid_dk(robot, L0, M)
    x0[3, p] = 0.0  # Fx_1 = 0: a division by zero on floats
    x0[5, 0] = np.nan
    batch = newton(system, x0, options)
    assert {NewtonStatus.CONVERGED, NewtonStatus.NONFINITE} <= set(batch.status.tolist())
    assert len(set(batch.status.tolist())) >= 3
    for j in range(len(x0)):
        one_system = system.take(np.array([j]))
        assert one_system.newton_measures1() is not None
        one = newton(one_system, x0[j:j + 1], options)
        for field in ("x", "status", "iterations", "residual"):
            np.testing.assert_array_equal(getattr(one, field)[0], getattr(batch, field)[j])
