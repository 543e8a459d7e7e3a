"""IK/DK/mass-limit systems: Jacobians, Newton steps, formulations, reference vectors."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from solvers.guesses import _rigid_forces1, rigid_dk, rigid_forces, rigid_ik
from solvers.mass_limit import mass_at_pose
from solvers.newton import NewtonOptions, NewtonStatus, newton
from solvers.robot import load_robot
from solvers.systems import DKSystem, Formulation, IKSystem, MassLimitSystem, _geometry1, geometry

from helpers import random_masses, random_poses

VECTORS = Path(__file__).resolve().parent / "vectors"  # a copy of ../shared/vectors (see its README)
SHARED_VECTORS = Path(__file__).resolve().parents[2] / "shared" / "vectors"
ROBOTS = ["cdpr21", "cdpr31"]


def _vectors(name):
    path = VECTORS / f"{name}.csv"
    if not path.is_file():
        pytest.fail(f"reference vectors missing: {path}")
    return pd.read_csv(path)


@pytest.mark.skipif(not SHARED_VECTORS.is_dir(), reason=f"{SHARED_VECTORS} is not on this machine")
@pytest.mark.parametrize("name", ["ik21", "ik31", "dk21", "dk31", "mass_limit21"])
def test_vendored_vectors_match_shared(name):
    assert (VECTORS / f"{name}.csv").read_bytes() == (SHARED_VECTORS / f"{name}.csv").read_bytes()


def _ik_system(robot_name, kind="ik"):
    robot = load_robot(robot_name)
    df = _vectors(f"{kind}{robot_name[-2:]}")
    if kind == "ik":
        sys = IKSystem(robot, df[robot.pose_names].to_numpy(), df["M"].to_numpy())
    else:
        sys = DKSystem(robot, df[[f"L0_{i + 1}" for i in range(robot.n_cables)]].to_numpy(), df["M"].to_numpy())
    return robot, sys, df[sys.names()].to_numpy()


@pytest.mark.parametrize("robot_name", ROBOTS)
@pytest.mark.parametrize("kind", ["ik", "dk"])
def test_reference_vectors_are_roots(robot_name, kind):
    _, sys, u = _ik_system(robot_name, kind)
    assert sys.scaled_residual(u).max() < 1e-11


@pytest.mark.parametrize("robot_name", ROBOTS)
@pytest.mark.parametrize("kind", ["ik", "dk"])
def test_newton_reproduces_reference_vectors(robot_name, kind):
    """Started 1 % away, Newton lands on the independent implementation's solution."""
    _, sys, u = _ik_system(robot_name, kind)
    res = newton(sys, u * 1.01)
    assert res.converged.all()
    np.testing.assert_allclose(res.x, u, rtol=1e-8, atol=1e-9 * np.abs(u).max(axis=1, keepdims=True).min())


def _fd_jacobian(sys, u, rel=1e-7):
    K, n = u.shape
    J = np.zeros((K, n, n))
    for j in range(n):
        step = rel * np.maximum(np.abs(u[:, j]), np.abs(u).mean(axis=1))
        up, dn = u.copy(), u.copy()
        up[:, j] += step
        dn[:, j] -= step
        J[:, :, j] = (sys.residual(up) - sys.residual(dn)) / (2 * step[:, None])
    return J


@pytest.mark.parametrize("robot_name", ROBOTS)
@pytest.mark.parametrize("kind", ["ik", "dk"])
def test_dense_jacobian_matches_differences_and_step_matches_dense_solve(robot_name, kind):
    _, sys, u = _ik_system(robot_name, kind)
    rng = np.random.default_rng(0)
    x = u * (1 + 0.05 * rng.standard_normal(u.shape))
    J = sys.jacobian(x)
    fd = _fd_jacobian(sys, x)
    scale = np.abs(J).max(axis=2, keepdims=True)
    assert np.max(np.abs(J - fd) / scale) < 1e-5
    du, r = sys.newton_step(x)
    np.testing.assert_allclose(r, sys.residual(x), rtol=1e-12, atol=1e-12)
    dense = np.linalg.solve(J, -r[..., None])[..., 0]
    rel = np.abs(du - dense).max(axis=1) / np.abs(dense).max(axis=1)
    assert rel.max() < 1e-6  # both solves carry cond(J) * eps; a wrong formula gives O(1)


def test_mass_limit_system_jacobian():
    robot = load_robot("cdpr21")
    res = mass_at_pose(robot, [[0.5, -3.0], [9.0, -2.0], [3.0, -4.5]])
    sys = MassLimitSystem(robot, [[0.5, -3.0], [9.0, -2.0], [3.0, -4.5]], res.sagging)
    x = res.u * 1.02
    J = sys.jacobian(x)
    assert np.max(np.abs(J - _fd_jacobian(sys, x)) / np.abs(J).max(axis=2, keepdims=True)) < 1e-5


