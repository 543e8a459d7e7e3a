"""The certificate's cheap catenary bounds (solvers.catenary_bounds): midpoints are the model's
bit for bit, the radii enclose the exact values (mpmath at a point, long double over boxes),
they are not vacuous, and whatever is outside their range falls back to ball arithmetic with
the same certificates."""

import mpmath
import numpy as np
import pytest

import solvers.certify as certify
from solvers import cable
from solvers.catenary_bounds import box_jacobian, point_residual
from solvers.interval import Ball

from helpers import CASES, EPS, LD, catenary_mp, converged_roots, needs_long_double

N = 3
#: w (N/m) and EA (N) per problem: dyneema- and nylon-like cables, very stiff, very soft, nearly rigid
MATERIALS = [(0.079 * 9.81, 1.26e6), (0.22, 3.0e5), (0.775, 1e15), (0.775, 2e3), (1e-10, 1e18)]


def _points(rng, k):
    """L0, Fx, Fz (N, k) over the regimes of the model's tests, and w, EA (k,)."""
    L0 = np.exp(rng.uniform(np.log(0.5), np.log(2000), (N, k)))
    Fx = np.exp(rng.uniform(np.log(1e-3), np.log(1e5), (N, k)))
    Fz = rng.choice([-1, 1], (N, k)) * np.exp(rng.uniform(np.log(1e-3), np.log(1e5), (N, k)))
    w, EA = np.array(MATERIALS)[rng.integers(0, len(MATERIALS), k)].T
    return L0, Fx, Fz, w.copy(), EA.copy()


def test_midpoints_are_the_models_bit_for_bit():
    L0, Fx, Fz, w, EA = _points(np.random.default_rng(0), 3000)
    h, v = cable.residual(L0, Fx, Fz, 0.0, 0.0, w, EA)
    h, v = h * 1.001, v - 0.1
    (rh, _), (rv, _) = point_residual(L0, Fx, Fz, h, v, w, EA)
    assert all(np.array_equal(a, b) for a, b in zip((rh, rv), cable.residual(L0, Fx, Fz, h, v, w, EA)))
    jac = box_jacobian(L0, Fx, Fz, 1e-9 * L0, 1e-9 * Fx, 1e-9 * (Fx + np.abs(Fz)), w, EA)
    model = cable.jacobian(L0, Fx, Fz, w, EA)
    assert all(np.array_equal(b.m, m) for row, mrow in zip(jac, model) for b, m in zip(row, mrow))


def test_the_point_residual_encloses_the_exact_residual():
    """At points where the model's floats meet h, v (the residual cancels: Newton's roots) and
    off them; the exact residual of the float inputs from 60 digits."""
    rng = np.random.default_rng(1)
    k = 200
    L0, Fx, Fz, w, EA = _points(rng, k)
    h, v = cable.residual(L0, Fx, Fz, 0.0, 0.0, w, EA)
    off = rng.random((N, k)) < 0.3
    h[off] *= 1 + 1e-6 * rng.uniform(-1, 1, off.sum())
    (rh, rad_h), (rv, rad_v) = point_residual(L0, Fx, Fz, h, v, w, EA)
    balls = cable.residual(Ball(L0), Ball(Fx), Ball(Fz), h, v, Ball(w), Ball(EA))
    for i in range(N):
        for j in range(k):
            mh, mv = catenary_mp(L0[i, j], Fx[i, j], Fz[i, j], w[j], EA[j])
            with mpmath.workdps(60):
                assert abs(mh - mpmath.mpf(h[i, j]) - mpmath.mpf(rh[i, j])) <= rad_h[i, j]
                assert abs(mv - mpmath.mpf(v[i, j]) - mpmath.mpf(rv[i, j])) <= rad_v[i, j]
    # not vacuous: within a few times the ball arithmetic's radius (which propagates each error)
    assert np.all(rad_h <= 20 * balls[0].r) and np.all(rad_v <= 20 * balls[1].r)


