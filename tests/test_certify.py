"""The Krawczyk certificate (solvers.certify) and the ball arithmetic it runs on (solvers.interval).

References are evaluated in x87 extended precision (np.longdouble, 64-bit significand) from
the points themselves, so "inside the enclosure" tests the exact values up to ~1e-19 relative.
"""

import mpmath
import numpy as np
import pytest

from solvers import load_cable, load_robot, solve_dk, solve_ik
from solvers.certify import _fp_environment_ok, _krawczyk_dense, enclosures, krawczyk
from solvers.interval import ASINH_ULPS, RHO_MIN, Ball, concatenate
from solvers.systems import DKSystem

from helpers import CASES, EPS, LD, converged_roots, needs_long_double, random_masses, random_poses

def test_floating_point_environment_is_what_the_bounds_assume():
    assert _fp_environment_ok()


@pytest.mark.parametrize("robot_name, problem", CASES)
def test_converged_roots_are_certified(robot_name, problem):
    system, x = converged_roots(robot_name, problem)
    assert len(x) > 300
    assert krawczyk(system, x, EPS).all()
    # single thread and odd chunks give the same answer; the generic dense path agrees
    assert krawczyk(system, x, EPS, chunk=37, threads=False).all()
    assert _krawczyk_dense(system.take(np.arange(50)), x[:50], EPS).all()


@pytest.mark.parametrize("robot_name, problem", CASES)
def test_perturbed_points_are_not_certified(robot_name, problem):
    system, x = converged_roots(robot_name, problem)
    rng = np.random.default_rng(1)
    assert not krawczyk(system, x * (1 + 1e-5), EPS).any()
    sign = rng.choice([-1.0, 1.0], x.shape)
    assert not krawczyk(system, x * (1 + 1e-5 * sign), EPS).any()


@pytest.mark.parametrize("robot_name, problem", CASES)
def test_a_box_too_small_for_the_rounding_errors_is_not_certified(robot_name, problem):
    system, x = converged_roots(robot_name, problem)
    assert not krawczyk(system, x, 1e-17).any()


@pytest.mark.parametrize("robot_name, problem", CASES)
def test_no_positive_eps_no_certificate(robot_name, problem):
    """eps <= 0 (or NaN) gives no box: a negative radius flips the signs of |E| r and Jr r in
    the bound, which then passed on some rows, perturbed ones included (3-1 IK and DK, 2-1
    IK: up to 11 of these 2500 at eps = -0.1)."""
    system, x = converged_roots(robot_name, problem, 2500)
    for eps in (-0.1, -1e-2, -1e-3, 0.0, np.nan):
        assert not krawczyk(system, x, eps).any()
        assert not krawczyk(system, x * (1 + 1e-3), eps).any()


@pytest.mark.parametrize("robot_name, problem", CASES)
def test_the_test_sees_the_jacobians_variation_over_wide_boxes(robot_name, problem):
    """Boxes of 10 % (and more) of the unknowns' scale: J varies too much over them for the
    Krawczyk operator to contract (a test that ignored the width of J(X) would pass them)."""
    system, x = converged_roots(robot_name, problem)
    assert not krawczyk(system, x, 0.1).any()
    assert not krawczyk(system, x, 1.0).any()
    assert krawczyk(system, x, 1e-6).all()


