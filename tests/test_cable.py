"""The elastic catenary: analytic Jacobian, stable forms, rigid limit, shape and lowest point."""

import mpmath
import numpy as np
import pytest

from solvers import cable

from helpers import catenary_mp

W = 0.079 * 9.81
EA = 100e9 * np.pi * 0.002**2

# (L0 m, Fx N, Fz N, w N/m, EA N): ordinary and extreme regimes a user can reach
REGIMES = {
    "ordinary": (20.0, 300.0, -200.0, W, EA),
    "fx_tiny": (15.0, 1e-4, -50.0, W, EA),
    "long_heavy": (900.0, 40.0, 500.0, W, EA),
    "tiny_load": (12.0, 0.02, 0.05, W, EA),
    "vertex_inside": (30.0, 5.0, 10.0, W, EA),
    "stiff": (10.0, 100.0, -30.0, W, 1e15),
    "soft": (10.0, 100.0, -30.0, W, 2e3),
    "near_rigid": (10.0, 100.0, -30.0, 1e-10, 1e18),
}


def _random_points(rng, n=400):
    L0 = np.exp(rng.uniform(np.log(0.5), np.log(2000), n))
    Fx = np.exp(rng.uniform(np.log(1e-3), np.log(1e5), n))
    Fz = rng.choice([-1, 1], n) * np.exp(rng.uniform(np.log(1e-3), np.log(1e5), n))
    return L0, Fx, Fz


@pytest.mark.parametrize("regime", REGIMES)
def test_stable_forms_match_high_precision(regime):
    L0, Fx, Fz, w, ea = REGIMES[regime]
    r_h, r_v = cable.residual(L0, Fx, Fz, 0.0, 0.0, w, ea)
    h, v = catenary_mp(L0, Fx, Fz, w, ea)
    assert r_h == pytest.approx(float(h), rel=1e-12, abs=1e-14 * L0)
    assert r_v == pytest.approx(float(v), rel=1e-12, abs=1e-14 * L0)


def _jac_mp(L0, Fx, Fz, w, ea):
    """Central differences of the 60-digit model (step 1e-20 relative): a reference Jacobian."""
    out = np.zeros((2, 3))
    args = [L0, Fx, Fz]
    with mpmath.workdps(60):
        for j in range(3):
            step = mpmath.mpf(abs(args[j])) * mpmath.mpf("1e-20")
            up = [mpmath.mpf(float(a)) for a in args]
            dn = list(up)
            up[j] += step
            dn[j] -= step
            hp, vp = catenary_mp(*up, w, ea, dps=60)
            hm, vm = catenary_mp(*dn, w, ea, dps=60)
            out[0, j] = float((hp - hm) / (2 * step))
            out[1, j] = float((vp - vm) / (2 * step))
    return out


@pytest.mark.parametrize("regime", REGIMES)
def test_jacobian_matches_differences_in_every_regime(regime):
    L0, Fx, Fz, w, ea = REGIMES[regime]
    J = np.array(cable.jacobian(L0, Fx, Fz, w, ea), dtype=float)
    ref = _jac_mp(L0, Fx, Fz, w, ea)
    scale = np.abs(ref).max(axis=1, keepdims=True)
    np.testing.assert_allclose(J, ref, rtol=1e-9, atol=1e-10 * float(scale.max()))


def test_jacobian_at_random_points():
    rng = np.random.default_rng(3)
    L0, Fx, Fz = _random_points(rng, 40)
    J = np.array(cable.jacobian(L0, Fx, Fz, W, EA))  # (2, 3, n)
    for k in range(len(L0)):
        ref = _jac_mp(L0[k], Fx[k], Fz[k], W, EA)
        scale = np.abs(ref).max()
        np.testing.assert_allclose(J[:, :, k], ref, rtol=1e-8, atol=1e-11 * scale)


def test_residual_and_jacobian_share_values():
    rng = np.random.default_rng(4)
    L0, Fx, Fz = _random_points(rng, 50)
    r, J = cable.residual_and_jacobian(L0, Fx, Fz, 1.0, -2.0, W, EA)
    np.testing.assert_array_equal(np.array(r), np.array(cable.residual(L0, Fx, Fz, 1.0, -2.0, W, EA)))
    np.testing.assert_array_equal(np.array(J), np.array(cable.jacobian(L0, Fx, Fz, W, EA)))


def test_rigid_limit():
    rng = np.random.default_rng(5)
    L0, Fx, Fz = _random_points(rng, 200)
    Fx, Fz = Fx + np.sign(Fx), Fz + np.sign(Fz)  # |F| >= 1 N >> w L0 = 2e-9 N
    r = np.array(cable.residual(L0, Fx, Fz, 0.0, 0.0, 1e-12, 1e30))
    rigid = np.array(cable.rigid_leg(L0, Fx, Fz))
    assert np.max(np.abs(r - rigid) / L0) < 1e-9
    # and the horizontal term is never longer than the chord of an inextensible cable
    h, v = np.array(cable.residual(L0, Fx, Fz, 0.0, 0.0, W, 1e30))
    assert np.all(np.hypot(h, v) <= L0 * (1 + 1e-12))


def test_shape_ends_at_b_and_lowest_point():
    rng = np.random.default_rng(6)
    L0, Fx, Fz = _random_points(rng, 100)
    h, v = cable.residual(L0, Fx, Fz, 0.0, 0.0, W, EA)
    xs, zs = cable.shape(L0, Fx, Fz, W, EA, n=400)
    np.testing.assert_allclose(xs[:, -1], h, rtol=1e-9, atol=1e-9 * L0.max())
    np.testing.assert_allclose(zs[:, -1], v, rtol=1e-9, atol=1e-9 * L0.max())
    np.testing.assert_allclose(xs[:, 0], 0.0, atol=1e-12)
    _, dz = cable.lowest_point(L0, Fx, Fz, W, EA)
    dips = Fz > 0
    assert np.all(dz[dips] < 0) and np.all(dz[~dips] == 0)
    # the sampled profile never goes below the lowest point (within the sampling)
    assert np.all(zs.min(axis=1) - v >= dz - 1e-9 * L0)


def test_tensions():
    t_b, t_a = cable.tensions(10.0, 3.0, 4.0, 0.5)
    assert t_b == pytest.approx(5.0)
    assert t_a == pytest.approx(np.hypot(3.0, 4.0 - 5.0))