@needs_long_double
@pytest.mark.parametrize("rel", [1e-12, 1e-8, 1e-6])
def test_the_box_jacobian_encloses_the_jacobian_over_the_box(rel):
    """Boxes with radii rel x the unknowns (the forces': rel x |Fx| + |Fz|, as the systems' force
    scale), some around Fz = 0; the Jacobian at points inside and at the corners, in long double.
    In chunks of 500 rows and of one row (whose bounds are not the maxima of other rows')."""
    rng = np.random.default_rng(2)
    L0, Fx, Fz, w, EA = _points(rng, 500)
    Fx = np.maximum(Fx, rel * 1e6 * np.abs(Fz))  # rel (|Fx| + |Fz|) / Fx <= 1e-6: in range
    Fz[:, ::5] *= 1e-9 * rel  # Fz = 0 inside the box
    R = (rel * L0, rel * (Fx + np.abs(Fz)), rel * (Fx + np.abs(Fz)))
    chunks = [slice(None)] + [slice(j, j + 1) for j in range(40)]
    for rows in chunks:
        for exact_L0 in (False, True):  # the DK's L0 are exact data
            mid = [a[:, rows] for a in (L0, Fx, Fz)]
            rad = [None if exact_L0 else R[0][:, rows], R[1][:, rows], R[2][:, rows]]
            jac = box_jacobian(*mid, *rad, w[rows], EA[rows])
            assert jac is not None
            for t in range(30):
                s = rng.uniform(-1, 1, (3,) + mid[0].shape) if t < 22 else rng.choice([-1.0, 1.0], (3,) + mid[0].shape)
                u = [LD(1) * m + LD(1) * si * (0.0 if r is None else r) for m, si, r in zip(mid, s, rad)]
                ref = cable.jacobian(*u, LD(1) * w[rows], LD(1) * EA[rows])
                for row, rrow in zip(jac, ref):
                    for b, r in zip(row, rrow):
                        assert np.all(np.abs(r - LD(1) * b.m) <= LD(1) * b.r + np.abs(r) * LD(2.0 ** -62))


def test_outside_the_range_no_bound():
    rng = np.random.default_rng(3)
    L0, Fx, Fz, w, EA = _points(rng, 50)
    h, v = cable.residual(L0, Fx, Fz, 0.0, 0.0, w, EA)
    R = (1e-9 * L0, 1e-9 * Fx, 1e-9 * (Fx + np.abs(Fz)))
    assert point_residual(L0, Fx, Fz, h, v, w, EA) is not None
    assert box_jacobian(L0, Fx, Fz, *R, w, EA) is not None
    for name, value in (("Fx", -1.0), ("Fx", 0.0), ("L0", -2.0), ("Fx", np.nan), ("Fz", np.inf),
                        ("Fz", 0.0), ("L0", 1e30), ("Fx", 1e-30)):
        args = {"L0": L0.copy(), "Fx": Fx.copy(), "Fz": Fz.copy()}
        args[name][1, 7] = value
        point = point_residual(args["L0"], args["Fx"], args["Fz"], h, v, w, EA)
        assert point is None, name
        if name != "Fz" or value != 0.0:  # a box may hold Fz = 0
            assert box_jacobian(args["L0"], args["Fx"], args["Fz"], *R, w, EA) is None, name
    wide = R[0].copy()
    wide[0, 3] = 1e-3 * L0[0, 3]  # a box too wide for the relative bounds
    assert box_jacobian(L0, Fx, Fz, wide, *R[1:], w, EA) is None
    tiny = R[2].copy()
    tiny[2, 0] = 1e-130  # a radius so small that underflows could matter
    assert box_jacobian(L0, Fx, Fz, R[0], R[1], tiny, w, EA) is None
    assert point_residual(L0, Fx, Fz, h, v, np.full(50, -1.0), EA) is None


@pytest.mark.parametrize("robot_name, problem", CASES)
def test_the_certificates_are_those_of_ball_arithmetic(robot_name, problem, monkeypatch):
    """The cheap bounds certify what ball arithmetic certifies (down to boxes 1e-12 x the
    unknowns' scales), and a chunk outside their range (a non-admissible row) falls back to
    ball arithmetic without losing the others."""
    system, x = converged_roots(robot_name, problem)
    fast = {eps: certify.krawczyk(system, x, eps) for eps in (EPS, 1e-12)}
    assert fast[EPS].all()
    bad = x.copy()
    bad[5, system.N if problem == "ik" else system.ph + 1] *= -1.0  # its first Fx < 0
    mixed = certify.krawczyk(system, bad, EPS)
    with monkeypatch.context() as m:
        m.setattr(certify, "point_residual", lambda *a: None)
        m.setattr(certify, "box_jacobian", lambda *a: None)
        for eps, got in fast.items():
            assert np.array_equal(got, certify.krawczyk(system, x, eps))
        assert np.array_equal(mixed, certify.krawczyk(system, bad, EPS))
    assert not mixed[5] and mixed[np.arange(len(x)) != 5].all()