def test_mass_limit_matches_reference_vectors():
    df = _vectors("mass_limit21")
    for d, part in df.groupby("d"):
        robot = load_robot("cdpr21", d=float(d))
        res = mass_at_pose(robot, part[["x", "z"]].to_numpy())
        assert res.converged.all()
        np.testing.assert_array_equal(res.sagging + 1, part["sagging_cable"])
        np.testing.assert_allclose(res.M, part["M"], rtol=1e-9)


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_rigid_guess_is_exact_for_rigid_legs(robot_name):
    robot = load_robot(robot_name)
    rng = np.random.default_rng(1)
    pose, M = random_poses(robot, 200, rng), random_masses(robot, 200, rng)
    rigid = IKSystem(robot, pose, M, w=1e-13, EA=1e30)
    assert rigid.scaled_residual(rigid_ik(robot, pose, M)).max() < 1e-9
    L0 = rigid_ik(robot, pose, M)[:, :robot.n_cables]
    dk = DKSystem(robot, L0, M, w=1e-13, EA=1e30)
    guess = rigid_dk(robot, L0, M)
    np.testing.assert_allclose(guess[:, :robot.pose_dim], pose, rtol=1e-9, atol=1e-9)
    assert dk.scaled_residual(guess).max() < 1e-8


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_single_poses_on_floats_match_the_batch(robot_name):
    """The geometry and the rigid forces of one pose, on Python floats, are the rows of the
    batch bit for bit; where the arrays give inf/NaN (B below a winch, B level with the winches,
    NaN) the single pose gives the same."""
    robot = load_robot(robot_name)
    rng = np.random.default_rng(11)
    pose = random_poses(robot, 100, rng)
    M = random_masses(robot, 100, rng)
    geo, forces = geometry(robot, pose), rigid_forces(robot, pose, M)
    for j in range(len(pose)):
        for one, rows in zip(_geometry1(robot, pose[j].tolist()), geo):
            np.testing.assert_array_equal(one, rows[j])
        for one, rows in zip(_rigid_forces1(robot, pose[j].tolist(), M[j]), forces):
            np.testing.assert_array_equal(one, rows[j:j + 1])
    below = robot.pose_anchors[:1] - np.eye(robot.pose_dim)[-1]  # h = 0
    level = pose[:1] * np.r_[np.ones(robot.pose_dim - 1), 0.0]  # z = 0: the legs do not span the space
    special = np.concatenate([below, level, np.full((1, robot.pose_dim), np.nan), pose[:1]])
    with np.errstate(all="ignore"):
        batch = geometry(robot, special), rigid_forces(robot, special, np.ones(len(special)))
        assert not np.isfinite(batch[0][1][:3]).all() and not np.isfinite(batch[1][1][:3]).all()
        for j in range(len(special)):
            ones = geometry(robot, special[j:j + 1]), rigid_forces(robot, special[j:j + 1], [1.0])
            for full, one in zip(batch, ones):
                for a, b in zip(one, full):
                    np.testing.assert_array_equal(a, b[j:j + 1])


def test_rigid_dk_defined_when_spheres_do_not_intersect():
    robot = load_robot("cdpr31")
    guess = rigid_dk(robot, [[1.0, 1.0, 1.0], [30.0, 30.0, 30.0]], [1.0, 1.0])
    assert np.all(np.isfinite(guess))
    assert np.all(guess[:, 2] < 0)


@pytest.mark.parametrize("robot_name,name", [("cdpr31", "Fx1_Fz1_Fz2"), ("cdpr31", "Fx2_Fz1_Fz2"),
                                             ("cdpr21", "Fx1_Fz1"), ("cdpr21", "Fx2_Fz2")])
@pytest.mark.parametrize("kind", ["ik", "dk"])
def test_formulations_complete_to_the_full_solution(robot_name, name, kind):
    robot, sys, u = _ik_system(robot_name, kind)
    form = Formulation(kind, name)
    assert len(form.variables(robot)) == 2 * robot.n_cables
    pose = sys.pose if kind == "ik" else None
    full = form.complete(robot, form.reduce(robot, u), pose, sys.M)
    np.testing.assert_allclose(full, u, rtol=1e-9, atol=1e-9)


def test_newton_on_full_ik_from_a_completed_guess_keeps_equilibrium():
    """Newton on the full IK from a completed guess equals Newton on the reduced system:
    the linear equilibrium rows stay satisfied at every iterate."""
    robot, sys, u = _ik_system("cdpr31", "ik")
    form = Formulation("ik", "Fx1_Fz1_Fz2")
    guess = form.complete(robot, form.reduce(robot, u) * 1.05, sys.pose, sys.M)
    x = guess
    for _ in range(3):
        du, _ = sys.newton_step(x)
        x = x + du
        eq = sys.residual(x)[:, 2 * robot.n_cables:]
        assert np.abs(eq).max() < 1e-9 * (np.abs(x[:, 3:]).sum(axis=1).max())


