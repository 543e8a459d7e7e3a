"""End-to-end solves: round trips, robust fallback, certification, invalid rows, mass limit."""

import numpy as np
import pytest

from solvers import load_cable, load_robot, solve_dk, solve_ik
from solvers.cable import lowest_point
from solvers.certify import krawczyk
from solvers.interval import Interval
from solvers.mass_limit import mass_at_pose, workspace_mass_limit
from solvers.newton import NewtonOptions
from solvers.problem import make_system
from solvers.systems import IKSystem
from solvers.validate import PLANE_TOLERANCE, validate_ik

from helpers import random_masses, random_poses

ROBOTS = ["cdpr21", "cdpr31"]


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_ik_dk_ik_round_trip(robot_name):
    robot = load_robot(robot_name)
    rng = np.random.default_rng(10)
    n = 1500
    pose, M = random_poses(robot, n, rng), random_masses(robot, n, rng)
    ik = solve_ik(robot, pose, M)
    assert np.all(ik.status == "ok"), np.unique(ik.message)
    assert ik.residual.max() < 1e-9
    assert ik.certified.all()
    N = robot.n_cables
    dk = solve_dk(robot, ik.x[:, :N], M)
    ok = dk.status == "ok"
    # lengths whose equilibrium needs more than max_strain (5 %) are reported invalid, never silently
    assert np.all(ok | (dk.status == "invalid")), np.unique(dk.message[~ok])
    assert ok.mean() > 0.995
    assert dk.residual[ok].max() < 1e-9
    np.testing.assert_allclose(dk.x[ok, :robot.pose_dim], pose[ok], rtol=1e-8, atol=1e-8)
    back = solve_ik(robot, dk.x[ok, :robot.pose_dim], M[ok])
    np.testing.assert_allclose(back.x[:, :N], ik.x[ok, :N], rtol=1e-8)
    # every row's full solution satisfies the system to 1e-9 (relative)
    sys = make_system(robot, "ik", np.column_stack([pose, M]))
    assert sys.scaled_residual(ik.x).max() < 1e-9


def test_robust_fallback_solves_where_rigid_guess_fails():
    """Tiny loads with long cables near the planes of the prism defeat plain Newton from S_r
    (the fallback solves those rows); interior Newton from S_r solves them all."""
    robot = load_robot("cdpr31")
    rng = np.random.default_rng(11)
    pose = random_poses(robot, 3000, rng)
    M = np.full(3000, 0.01)
    plain = NewtonOptions(interior=None)
    alone = solve_ik(robot, pose, M, fallback=False, certify=False, newton=plain)
    full = solve_ik(robot, pose, M, certify=False, newton=plain)
    failed = alone.status == "failed"
    assert failed.sum() > 10
    assert np.all(full.status == "ok")
    assert set(full.guess[failed]) == {"robust"}
    assert np.all(full.newton_calls[failed] > 1)
    interior = solve_ik(robot, pose, M, fallback=False, certify=False)
    assert np.all(interior.status == "ok") and set(interior.guess) == {"S_r"}
    np.testing.assert_allclose(interior.x, full.x, rtol=1e-8)  # the same (unique) roots


def test_mirror_symmetry_of_the_2_1_robot():
    robot = load_robot("cdpr21")
    rng = np.random.default_rng(12)
    pose, M = random_poses(robot, 300, rng), random_masses(robot, 300, rng)
    mirrored = np.column_stack([10.0 - pose[:, 0], pose[:, 1]])
    a, b = solve_ik(robot, pose, M).x, solve_ik(robot, mirrored, M).x
    swap = [1, 0, 3, 2, 5, 4]
    np.testing.assert_allclose(a, b[:, swap], rtol=1e-9)