@pytest.mark.parametrize("robot_name, problem", CASES)
def test_a_bad_preconditioner_is_measured_not_trusted(robot_name, problem, monkeypatch):
    """Doubled factors of Y make I - Y J far from 0: the operator does not contract, whatever
    Y F(x) is."""
    import solvers.certify as certify

    system, x = converged_roots(robot_name, problem)
    head_rows, inverses, lapack = certify._head_rows, certify._cable_inverses, certify._lapack_inverse
    for name, bad in (("_head_rows", lambda *a: 2.0 * head_rows(*a)),  # Y's rows of H doubled
                      ("_cable_inverses", lambda *a: tuple(2.0 * q for q in inverses(*a)))):  # P, Q, R, S
        with monkeypatch.context() as m:
            m.setattr(certify, name, bad)
            assert krawczyk(system, x, EPS).all()  # rescued by the LAPACK retry
            m.setattr(certify, "_lapack_inverse", lambda A: 2.0 * lapack(A))
            assert not krawczyk(system, x, EPS).any()
    rng = np.random.default_rng(5)

    def blur(a):  # off by up to 1e-10 relative, entrywise
        return a * (1 + 1e-10 * rng.uniform(-1, 1, a.shape))

    monkeypatch.setattr(certify, "_head_rows", lambda *a: blur(head_rows(*a)))
    monkeypatch.setattr(certify, "_cable_inverses", lambda *a: tuple(map(blur, inverses(*a))))
    monkeypatch.setattr(certify, "_lapack_inverse", lambda A: np.full(A.shape, np.nan))
    assert krawczyk(system, x, EPS).all()  # a slightly wrong Y is fine: it is measured