def test_bad_formulation_names():
    robot = load_robot("cdpr31")
    for bad in ("Fx1_Fz1", "Fx4_Fz1_Fz2", "L0_Fz1_Fz2", "Fx1_Fx2_Fz1"):
        with pytest.raises(ValueError):
            Formulation("ik", bad).kept(robot)


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_newton_failure_paths(robot_name):
    """Iteration threshold, non-finite guesses and non-physical roots are reported per row."""
    robot, sys, u = _ik_system(robot_name, "ik")
    N = robot.n_cables
    x0 = u[:3].copy()
    x0[1, 0] = np.nan
    mirrored = u[2].copy()
    mirrored[N:2 * N] *= -1  # Fx < 0: the sag term depends on |Fx| only
    x0[2] = mirrored
    res = newton(sys.take(np.arange(3)), x0, NewtonOptions(max_iter=30, interior=None))
    assert res.status[0] == NewtonStatus.CONVERGED
    assert res.status[1] == NewtonStatus.NONFINITE
    assert res.status[2] in (NewtonStatus.INADMISSIBLE, NewtonStatus.CONVERGED)
    if res.status[2] == NewtonStatus.CONVERGED:  # it found its way back to the physical root
        np.testing.assert_allclose(res.x[2], u[2], rtol=1e-8)
    # interior Newton starts the mirrored guess inside and never leaves: no non-physical root
    inside = newton(sys.take(np.arange(3)), x0, NewtonOptions(max_iter=30, interior=0.5))
    assert inside.status[1] == NewtonStatus.NONFINITE
    assert inside.status[2] != NewtonStatus.INADMISSIBLE and np.all(inside.x[2, :2 * N] > 0)
    far = newton(sys.take(np.arange(3)), u[:3] * 50.0, NewtonOptions(max_iter=2))
    assert np.all(far.status == NewtonStatus.MAX_ITER)
    assert np.all(far.iterations == 2)


def test_newton_chunked_equals_unchunked():
    robot = load_robot("cdpr31")
    rng = np.random.default_rng(2)
    pose, M = random_poses(robot, 3000, rng), random_masses(robot, 3000, rng)
    sys = IKSystem(robot, pose, M)
    x0 = rigid_ik(robot, pose, M)
    a = newton(sys, x0, chunk=256, threads=True)
    b = newton(sys, x0, chunk=10**6, threads=False)
    np.testing.assert_array_equal(a.status, b.status)
    np.testing.assert_array_equal(a.iterations, b.iterations)
    np.testing.assert_allclose(a.x[a.converged], b.x[b.converged], rtol=1e-12)


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_dk_newton_measures_are_the_step_and_scales_bit_for_bit(robot_name):
    """DKSystem.newton_measures (one iteration of the generic Newton path) gives the values of
    newton_step, scaled_residual and variable_scale to the last bit: on arrays for batches, on
    Python floats for single problems; where the floats divide by zero (Fx = 0, B below a winch)
    the single problem takes the arrays' inf/NaN, like NaN iterates."""
    robot = load_robot(robot_name)
    rng = np.random.default_rng(12)
    pose, M = random_poses(robot, 200, rng), random_masses(robot, 200, rng)
    N, p = robot.n_cables, robot.pose_dim
    L0 = rigid_ik(robot, pose, M)[:, :N] * rng.uniform(0.98, 1.02, (200, N))
    system = DKSystem(robot, L0, M, w=robot.cable.w * rng.uniform(0.5, 2.0, 200))
    u = rigid_dk(robot, L0, M) * rng.uniform(0.9, 1.1, (200, p + 2 * N))
    u[0, p] = 0.0  # Fx_1 = 0
    u[1, :p - 1] = robot.horizontal_anchors[0]  # h_1 = 0
    u[2, 1] = np.nan
    with np.errstate(all="ignore"):
        du, r = system.newton_step(u)
        expected = du, system.scaled_residual(u, r), np.max(np.abs(du) / system.variable_scale(u), axis=1)
        assert not np.isfinite(expected[0][:3]).all(axis=1).any() and np.isfinite(expected[0][3:]).all()
        for got, want in zip(system.newton_measures(u), expected):
            np.testing.assert_array_equal(got, want)
        for j in range(len(u)):
            one = system.take(np.array([j]))
            if j < 2:
                with pytest.raises(ArithmeticError):
                    one._measures1(u[j].tolist())
            else:  # the floats themselves, not the arrays' fallback
                for got, want in zip(one._measures1(u[j].tolist()), expected):
                    np.testing.assert_array_equal(got, want[j])
            for got, want in zip(one.newton_measures(u[j:j + 1]), expected):
                np.testing.assert_array_equal(got, want[j:j + 1])