def test_invalid_rows_are_reported_and_the_rest_is_solved():
    robot = load_robot("cdpr31")
    pose = np.array([[10, 5, -3], [np.nan, 5, -3], [10, 5, -3], [10, 0, -3], [30, 5, -3], [10, 5, 1],
                     [5, 10, -3], [10, 5, -3], [10, 5, -3]], dtype=float)
    M = np.array([1, 1, -1, 1, 1, 1, 1, np.inf, 0])
    res = solve_ik(robot, pose, M)
    assert list(res.status) == ["ok", "invalid", "invalid", "invalid", "invalid", "invalid", "invalid",
                                "invalid", "invalid"]
    msg = list(res.message)
    assert "non-finite" in msg[1] and "M must be > 0" in msg[2]
    assert "vertical plane through A1 and A2" in msg[3] and "outside the prism" in msg[4]
    assert "below the winch plane" in msg[5] and "vertical plane through A1 and A3" in msg[6]
    assert "non-finite" in msg[7] and "M must be > 0" in msg[8]
    assert np.isnan(res.x[1:]).all() and np.isfinite(res.x[0]).all()


def test_invalid_2_1_rows():
    robot = load_robot("cdpr21")
    res = solve_ik(robot, [[0.0, -2.0], [10.0, -2.0], [-1.0, -2.0], [5.0, -2.0]], [1, 1, 1, 1])
    assert list(res.status) == ["invalid", "invalid", "invalid", "ok"]
    assert "below winch 1" in res.message[0] and "below winch 2" in res.message[1]
    assert "outside the span" in res.message[2]


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_single_rows_validate_as_in_the_batch(robot_name):
    """One row (checked on Python floats when valid) gets the verdict and message of the batch,
    for valid poses, every invalid case and poses within rounding of the plane tolerance."""
    robot = load_robot(robot_name)
    rng = np.random.default_rng(3)
    A = robot.pose_anchors
    pose = random_poses(robot, 30, rng)
    bad = [np.full(robot.pose_dim, np.nan), A[0] - np.eye(robot.pose_dim)[-1],  # NaN, below winch 1
           pose[0] * np.r_[np.ones(robot.pose_dim - 1), -1.0]]  # above the winch plane
    size = float(np.ptp(A[:, 0]))
    edge = []  # the first winch's vertical plane (2-1) or the plane through A1 and A2 (3-1), nudged by ~ the tolerance
    for k in (-2.0, -1.0, 0.5, 1.0, 1.5, 2.0, 1e3):
        if robot.planar:
            edge.append([A[0, 0] + k * PLANE_TOLERANCE * size, -2.0])
        else:
            mid = 0.5 * (A[0] + A[1])
            inward = (A[2] - mid) / np.linalg.norm(A[2] - mid)
            edge.append(mid + k * PLANE_TOLERANCE * size * inward - [0, 0, 2.0])
    pose = np.concatenate([pose, bad, edge])
    M = np.concatenate([random_masses(robot, 30, rng), [1.0, 1.0, 1.0], np.ones(len(edge))])
    M[[0, 1, 2]] = [0.0, -1.0, np.inf]
    valid, message = validate_ik(robot, pose, M)
    assert valid[3:30].all() and not valid[:3].any() and not valid[30:33].any()
    assert valid[30 + len(bad):].any() and not valid[30 + len(bad):].all()  # both sides of the tolerance
    for j in range(len(pose)):
        one = validate_ik(robot, pose[j:j + 1], M[j:j + 1])
        assert (one[0][0], one[1][0]) == (valid[j], message[j]), j


def test_dk_without_equilibrium_is_invalid():
    robot = load_robot("cdpr31")
    res = solve_dk(robot, [[1.0, 1.0, 1.0], [-1.0, 20, 20], [25.0, 25.0, 25.0], [11.0, 11.0, 11.0]], [5, 5, 5, 5])
    assert list(res.status) == ["invalid", "invalid", "ok", "invalid"]
    assert "no admissible equilibrium" in res.message[0]
    assert "L0 must be > 0" in res.message[1]
    robot21 = load_robot("cdpr21")
    res = solve_dk(robot21, [[4.0, 5.0], [6.0, 6.0]], [5, 5])
    assert list(res.status) == ["invalid", "ok"]


