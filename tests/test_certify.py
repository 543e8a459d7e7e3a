"""The Krawczyk certificate (solvers.certify) and the ball arithmetic it runs on (solvers.interval).

References are evaluated in x87 extended precision (np.longdouble, 64-bit significand) from
the points themselves, so "inside the enclosure" tests the exact values up to ~1e-19 relative.
"""

import functools

import mpmath
import numpy as np
import pytest

from solvers import load_cable, load_robot, solve_dk, solve_ik
from solvers.certify import _fp_environment_ok, _krawczyk_dense, enclosures, krawczyk
from solvers.interval import ASINH_ULPS, Ball, concatenate
from solvers.systems import DKSystem, IKSystem

from helpers import random_masses, random_poses

LD = np.longdouble
#: the references need a wider format than binary64 (x87 extended on x86-64 Linux)
needs_long_double = pytest.mark.skipif(np.finfo(LD).nmant < 63, reason="np.longdouble is binary64 here")
CASES = [("cdpr31", "ik"), ("cdpr31", "dk"), ("cdpr21", "ik"), ("cdpr21", "dk")]
EPS = 1e-8


@functools.lru_cache(maxsize=None)
def _roots(robot_name: str, problem: str, n: int = 400):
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


def test_floating_point_environment_is_what_the_bounds_assume():
    assert _fp_environment_ok()


@pytest.mark.parametrize("robot_name, problem", CASES)
def test_converged_roots_are_certified(robot_name, problem):
    system, x = _roots(robot_name, problem)
    assert len(x) > 300
    assert krawczyk(system, x, EPS).all()
    # single thread and odd chunks give the same answer; the generic dense path agrees
    assert krawczyk(system, x, EPS, chunk=37, threads=False).all()
    assert _krawczyk_dense(system.take(np.arange(50)), x[:50], EPS).all()


@pytest.mark.parametrize("robot_name, problem", CASES)
def test_perturbed_points_are_not_certified(robot_name, problem):
    system, x = _roots(robot_name, problem)
    rng = np.random.default_rng(1)
    assert not krawczyk(system, x * (1 + 1e-5), EPS).any()
    sign = rng.choice([-1.0, 1.0], x.shape)
    assert not krawczyk(system, x * (1 + 1e-5 * sign), EPS).any()


@pytest.mark.parametrize("robot_name, problem", CASES)
def test_a_box_too_small_for_the_rounding_errors_is_not_certified(robot_name, problem):
    system, x = _roots(robot_name, problem)
    assert not krawczyk(system, x, 1e-17).any()


@pytest.mark.parametrize("robot_name, problem", CASES)
def test_the_test_sees_the_jacobians_variation_over_wide_boxes(robot_name, problem):
    """Boxes of 10 % (and more) of the unknowns' scale: J varies too much over them for the
    Krawczyk operator to contract (a test that ignored the width of J(X) would pass them)."""
    system, x = _roots(robot_name, problem)
    assert not krawczyk(system, x, 0.1).any()
    assert not krawczyk(system, x, 1.0).any()
    assert krawczyk(system, x, 1e-6).all()


@pytest.mark.parametrize("robot_name, problem", CASES)
def test_a_bad_preconditioner_is_measured_not_trusted(robot_name, problem, monkeypatch):
    """Y = 2 J^-1 makes I - Y J = -I: the operator does not contract, whatever Y F(x) is."""
    import solvers.certify as certify

    system, x = _roots(robot_name, problem)
    good, lapack = certify._approx_inverse, certify._lapack_inverse

    def doubled(Y, *args):
        good(Y, *args)
        Y *= 2.0

    monkeypatch.setattr(certify, "_approx_inverse", doubled)
    assert krawczyk(system, x, EPS).all()  # rescued by the LAPACK retry
    monkeypatch.setattr(certify, "_lapack_inverse", lambda A: 2.0 * lapack(A))
    assert not krawczyk(system, x, EPS).any()
    monkeypatch.setattr(certify, "_approx_inverse", lambda Y, *args: (good(Y, *args), Y.__imul__(1 + 1e-6)))
    monkeypatch.setattr(certify, "_lapack_inverse", lambda A: np.full(A.shape, np.nan))
    assert krawczyk(system, x, EPS).all()  # a slightly wrong Y is fine: it is measured