def _dense_y(elim, Yh):
    """The structured path's Y = [Yh; Gx Yh + Dx; Gz Yh + Dz] as dense floats (K, n, n)."""
    PQRS, Gx, Gz = elim
    p, n, K = Yh.shape
    N = (n - p) // 2
    G = np.concatenate([Gx, Gz])
    if G.ndim == 2:  # diagonal blocks (IK)
        G = np.concatenate([np.eye(N)] * 2)[:, :, None] * G[:, None]
    Y = np.concatenate([Yh, np.einsum("ilk,lnk->ink", G, Yh)])
    i = np.arange(N)
    for j, q in enumerate(PQRS):  # P, Q, R, S at (Fx_i, r_h_i), (Fx_i, r_v_i), (Fz_i, r_h_i), (Fz_i, r_v_i)
        Y[p + (j // 2) * N + i, (j % 2) * N + i] += q
    return np.moveaxis(Y, -1, 0)


def _dense_reference(system, x, eps):
    """The left-hand side (K, n) of the Krawczyk test in its classical dense form, with numpy's
    dense products, on the same enclosures and the same Y (as floats) as the structured path:
    |fl(Y fm)| + |fl(Y Jm - I)| r + |Y| (fr + g |fm| + (Jr + g |Jm|) r); with r (K, n)."""
    import solvers.certify as certify

    r = eps * system.variable_scale(x)
    (fm, fr), (Jm, Jr) = enclosures(system, x, r, point=True)
    n = x.shape[1]
    with np.errstate(all="ignore"):
        parts = certify._structured_parts(system)(system, slice(None), x.T.copy(), r.T.copy())
        elim = certify._eliminate(parts)
        Y = _dense_y(elim, certify._head_rows(parts, elim))
        g = (n + 2) * 2.0 ** -53
        w = fr + g * np.abs(fm) + np.einsum("kij,kj->ki", Jr + g * np.abs(Jm), r)
        C = Y @ Jm - np.eye(n)
        return (np.abs(np.einsum("kij,kj->ki", Y, fm)) + np.einsum("kij,kj->ki", np.abs(C), r)
                + np.einsum("kij,kj->ki", np.abs(Y), w)), r


@pytest.mark.parametrize("robot_name, problem", CASES)
def test_structured_products_agree_with_dense_ones(robot_name, problem):
    """krawczyk's verdicts are those of dense references (the same Y with numpy's dense
    products; the Interval path with LAPACK's Y, where the verdict is clear) on converged,
    perturbed (1e-10 to 1e-3 relative) and too-small-box rows. Its left-hand side bounds the
    dense one, and is the dense one up to rounding-level terms; fl(Yh Jm) over Jm's nonzero
    blocks is numpy's dense product up to rounding."""
    import solvers.certify as certify

    system, x = converged_roots(robot_name, problem, 2500)
    rng = np.random.default_rng(11)
    rel = rng.choice([0.0, 1e-10, 1e-9, 3e-9, 3e-8, 1e-7, 1e-3], len(x))  # not eps: T / r ~ 1
    xp = x * (1 + rel[:, None] * rng.choice([-1.0, 1.0], x.shape))
    for xs, eps, clear in ((xp, EPS, (rel == 0) | (rel == 1e-3)), (x[:500], 1e-17, slice(None))):
        sub = system.take(np.arange(len(xs)))
        got = krawczyk(sub, xs, eps)
        assert 0 < got.mean() < 1 if eps == EPS else not got.any()
        assert np.array_equal(got[clear], certify._krawczyk_dense(sub, xs, eps)[clear])
        T, r = _dense_reference(sub, xs, eps)
        decided = np.abs(np.max(T / r, axis=1) - 1) > 1e-3
        assert decided.mean() > 0.99
        assert np.array_equal(got[decided], np.all(T < r, axis=1)[decided])
        with np.errstate(all="ignore"):
            parts = certify._structured_parts(sub)(sub, slice(None), xs.T.copy(), r.T.copy())
            Ts = certify._left_side(parts, r.T.copy())[0].T
            elim = certify._eliminate(parts)
            Yh = certify._head_rows(parts, elim)
        # above the dense bound, by at most 1e-3 of it (Y's rows of Fx and Fz as products of
        # factors: a median excess of ~1e-12, 3e-4 on one ill-conditioned row of 2500) and
        # 1e-5 of the box (the preconditioner's share, rounding-level)
        assert np.all(Ts >= T * (1 - 1e-12))
        assert np.all(Ts <= T * (1 + 1e-3) + 1e-5 * r)
        # fl(Yh Jm) from the blocks is the dense product, to within rounding; Yh Jm ~ [I 0 0]
        Jm = enclosures(sub, xs, r, point=True)[1][0]
        E, Ed = certify._product(Yh, parts.blocks), np.einsum("ijk,kjl->ilk", Yh, Jm)
        assert np.all(np.abs(E - Ed) <= 2 * certify._gamma(x.shape[1]) * np.einsum("ijk,kjl->ilk", np.abs(Yh), np.abs(Jm)))
        p = len(Yh)
        assert np.max(np.abs(Ed[:, :p] - np.eye(p)[:, :, None])) < 1e-6
        assert np.max(np.abs(Ed[:, p:])) < 1e-6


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
    system, x = converged_roots(robot_name, problem)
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
    system, x = converged_roots(robot_name, problem)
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
        system, x = converged_roots(robot_name, problem)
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


@needs_long_double
def test_ball_operations_broadcast_problems_against_cables():
    """(k,) balls and floats (per problem, like w, EA and M g) with (N, k) balls (per cable),
    both ways round: the in-place radius arithmetic falls back to fresh arrays there."""
    rng = np.random.default_rng(9)
    a, b = _random_ball(rng, (3, 500)), _random_ball(rng, 500)
    bp, e = _random_ball(rng, 500, positive=True, rel=0.1), _random_ball(rng, 500, exact=True)
    fl = rng.uniform(-3, 3, 500)
    for _ in range(4):
        x, y, yp, ye = _sample(rng, a), _sample(rng, b), _sample(rng, bp), LD(1) * e.m
        cases = [(a * b, x * y), (b * a, y * x), (a + b, x + y), (b - a, y - x), (a / bp, x / yp),
                 (b / a, y / x), (e * a, ye * x), (a / e, x / ye), (e / a, ye / x), (a * fl, x * fl),
                 (fl / a, fl / x), (np.sqrt(bp * a * a), np.sqrt(yp * x * x))]
        for k, (ball, ref) in enumerate(cases):
            assert ball.m.shape == (3, 500) and np.all(_inside(ref, ball.m, ball.rad())), k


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


def test_ball_where_selects_midpoints_and_radii_bit_for_bit():
    """Ball.where selects by bits (branch free): NaN, -0.0, infinities and subnormals come
    through unchanged, conditions broadcast, and so do extra leading radius axes."""
    rng = np.random.default_rng(4)
    special = [0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324, -5e-324, -1.5, 2.0 ** 1000]
    m1 = np.concatenate([special, rng.normal(size=391)]).reshape(4, 100)
    m2 = rng.permutation(m1.ravel()).reshape(4, 100)
    a, b = Ball(m1, rng.uniform(0, 1, m1.shape)), Ball(m2)
    bits = lambda v: np.asarray(v, dtype=float).view(np.int64)
    for cond in (rng.random(m1.shape) < 0.5, rng.random(100) < 0.5, np.ones(m1.shape, bool), False):
        got = a.where(cond, b)
        assert np.array_equal(bits(got.m), bits(np.where(cond, m1, m2)))
        assert np.array_equal(bits(got.rad()), bits(np.where(cond, a.r, 0.0)))
        assert np.array_equal(bits(b.where(cond, a).m), bits(np.where(cond, m2, m1)))
    wide = rng.random((3, 4, 100)) < 0.5  # a condition wider than the balls
    assert np.array_equal(bits(a.where(wide, b).m), bits(np.where(wide, m1, m2)))
    two = Ball(m1, np.stack([a.r, 2 * a.r]))
    got = two.where(wide[0], 1.0)
    assert got.r.shape == (2, 4, 100)
    assert np.array_equal(bits(got.r), bits(np.where(wide[0], two.r, 0.0)))


def _nonnegative_cases(a, b, x, y):
    """Ball expressions whose midpoints the arithmetic knows to be nonnegative, with their
    long double references (a, b balls, x, y points inside them)."""
    sa, sb = a * a, b * b
    xx, yy = x * x, y * y
    return [(sa, xx), (sa + sb, xx + yy), (sa * sb, xx * yy), (sa / (sb + 1.0), xx / (yy + 1)),
            (np.sqrt(sa + sb), np.sqrt(xx + yy)), (np.arcsinh(sa), np.arcsinh(xx)), (sa * 2.0, 2 * xx),
            (0.5 * sa, xx / 2), (sa / 3.0, xx / 3), (1.0 / (sb + 1.0), 1 / (yy + 1)), (sa + 0.0, xx),
            ((sa * sb).sum(axis=1), (xx * yy).sum(axis=1)), (sa.where(x > 0, sb), np.where(x > 0, xx, yy)),
            (sa[::2], xx[::2])]


@needs_long_double
@pytest.mark.parametrize("rel", [0.0, 1e-9, 0.3])
def test_nonnegative_balls_are_marked_and_enclose_the_exact_results(rel):
    """Squares and what is built from them with + * / sqrt asinh where sum: marked nonnegative
    (so their cheaper radius formulas run), never with a -0.0 or negative midpoint, and still
    enclosing the exact values; results that may be negative are not marked."""
    rng = np.random.default_rng(8)
    a, b = _random_ball(rng, (500, 4), rel=rel), _random_ball(rng, (500, 4), rel=rel)
    a.m[:3] = [[0.0] * 4, [-0.0] * 4, [5e-324] * 4]  # zero and subnormal midpoints
    with np.errstate(all="ignore"):  # 0/0 and x/0 in the rows of zeros
        for _ in range(4):
            x, y = _sample(rng, a), _sample(rng, b)
            for k, (ball, ref) in enumerate(_nonnegative_cases(a, b, x, y)):
                assert ball.pos, k
                m = ball.m
                assert np.all((m > 0) | ((m == 0) & ~np.signbit(m)) | np.isnan(m)), k
                finite = np.isfinite(ball.rad())
                assert np.all(_inside(ref[finite], m[finite], ball.rad()[finite])), k
                if rel < 0.3:
                    assert finite[3:].all(), k
        sa = a * a
        unmarked = (sa - sa, -sa, sa * -1.0, sa * -0.0, sa + (-0.0), sa * a, Ball(np.abs(a.m)), sa / a,
                    np.sqrt(a * a - 0.0), np.sqrt(Ball(np.full(3, -0.0))), sa.where(a.m > 0, a))
    assert not any(ball.pos for ball in unmarked)
    assert np.signbit(unmarked[-2].m).all()  # sqrt(-0.0) = -0.0: why sqrt marks only marked arguments


def test_a_box_knows_a_valid_relative_floor():
    rng = np.random.default_rng(10)
    m = rng.normal(size=(3, 1000)) * np.exp(rng.uniform(-30, 30, (3, 1000)))
    r = np.abs(m) * rng.uniform(1e-9, 1e-3, m.shape)
    m[0, :4], r[0, :4] = [0.0, -0.0, np.nan, 1.0], [1.0, 0.0, 1.0, np.nan]  # no constraint on the floor
    b = Ball.box(m, r)
    ok = np.isfinite(m) & np.isfinite(r) & (m != 0)
    assert 0 < b.rho <= np.min(r[ok] / np.abs(m[ok]))
    assert np.all(LD(1) * r[ok] >= LD(b.rho) * np.abs(LD(1) * m[ok]))
    assert Ball.box(m, np.zeros_like(m)).rho == 0.0 and Ball(m, r).rho == 0.0


@needs_long_double
@pytest.mark.parametrize("rel", [RHO_MIN * 1e3, 1e-8, 1e-3, 0.3])
def test_balls_with_a_relative_floor_enclose_the_exact_results(rel):
    """Boxes with r >= rel |m| take the fast radius formulas (the rounding term folded into
    PHI_FAST) in every operation below, as long as the floor stays above RHO_MIN; the results
    still enclose the exact values, and keep a valid floor."""
    rng = np.random.default_rng(12)
    n = 3000

    def box(positive=False):
        mag = np.exp(rng.uniform(np.log(1e-6), np.log(1e6), n))
        m = mag if positive else mag * rng.choice([-1.0, 1.0], n)
        return Ball.box(m, np.abs(m) * rel * rng.uniform(1, 2, n))

    a, b, bp = box(), box(), box(True)
    fl = rng.uniform(-3, 3, n)
    with np.errstate(all="ignore"):
        for _ in range(4):
            x, y, yp = _sample(rng, a), _sample(rng, b), _sample(rng, bp)
            cases = [(a + b, x + y), (a - b, x - y), (a * b, x * y), (a * fl, x * fl), (a * a, x * x),
                     (a / b, x / y), (a / fl, x / fl), (2.0 / b, 2 / y), (np.sqrt(bp), np.sqrt(yp)),
                     (np.arcsinh(a), np.arcsinh(x)), (-a, -x), (a.where(fl > 0, b), np.where(fl > 0, x, y)),
                     ((a * b + a * a) / (bp * b), (x * y + x * x) / (yp * y))]
            two = Ball.box(np.stack([a.m, b.m], axis=1), np.stack([a.r, b.r], axis=1))
            cases.append((two.sum(axis=1), x + y))
            for k, (ball, ref) in enumerate(cases):
                assert ball.rho >= RHO_MIN, k  # the fast formulas ran
                finite = np.isfinite(ball.rad())
                assert np.all(_inside(ref[finite], ball.m[finite], ball.rad()[finite])), k
                assert np.all(LD(1) * ball.rad() >= LD(ball.rho) * np.abs(LD(1) * ball.m)), k
                if rel < 0.3:
                    assert finite.all(), k


def test_the_small_inverses_invert():
    """The adjugate inverses of the Schur systems (2 x 2 and 3 x 3, batch last)."""
    import solvers.certify as certify

    rng = np.random.default_rng(6)
    for m in (2, 3):
        A = rng.normal(size=(m, m, 1000)) + 3 * np.eye(m)[:, :, None]
        W = certify._inv_small(A)
        err = np.einsum("ijk,jlk->ilk", W, A) - np.eye(m)[:, :, None]
        assert np.max(np.abs(err)) < 1e-12
        assert np.allclose(np.moveaxis(W, -1, 0), np.linalg.inv(np.moveaxis(A, -1, 0)), rtol=1e-12, atol=1e-13)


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