def test_certificate_rejects_non_roots_and_too_small_boxes():
    robot = load_robot("cdpr31")
    rng = np.random.default_rng(13)
    pose, M = random_poses(robot, 200, rng), random_masses(robot, 200, rng)
    res = solve_ik(robot, pose, M, certify=False)
    sys = IKSystem(robot, pose, M)
    assert krawczyk(sys, res.x, 1e-8).all()
    assert not krawczyk(sys, res.x * (1 + 1e-5), 1e-8).any()
    assert not krawczyk(sys, res.x, 1e-17).any()


def test_interval_evaluation_encloses_point_values():
    robot = load_robot("cdpr31")
    rng = np.random.default_rng(14)
    pose, M = random_poses(robot, 50, rng), random_masses(robot, 50, rng)
    x = solve_ik(robot, pose, M, certify=False).x
    sys = IKSystem(robot, pose, M)
    r = 1e-6 * np.abs(x)
    box = Interval.around(x, r)
    F, J = sys.residual(box), sys.jacobian(box)
    for _ in range(20):
        p = x + r * rng.uniform(-1, 1, x.shape)
        assert np.all((F.lo <= sys.residual(p)) & (sys.residual(p) <= F.hi))
        Jp = sys.jacobian(p)
        assert np.all((J.lo <= Jp) & (Jp <= J.hi))


def test_fig2_sagging_at_the_paper_pose():
    """At (0.2, -5), d = 10: cable 2 dips below B for small loads and not for large ones,
    and the crossing is the mass limit of S_M at that pose."""
    robot = load_robot("cdpr21")
    M_star = mass_at_pose(robot, [[0.2, -5.0]]).M[0]
    masses = np.array([0.2 * M_star, 0.99 * M_star, 1.01 * M_star, 5 * M_star])
    res = solve_ik(robot, np.tile([0.2, -5.0], (4, 1)), masses)
    L0, Fx, Fz = res.x[:, 1], res.x[:, 3], res.x[:, 5]
    _, dz = lowest_point(L0, Fx, Fz, robot.cable.w, robot.cable.EA)
    assert dz[0] < 0 and dz[1] < 0
    assert dz[2] == 0 and dz[3] == 0
    assert Fz[1] > 0 > Fz[2]


def test_mass_limit_is_proportional_to_mu_for_an_inextensible_cable():
    base = load_cable("dyneema4", E=1e20)
    limits = []
    for mu in (0.01, 0.02, 0.08):
        robot = load_robot("cdpr21", load_cable("dyneema4", E=1e20, mu=mu))
        limits.append(workspace_mass_limit(robot, 0.5)[0])
    ratios = np.array(limits) / np.array([0.01, 0.02, 0.08])
    np.testing.assert_allclose(ratios, ratios[0], rtol=1e-6)
    assert base.EA > 1e14


def test_mass_limit_is_the_largest_over_the_workspace():
    robot = load_robot("cdpr21")
    M_l, x, z = workspace_mass_limit(robot, 0.5)
    xs, zs = np.meshgrid(np.linspace(0.5, 9.5, 30), np.linspace(-5, -1, 30))
    grid = mass_at_pose(robot, np.column_stack([xs.ravel(), zs.ravel()])).M
    assert M_l >= np.nanmax(grid) * (1 - 1e-9)
    assert 0.5 <= x <= 5 and -5 <= z <= -1


def test_newton_options_apply_to_this_solve_only():
    """solve(..., newton=...) runs with those options and leaves the caller's strategy as it was."""
    from solvers import solve
    from solvers.strategy import Strategy

    robot = load_robot("cdpr31")
    rng = np.random.default_rng(8)
    X = np.column_stack([random_poses(robot, 50, rng), random_masses(robot, 50, rng)])
    strategy = Strategy(problem="ik")
    capped = solve("ik", robot, X, strategy=strategy, fallback=False, certify=False,
                   newton=NewtonOptions(max_iter=2))
    assert strategy.newton == NewtonOptions()
    assert (capped.iterations <= 2).all() and (capped.status == "failed").any()
    assert (solve("ik", robot, X, strategy=strategy, fallback=False, certify=False).status == "ok").all()