def test_taut_inextensible_cables_are_certified(monkeypatch):
    """Nearly singular per-cable blocks (E -> inf, taut): the unpivoted block elimination
    gives a poor Y for some DK rows, which the LAPACK retry certifies."""
    import solvers.certify as certify

    robot = load_robot("cdpr31", load_cable("dyneema4", E=1e20))
    rng = np.random.default_rng(3)
    pose, M = random_poses(robot, 2000, rng), random_masses(robot, 2000, rng)
    ik = solve_ik(robot, pose, M, certify=False)
    L0, M = ik.x[:, :3], M
    dk = solve_dk(robot, L0, M, certify=False)
    ok = dk.status == "ok"
    system, x = DKSystem(robot, L0[ok], M[ok]), dk.x[ok]
    assert krawczyk(system, x, EPS).all()
    monkeypatch.setattr(certify, "_lapack_inverse", lambda A: np.full(A.shape, np.nan))
    assert not krawczyk(system, x, EPS).all()


@pytest.mark.parametrize("robot_name, problem", CASES)
def test_nonfinite_rows_are_not_certified_and_leave_the_others_alone(robot_name, problem):
    system, x = _roots(robot_name, problem)
    x = x[:100].copy()
    system = system.take(np.arange(100))
    x[3, 1] = np.nan
    x[50] = np.nan
    x[77, -1] = np.inf
    cert = krawczyk(system, x, EPS, chunk=32)
    bad = np.zeros(100, dtype=bool)
    bad[[3, 50, 77]] = True
    assert not cert[bad].any()
    assert cert[~bad].all()
    assert not krawczyk(system, np.full_like(x, np.nan), EPS).any()


def _inside(ref, m, r, slack=2.0 ** -62):
    """ref (long double) in <m, r>, up to ``slack`` |ref| for the reference's own rounding
    (2^-62: long double arithmetic; 2^-52: values the systems store in float64 arrays)."""
    ref = np.asarray(ref, dtype=LD)
    return np.abs(ref - LD(1) * m) <= LD(1) * r + np.abs(ref) * LD(slack)


def _inside_f64(ref, m, r):
    return _inside(ref, m, r, 2.0 ** -52)


@needs_long_double
@pytest.mark.parametrize("robot_name, problem", CASES)
@pytest.mark.parametrize("rel", [1e-9, 1e-6, 1e-3])
def test_enclosures_contain_residual_and_jacobian_values(robot_name, problem, rel):
    system, x = _roots(robot_name, problem)
    rng = np.random.default_rng(int(-np.log10(rel)))
    K = 120
    system = system.take(np.arange(K))
    # boxes around the roots and around points off the roots
    centre = x[:K] * (1 + rel * rng.uniform(-3, 3, (K, x.shape[1])))
    r = rel * np.abs(centre) * rng.uniform(0.1, 1.0, centre.shape)
    (Fm, Fr), (Jm, Jr) = enclosures(system, centre, r)
    (Pm, Pr), _ = enclosures(system, centre, r, point=True)
    assert np.all(np.isfinite(Fr)) and np.all(np.isfinite(Jr))
    assert np.all(_inside_f64(system.residual(centre.astype(LD)), Pm, Pr))
    assert np.all(Pr <= Fr)
    for _ in range(25):
        u = centre + r * rng.uniform(-1, 1, centre.shape)
        u = np.clip(u, centre - r, centre + r)
        assert np.all(_inside_f64(system.residual(u.astype(LD)), Fm, Fr))
        assert np.all(_inside_f64(system.jacobian(u.astype(LD)), Jm, Jr))
    # the corners of the boxes too
    for _ in range(5):
        u = centre + r * rng.choice([-1.0, 1.0], centre.shape)
        assert np.all(_inside_f64(system.residual(u.astype(LD)), Fm, Fr))
        assert np.all(_inside_f64(system.jacobian(u.astype(LD)), Jm, Jr))


def test_the_structured_jacobian_has_the_systems_sparsity():
    for robot_name, problem in CASES:
        system, x = _roots(robot_name, problem)
        system, x = system.take(np.arange(20)), x[:20]
        _, (Jm, Jr) = enclosures(system, x, 1e-8 * np.abs(x))
        J = system.jacobian(x)
        assert np.array_equal(J == 0, Jm == 0)
        assert np.all(Jr[J == 0] == 0)
        assert np.all(np.abs(J - Jm) <= Jr + 1e-15 * np.abs(J))


# -- the ball arithmetic ---------------------------------------------------------------------
def _random_ball(rng, n, positive=False, rel=1e-6, exact=False):
    mag = np.exp(rng.uniform(np.log(1e-6), np.log(1e6), n))
    m = mag if positive else mag * rng.choice([-1.0, 1.0], n)
    if exact:
        return Ball(m)
    return Ball(m, np.abs(m) * rel * rng.uniform(0, 1, n) + rng.choice([0.0, 1e-300], n))


def _sample(rng, b: Ball):
    """Points inside the ball, in long double, including the endpoints."""
    t = rng.uniform(-1, 1, b.m.shape)
    t[::7] = 1.0
    t[3::7] = -1.0
    return LD(1) * b.m + LD(1) * t * b.rad()


@needs_long_double
@pytest.mark.parametrize("rel", [0.0, 1e-12, 1e-6, 0.3])
def test_ball_operations_enclose_the_exact_results(rel):
    rng = np.random.default_rng(7)
    n = 4000
    for exact_a, exact_b in ((False, False), (True, False), (False, True), (True, True)):
        a = _random_ball(rng, n, rel=rel, exact=exact_a)
        b = _random_ball(rng, n, rel=rel, exact=exact_b)
        bp = _random_ball(rng, n, positive=True, rel=min(rel, 0.4), exact=exact_b)
        fl = rng.uniform(-3, 3, n)
        for _ in range(4):
            x, y, yp = _sample(rng, a), _sample(rng, b), _sample(rng, bp)
            cases = [(a + b, x + y), (a - b, x - y), (a * b, x * y), (a / b, x / y), (a * a, x * x),
                     (a + fl, x + fl), (fl - a, fl - x), (a * fl, x * fl), (a / fl, x / fl),
                     (fl / b, fl / y), (2.0 * a, 2 * x), (-a, -x), (1.0 / bp, 1 / yp),
                     (np.sqrt(bp), np.sqrt(yp)), (np.arcsinh(a), np.arcsinh(x)),
                     (np.arcsinh(a * 1e-300), np.arcsinh(x * LD(1e-300)))]
            for k, (ball, ref) in enumerate(cases):
                finite = np.isfinite(ball.rad())
                assert np.all(_inside(ref[finite], ball.m[finite], ball.rad()[finite])), k
                if rel < 0.3:
                    assert finite.all(), k


def test_ball_division_by_a_ball_around_zero_has_no_information():
    b = Ball(np.array([1.0, 1.0, 0.0, 1.0]), np.array([2.0, 0.5, 0.0, np.nan]))
    with np.errstate(all="ignore"):
        q = Ball(np.ones(4), 0.1) / b
    assert not np.isfinite(q.rad()[[0, 2, 3]]).any()
    assert np.isfinite(q.rad()[1])


@needs_long_double
def test_ball_sums_where_and_concatenate():
    rng = np.random.default_rng(3)
    a = _random_ball(rng, (500, 3))
    x = _sample(rng, a)
    s = a.sum(axis=1)
    assert np.all(_inside(x.sum(axis=1), s.m, s.rad()))
    cond = rng.random((500, 3)) < 0.5
    wb = a.where(cond, 2.0)
    assert np.all(_inside(np.where(cond, x, 2.0), wb.m, wb.rad()))
    cb = concatenate([a, np.ones((500, 1))], axis=1)
    assert cb.m.shape == (500, 4) and np.all(cb.rad()[:, 3] == 0)
    # extra leading radius axes: a point and a box around the same midpoints in one pass
    two = Ball(a.m, np.stack([np.zeros_like(a.m), a.rad()]))
    sq = np.sqrt(two * two + 1.0)
    ref = np.sqrt(x * x + 1)
    assert np.all(_inside(ref, sq.m, sq.r[1]))
    assert np.all(sq.r[0] <= sq.r[1])


def test_numpy_arcsinh_is_as_accurate_as_assumed():
    """ASINH_ULPS is an assumption about numpy's float64 arcsinh: check it, with margin."""
    rng = np.random.default_rng(5)
    x = np.concatenate([rng.choice([-1, 1], 3000) * np.exp(rng.uniform(np.log(1e-300), np.log(1e300), 3000)),
                        rng.uniform(-2, 2, 2000), np.array([0.0, 5e-324, 1e-310, 1.0, -1.0])])
    got = np.arcsinh(x)
    with mpmath.workdps(40):
        ref = np.array([float(mpmath.asinh(mpmath.mpf(float(v)))) for v in x])
    ulp = np.spacing(np.abs(ref))
    assert np.all(np.abs(got - ref) <= ulp * (ASINH_ULPS // 2))
