"""IK, DK and mass-limit systems of N-1 robots, batched over K independent problems.

Unknown vectors (one row per problem, columns named by :meth:`System.names`):

- IK (inputs: pose, M):      ``u = [L0_1..N, Fx_1..N, Fz_1..N]``
- DK (inputs: L0_1..N, M):   ``u = [x, (y,) z, Fx_1..N, Fz_1..N]``
- mass limit (2-1, pose):    ``u = [L0_1, L0_2, Fx_1, Fx_2, Fz_1, Fz_2, M]``

Residual rows: ``[r_h_1..N, r_v_1..N]`` (m, catenary of each cable), then the equilibrium of B:
``sum_i Fx_i n_i`` (N, one row per horizontal axis; n_i is the horizontal unit vector from A_i
towards B) and ``sum_i Fz_i + M g`` (N); the mass-limit system appends ``Fz_k`` (N).

The Newton step of the IK and DK systems eliminates the per-cable 2x2 blocks and solves a
(pose_dim x pose_dim) system by Cramer's rule, which is exact Newton on the full system and
needs no LAPACK call per problem. Because the equilibrium equations of the IK are linear in
the forces, Newton on the full IK system from a guess that satisfies them (any completed
:class:`Formulation` guess) is identical to Newton on the reduced system.
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import cable
from .guesses import rigid_forces
from .interval import Interval
from .linalg import cramer2, cramer3, filled, matmul_rows, solve_small
from .robot import G, Robot
from .validate import barycentric

#: default strain cap of admissible DK roots (tension / EA)
MAX_STRAIN = 0.05
#: interior Newton's DK start: the least barycentric coordinate of B in the winches' segment
#: (2-1) or triangle (3-1); measured on the 2-1 and 3-1 DK sets: 0.01-0.05 all work
POSE_MARGIN = 0.03

__all__ = ["MAX_STRAIN", "System", "IKSystem", "DKSystem", "MassLimitSystem", "Formulation", "geometry",
           "bounded_rows", "boundary_fraction"]


def _zeros(like, shape):
    return Interval.zeros(shape) if isinstance(like, Interval) else np.zeros(shape)


def geometry(robot: Robot, pose):
    """Horizontal distances ``h`` (K, N), unit vectors ``n`` (K, N, ph) and ``v`` (K, N).

    ``pose`` is (K, pose_dim); ``ph = pose_dim - 1`` horizontal axes. One pose is computed
    on Python floats (:func:`_geometry1`), with the same bits.
    """
    if type(pose) is np.ndarray and len(pose) == 1:  # (intervals take the general path)
        try:
            return tuple(np.array([a]) for a in _geometry1(robot, pose[0].tolist()))
        except ZeroDivisionError:  # h = 0: the arrays give its inf/NaN
            pass
    ph = robot.pose_dim - 1
    diff = pose[:, None, :ph] - robot.horizontal_anchors[None]
    if ph == 1:
        h = np.sqrt(diff[..., 0] * diff[..., 0])
    else:
        h = np.sqrt(diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1])
    with np.errstate(divide="ignore", invalid="ignore"):  # h = 0 rows are invalid inputs
        n = diff / h[..., None]
    v = pose[:, None, ph] - robot.anchors[None, :, 2]
    return h, n, v


def _geometry1(robot: Robot, p: list[float]) -> tuple[list, list, list]:
    """:func:`geometry` of one pose ``p`` on Python floats, the same operations (a numpy call
    on a small array costs as much as ~20 float operations): lists h (N), n (N lists of ph)
    and v (N); raises ZeroDivisionError at h = 0."""
    ph = len(p) - 1
    h, n, v = [], [], []
    for ax, ay, az in robot.anchors.tolist():
        dx = p[0] - ax
        if ph == 1:
            hi = math.sqrt(dx * dx)
            n.append([dx / hi])
        else:
            dy = p[1] - ay
            hi = math.sqrt(dx * dx + dy * dy)
            n.append([dx / hi, dy / hi])
        h.append(hi)
        v.append(p[ph] - az)
    return h, n, v


def _mid_of(x):
    return x.mid() if isinstance(x, Interval) else x


@functools.cache
def _sign_bounds(signs: tuple[int, ...]) -> np.ndarray:
    """``signs`` as a read-only array, shared by the systems of one shape."""
    out = np.array(signs, dtype=float)
    out.flags.writeable = False
    return out


def bounded_rows(signs: np.ndarray) -> slice | np.ndarray:
    """Rows of the bounded unknowns of :meth:`System.signs`: a slice where they are contiguous."""
    return _bounded_rows(tuple(signs.tolist()))


@functools.cache
def _bounded_rows(signs: tuple[float, ...]) -> slice | np.ndarray:
    rows = np.flatnonzero(signs)
    if len(rows) and rows[-1] - rows[0] + 1 == len(rows):
        return slice(int(rows[0]), int(rows[-1]) + 1)
    rows.flags.writeable = False
    return rows


def boundary_fraction(bounded: slice | np.ndarray, u: np.ndarray, du: np.ndarray, tau: float) -> np.ndarray:
    """Largest t <= 1 (k,) that keeps u + t du at most ``tau`` of the way from the interior
    points u (n, k) to the bounds (zero) of the ``bounded`` rows along du (n, k).

    A bounded unknown moves towards its bound at the rate -du/u > 0 whatever its sign, so
    with m the largest rate, t = tau / m where m > tau.
    """
    if isinstance(bounded, np.ndarray) and not len(bounded):
        return np.ones(u.shape[1])
    m = np.divide(du[bounded], u[bounded]).min(axis=0)
    np.negative(m, out=m)
    return np.where(m > tau, tau / m, 1.0)


def _col(x, K):
    """Broadcast a scalar or (K,) parameter to a (K, 1) column."""
    x = np.asarray(x, dtype=float)
    if x.ndim == 0:
        return filled((K, 1), x)
    x = x.reshape(-1, 1)
    return x if len(x) == K else np.broadcast_to(x, (K, 1))


class System:
    """A batch of K square nonlinear systems ``F(u) = 0`` with u of shape (K, n).

    Subclasses provide :meth:`residual`, :meth:`jacobian`, :meth:`take` and the scales used
    by the convergence test; :meth:`newton_step` defaults to a dense solve.
    """

    robot: Robot
    M: np.ndarray
    w: np.ndarray
    EA: np.ndarray

    @property
    def K(self) -> int:
        return len(self.M)

    def names(self) -> list[str]:
        raise NotImplementedError

    def residual(self, u):
        raise NotImplementedError

    def jacobian(self, u):
        raise NotImplementedError

    def take(self, idx) -> "System":
        """The sub-batch of problems ``idx`` (indices or boolean mask)."""
        raise NotImplementedError

    def newton_step(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Newton step ``du`` solving ``J du = -F`` and the residual ``F(u)``."""
        r = self.residual(u)
        return solve_small(self.jacobian(u), -r), r

    def newton_measures(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What an iteration of :func:`solvers.newton.newton`'s generic path needs at u (K, n):
        the step du (K, n) of :meth:`newton_step`, the scaled residual (K,) and the step's size
        max |du| / variable scale (K,)."""
        du, r = self.newton_step(u)
        return du, self.scaled_residual(u, r), np.max(np.abs(du) / self.variable_scale(u), axis=1)

    def newton_measures1(self) -> "Callable[[list[float]], tuple[list[float], float, float]] | None":
        """For a one-problem system: :meth:`newton_measures` on Python floats, u (n floats) ->
        (du (n floats), scaled residual, step size), raising ArithmeticError where the arrays
        give inf/NaN; None where the system has none."""
        return None

    def newton_kernel(self) -> "IKKernel | None":
        """A fused evaluation of Newton steps and of the convergence measures for
        :func:`solvers.newton.newton` (None: it uses :meth:`newton_step` and the scales)."""
        return None

    def residual_scale(self, u: np.ndarray) -> np.ndarray:
        """Per-equation scale (K, n): the chord |A_i B| for catenary rows, forces for the rest."""
        raise NotImplementedError

    def variable_scale(self, u: np.ndarray) -> np.ndarray:
        """Per-unknown scale (K, n) for the relative step test."""
        raise NotImplementedError

    def admissible(self, u: np.ndarray) -> np.ndarray:
        """Physical points: every L0_i > 0 and Fx_i > 0 (K,)."""
        raise NotImplementedError

    def signs(self) -> np.ndarray:
        """Sign bounds of the unknowns (n,): +1 must stay > 0, -1 must stay < 0, 0 free: the
        bounds interior Newton keeps its iterates in (:func:`boundary_fraction`; a necessary
        part of admissible)."""
        return _sign_bounds((0,) * len(self.names()))

    def move_inside(self, u: np.ndarray, margin: float) -> None:
        """Move u (K, n) in place inside the region of interior Newton: each sign-bounded
        unknown at least ``margin`` x its variable scale from zero."""
        signs = self.signs()
        bounded = np.flatnonzero(signs)
        if len(bounded):
            s = signs[bounded]
            v = u[:, bounded] * s
            floor = margin * self.variable_scale(u)[:, bounded]
            if not (v >= floor).all():
                u[:, bounded] = s * np.maximum(v, floor)

    def with_material(self, w, EA) -> "System":
        """The same problems with per-problem cable weight ``w`` (N/m) and stiffness ``EA`` (N)."""
        raise NotImplementedError

    def scaled_residual(self, u: np.ndarray, r: np.ndarray | None = None) -> np.ndarray:
        """Max over equations of |F| / scale (K,)."""
        r = self.residual(u) if r is None else r
        return np.max(np.abs(r) / self.residual_scale(u), axis=1)


class _CableSystem(System):
    """Shared parts of IK and DK: material per problem and the force layout."""

    def __init__(self, robot: Robot, M, w=None, EA=None):
        self.robot = robot
        self.M = np.asarray(M, dtype=float).reshape(-1)
        K = len(self.M)
        self.w = _col(robot.cable.w if w is None else w, K)
        self.EA = _col(robot.cable.EA if EA is None else EA, K)
        self.N = robot.n_cables
        self.ph = robot.pose_dim - 1

    def _params(self, idx):
        return dict(M=self.M[idx], w=self.w[idx, 0], EA=self.EA[idx, 0])

    def _force_scale(self, Fx, Fz):
        return np.abs(Fx) + np.abs(Fz) + 1e-9 * (self.M[:, None] * G + 1.0)

    def _equilibrium(self, Fx, Fz, n, r):
        N, ph = self.N, self.ph
        for k in range(ph):
            r[:, 2 * N + k] = _sum(Fx * n[..., k])
        r[:, 2 * N + ph] = _sum(Fz) + self.M * G

    def _residual_scale(self, rho, Fx, Fz):
        """Chords rho (K, N) for the catenary rows, M g + sum |F| for the equilibrium rows."""
        force = (self.M * G)[:, None] + np.sum(np.abs(Fx) + np.abs(Fz), axis=1, keepdims=True)
        return np.concatenate([rho, rho, np.broadcast_to(force, (len(rho), self.ph + 1))], axis=1)


def _sum(x):
    """Sum over the cable axis (1) for arrays and intervals."""
    out = x[:, 0]
    for i in range(1, x.shape[1]):
        out = out + x[:, i]
    return out


class IKSystem(_CableSystem):
    """Inverse kinematics: pose (K, pose_dim) and M (K,) -> u = [L0, Fx, Fz] (K, 3N)."""

    def __init__(self, robot: Robot, pose, M, w=None, EA=None, _geometry=None):
        super().__init__(robot, M, w, EA)
        self.pose = np.asarray(pose, dtype=float).reshape(len(self.M), robot.pose_dim)
        self.h, self.n, self.v = geometry(robot, self.pose) if _geometry is None else _geometry
        self.rho = np.sqrt(self.h * self.h + self.v * self.v)

    def names(self) -> list[str]:
        return [f"{q}_{i + 1}" for q in ("L0", "Fx", "Fz") for i in range(self.N)]

    def split(self, u):
        N = self.N
        return u[:, :N], u[:, N:2 * N], u[:, 2 * N:]

    def take(self, idx) -> "IKSystem":
        p = self._params(idx)
        geo = (self.h[idx], self.n[idx], self.v[idx])
        return IKSystem(self.robot, self.pose[idx], p["M"], p["w"], p["EA"], _geometry=geo)

    def with_material(self, w, EA) -> "IKSystem":
        return IKSystem(self.robot, self.pose, self.M, w, EA)

    def residual(self, u):
        N = self.N
        L0, Fx, Fz = self.split(u)
        r = _zeros(u, (u.shape[0], 3 * N))
        r[:, :N], r[:, N:2 * N] = cable.residual(L0, Fx, Fz, self.h, self.v, self.w, self.EA)
        self._equilibrium(Fx, Fz, self.n, r)
        return r

    def jacobian(self, u):
        N, ph = self.N, self.ph
        L0, Fx, Fz = self.split(u)
        (a, b, c), (d, e, f) = cable.jacobian(L0, Fx, Fz, self.w, self.EA)
        J = _zeros(u, (u.shape[0], 3 * N, 3 * N))
        i = np.arange(N)
        for rows, blocks in ((i, (a, b, c)), (N + i, (d, e, f))):
            for col0, block in zip((0, N, 2 * N), blocks):
                J[:, rows, col0 + i] = block
        for k in range(ph):
            J[:, 2 * N + k, N + i] = self.n[..., k]
        J[:, 2 * N + ph, 2 * N + i] = 1.0
        return J

    def newton_step(self, u):
        N, ph = self.N, self.ph
        L0, Fx, Fz = self.split(u)
        (r_h, r_v), ((a, b, c), (d, e, f)) = cable.residual_and_jacobian(
            L0, Fx, Fz, self.h, self.v, self.w, self.EA)
        alpha, beta, gamma, eta = _eliminate(r_h, r_v, a, b, c, d, e, f)
        eq_h = np.einsum("kn,knj->kj", Fx, self.n)
        eq_v = Fz.sum(axis=1) + self.M * G
        A = np.empty((len(u), ph + 1, N))
        rhs = np.empty((len(u), ph + 1))
        A[:, :ph, :] = np.swapaxes(self.n * beta[..., None], 1, 2)
        rhs[:, :ph] = -eq_h - np.einsum("kn,knj->kj", alpha, self.n)
        A[:, ph, :] = eta
        rhs[:, ph] = -eq_v - gamma.sum(axis=1)
        dL0 = solve_small(A, rhs)
        du = np.concatenate([dL0, alpha + beta * dL0, gamma + eta * dL0], axis=1)
        r = np.concatenate([r_h, r_v, eq_h, eq_v[:, None]], axis=1)
        return du, r

    def newton_kernel(self) -> "IKKernel | None":
        return IKKernel(self) if self.N == self.ph + 1 else None

    def residual_scale(self, u):
        _, Fx, Fz = self.split(u)
        return self._residual_scale(self.rho, Fx, Fz)

    def variable_scale(self, u):
        L0, Fx, Fz = self.split(u)
        fs = self._force_scale(Fx, Fz)
        return np.concatenate([np.abs(L0) + 1e-12, fs, fs], axis=1)

    def admissible(self, u):
        return (u[:, :2 * self.N] > 0).all(axis=1)  # the L0 and Fx columns

    def signs(self):
        return _sign_bounds((1,) * 2 * self.N + (0,) * self.N)  # L0, Fx > 0


def _eliminate(r_h, r_v, a, b, c, d, e, f):
    """Per-cable elimination of the IK step: [b c; e f] (dFx, dFz) = -(r_h, r_v) - (a, d) dL0
    gives dFx = alpha + beta dL0, dFz = gamma + eta dL0 (arrays, or Python floats)."""
    det = b * f - c * e
    alpha = (r_v * c - r_h * f) / det  # = (-r_h f + r_v c) / det, exactly (negation is exact)
    beta = (d * c - a * f) / det
    gamma = (r_h * e - r_v * b) / det
    eta = (a * e - d * b) / det
    return alpha, beta, gamma, eta


def _nanmax(terms: list) -> float:
    """max() of Python floats that, like np.max, returns NaN where any term is NaN."""
    m, total = max(terms), sum(terms)
    if total != total:  # a NaN (or inf - inf) somewhere: look
        for t in terms:
            if t != t:
                return t
    return m


class IKKernel:
    """The IK Newton step and the convergence measures of :func:`solvers.newton.newton`,
    fused, for N = pose_dim cables (2-1, 3-1). The formulas and their order of evaluation
    are those of :meth:`IKSystem.newton_step`, :meth:`IKSystem.scaled_residual` and
    :meth:`IKSystem.variable_scale`, so every result is the same to the last bit.

    Batches use a cable-major layout: the unknowns ``U`` (3N, k) (rows L0_i, Fx_i, Fz_i, the
    transpose of u) and the data ``D`` (C, k) of :meth:`pack`, so that every per-cable
    quantity is an (N, k) block of contiguous rows and every per-problem one a (k,) row:
    numpy then runs long contiguous loops, and compacting a batch is one call per array.
    Single problems use Python floats (:meth:`data1`, :meth:`step1`): the same formulas
    (:func:`solvers.cable` is evaluated on floats), without numpy's per-call cost.
    """

    def __init__(self, system: IKSystem):
        self.system = system
        self.N, self.ph = system.N, system.ph
        self.n_rows = (3 + self.ph) * self.N + 4  # h, v, n_0.., rho (N each); w, EA, M g, 1e-9 (M g + 1)

    # -- batches (cable-major) -----------------------------------------------------------
    def pack(self, rows) -> np.ndarray:
        """The data D (C, k) of problems ``rows`` (a slice or indices)."""
        s, N, ph = self.system, self.N, self.ph
        M = s.M[rows]
        D = np.empty((self.n_rows, len(M)))
        D[:N] = s.h[rows].T
        D[N:2 * N] = s.v[rows].T
        for j in range(ph):
            D[(2 + j) * N:(3 + j) * N] = s.n[rows, :, j].T
        D[(2 + ph) * N:(3 + ph) * N] = s.rho[rows].T
        D[-4] = s.w[rows, 0]
        D[-3] = s.EA[rows, 0]
        MG = M * G
        D[-2] = MG
        D[-1] = 1e-9 * (MG + 1.0)
        return D

    def step(self, U: np.ndarray, D: np.ndarray, jacobian: bool = True):
        """``(rn, du, dstep)`` at U (3N, k): the scaled residual (k,), the Newton step (3N, k)
        and its size max |du| / variable scale (k,); without ``jacobian``, ``(rn, None, None)``."""
        N, ph = self.N, self.ph
        k = U.shape[1]
        L0, Fx, Fz = U[:N], U[N:2 * N], U[2 * N:]
        h, v, rho = D[:N], D[N:2 * N], D[(2 + ph) * N:(3 + ph) * N]
        n = [D[(2 + j) * N:(3 + j) * N] for j in range(ph)]
        w, EA, MG, fc = D[-4], D[-3], D[-2], D[-1]
        (r_h, r_v), jac = cable._evaluate(L0, Fx, Fz, h, v, w, EA, jacobian=jacobian)
        # |F| / scale: rows r_h, r_v (N each, over the chords), sum_i Fx_i n_i, sum_i Fz_i + M g
        S = np.empty((2 * N + ph + 1, k))
        eq = S[2 * N:]
        for j in range(ph):
            _rowsum(Fx * n[j], out=eq[j])
        _rowsum(Fz, out=eq[ph])
        eq[ph] += MG
        absf = np.abs(Fx)
        absf += np.abs(Fz)
        force = _rowsum(absf)
        force += MG
        np.abs(r_h, out=S[:N])
        np.abs(r_v, out=S[N:2 * N])
        S[:2 * N].reshape(2, N, k)[...] /= rho
        # the equilibrium rows must keep their signs until the right-hand side is formed
        if not jacobian:
            np.abs(eq, out=eq)
            eq /= force
            return S.max(axis=0), None, None
        (a, b, c), (d, e, f) = jac
        alpha, beta, gamma, eta = _eliminate(r_h, r_v, a, b, c, d, e, f)
        # Schur system in dL0 (pose_dim x N = N x N): rows sum_i n_ij beta_i, and eta
        rhs = [-eq[j] - _rowsum(alpha * n[j]) for j in range(ph)] + [-eq[ph] - _rowsum(gamma)]
        np.abs(eq, out=eq)
        eq /= force
        rn = S.max(axis=0)
        du = np.empty((3 * N, k))
        if N == 3:
            _cramer3_rows(n[0] * beta, n[1] * beta, eta, *rhs, out=du[:N])
        else:
            np.stack(cramer2(n[0][0] * beta[0], n[0][1] * beta[1], eta[0], eta[1], *rhs), out=du[:N])
        np.multiply(beta, du[:N], out=du[N:2 * N])
        du[N:2 * N] += alpha
        np.multiply(eta, du[:N], out=du[2 * N:])
        du[2 * N:] += gamma
        # step size: |du| over [|L0| + 1e-12, |Fx| + |Fz| + 1e-9 (M g + 1) (twice)]
        T = np.abs(du)
        scale = np.abs(L0)
        scale += 1e-12
        T[:N] /= scale
        absf += fc
        T[N:].reshape(2, N, k)[...] /= absf
        return rn, du, T.max(axis=0)

    # -- single problems (Python floats) -------------------------------------------------
    def data1(self, j: int) -> tuple:
        """The data of problem ``j`` as Python floats."""
        s = self.system
        MG = float(s.M[j]) * G
        return (s.h[j].tolist(), s.v[j].tolist(), s.n[j].T.tolist(), s.rho[j].tolist(),
                float(s.w[j, 0]), float(s.EA[j, 0]), MG, 1e-9 * (MG + 1.0))

    def inside1(self, u: list, data: tuple, margin: float) -> list:
        """u (3N floats) with each L0_i and Fx_i at least ``margin`` x its variable scale
        (:meth:`IKSystem.variable_scale`) above zero: interior Newton's start on floats."""
        N, fc = self.N, data[-1]
        out = list(u)
        for i in range(N):
            out[i] = max(u[i], margin * (abs(u[i]) + 1e-12))
            out[N + i] = max(u[N + i], margin * (abs(u[N + i]) + abs(u[2 * N + i]) + fc))
        return out

    def step1(self, u: list, data: tuple, jacobian: bool = True):
        """:meth:`step` for one problem: u (3N floats) -> ``(rn, du, dstep)`` (floats; du a
        list). Raises ArithmeticError (a division by zero) where the arrays give inf/NaN.
        Sums run in the order of :func:`_rowsum`; plain loops keep it cheap (a numpy call
        costs as much as ~20 float operations)."""
        N = self.N
        h, v, n, rho, w, EA, MG, fc = data
        evaluate = cable._evaluate
        terms, absf, ev = [], [], []
        force = MG  # placeholder, the sums start below
        for i in range(N):
            Fx, Fz = u[N + i], u[2 * N + i]
            e = evaluate(u[i], Fx, Fz, h[i], v[i], w, EA, jacobian)
            ev.append(e)
            r_h, r_v = e[0]
            terms.append(abs(r_h) / rho[i])
            terms.append(abs(r_v) / rho[i])
            f = abs(Fx) + abs(Fz)
            absf.append(f)
            force = f if i == 0 else force + f
        force = force + MG
        eq = []
        for nj in n:
            t = u[N] * nj[0]
            for i in range(1, N):
                t = t + u[N + i] * nj[i]
            eq.append(t)
            terms.append(abs(t) / force)
        t = u[2 * N]
        for i in range(1, N):
            t = t + u[2 * N + i]
        t = t + MG
        eq.append(t)
        terms.append(abs(t) / force)
        rn = _nanmax(terms)
        if not jacobian:
            return rn, None, None
        alpha, beta, gamma, eta = [], [], [], []
        for (r_h, r_v), ((a, b, c), (d, e, f)) in ev:
            al, be, ga, et = _eliminate(r_h, r_v, a, b, c, d, e, f)
            alpha.append(al)
            beta.append(be)
            gamma.append(ga)
            eta.append(et)
        args, rhs = [], []
        for j, nj in enumerate(n):
            t = alpha[0] * nj[0]
            for i in range(N):
                args.append(nj[i] * beta[i])
                if i:
                    t = t + alpha[i] * nj[i]
            rhs.append(-eq[j] - t)
        t = gamma[0]
        for i in range(1, N):
            t = t + gamma[i]
        rhs.append(-eq[-1] - t)
        dL0 = cramer3(*args, *eta, *rhs) if N == 3 else cramer2(*args, *eta, *rhs)
        du = list(dL0)
        dFz = []
        steps = []
        for i in range(N):
            dl = dL0[i]
            steps.append(abs(dl) / (abs(u[i]) + 1e-12))
            s = absf[i] + fc
            dx = alpha[i] + beta[i] * dl
            dz = gamma[i] + eta[i] * dl
            du.append(dx)
            dFz.append(dz)
            steps.append(abs(dx) / s)
            steps.append(abs(dz) / s)
        du += dFz
        return rn, du, _nanmax(steps)


def _cramer3_rows(R0, R1, R2, b0, b1, b2, out):
    """:func:`solvers.linalg.cramer3` on rows: A = [R0; R1; R2] (each (3, k): row r of A
    across the problems), b = (b0, b1, b2) (k,) -> x (3, k) in ``out``, with every product
    and sum of cramer3 in its order, but 22 calls on (3, k) blocks instead of 47 on rows.

    The cyclic index shifts of the cofactors are views of rows doubled as [R0, R0[:2]]:
    rows 1:4 are (R[1], R[2], R[0]) and rows 2:5 are (R[2], R[0], R[1])."""
    k = R0.shape[1]
    W = np.empty((3, 5, k))
    for w, r in zip(W, (R0, R1, R2)):
        w[:3] = r
        w[3:] = r[:2]
    W0, W1, W2 = W
    co = W1[1:4] * W2[2:5]  # (e i - f h, f g - d i, d h - e g)
    co -= W1[2:5] * W2[1:4]
    c1 = W0[2:5] * W2[1:4]  # (c h - bb i, a i - c g, bb g - a h)
    c1 -= W0[1:4] * W2[2:5]
    c2 = W0[1:4] * W1[2:5]  # (bb f - c e, c d - a f, a e - bb d)
    c2 -= W0[2:5] * W1[1:4]
    det = _rowsum(R0 * co)  # a co_a + bb co_b + c co_c
    np.multiply(co, b0, out=out)
    c1 *= b1
    out += c1
    c2 *= b2
    out += c2
    out /= det


def _sum_floats(terms, start: float = 0.0) -> float:
    """``start`` plus the Python floats ``terms``, one after the other: numpy's order for a
    sum over a short axis (a reduction or an einsum), which starts from 0.0."""
    for t in terms:
        start = start + t
    return start


def _dot(a, b) -> float:
    """Sum of the products of the Python floats a and b, in :func:`_sum_floats`'s order."""
    out = 0.0
    for x, y in zip(a, b):
        out = out + x * y
    return out


def _rowsum(x, out=None):
    """Sum of the rows of x (N, k) in order (x_0 + x_1) + x_2 ..., as numpy sums a short axis."""
    out = np.add(x[0], x[1], out=out)
    for i in range(2, len(x)):
        out += x[i]
    return out


class DKSystem(_CableSystem):
    """Direct kinematics: L0 (K, N) and M (K,) -> u = [pose, Fx, Fz] (K, pose_dim + 2N).

    Admissible roots have B below the winches, Fx_i > 0 and every tension at most
    ``max_strain * EA``: past that the linear-elastic model has left its range, and lengths
    too short to reach each other have only such (non-physical) roots.
    """

    def __init__(self, robot: Robot, L0, M, w=None, EA=None, max_strain: float = MAX_STRAIN):
        super().__init__(robot, M, w, EA)
        self.L0 = np.asarray(L0, dtype=float).reshape(len(self.M), robot.n_cables)
        self.max_strain = max_strain

    def names(self) -> list[str]:
        return self.robot.pose_names + [f"{q}_{i + 1}" for q in ("Fx", "Fz") for i in range(self.N)]

    def split(self, u):
        p, N = self.ph + 1, self.N
        return u[:, :p], u[:, p:p + N], u[:, p + N:]

    def take(self, idx) -> "DKSystem":
        p = self._params(idx)
        return DKSystem(self.robot, self.L0[idx], p["M"], p["w"], p["EA"], self.max_strain)

    def with_material(self, w, EA) -> "DKSystem":
        return DKSystem(self.robot, self.L0, self.M, w, EA, self.max_strain)

    def max_tension(self, u) -> np.ndarray:
        """Largest tension over cables and both ends (K,), N."""
        _, Fx, Fz = self.split(u)
        t_a = np.hypot(Fx, Fz - self.w * self.L0)
        return np.max(np.maximum(np.hypot(Fx, Fz), t_a), axis=1)

    def residual(self, u):
        N = self.N
        pose, Fx, Fz = self.split(u)
        h, n, v = geometry(self.robot, pose)
        r = _zeros(u, (u.shape[0], 3 * N))
        r[:, :N], r[:, N:2 * N] = cable.residual(self.L0, Fx, Fz, h, v, self.w, self.EA)
        self._equilibrium(Fx, Fz, n, r)
        return r

    def _blocks(self, u):
        pose, Fx, Fz = self.split(u)
        h, n, v = geometry(self.robot, pose)
        r, ((_, b, c), (_, e, f)) = cable.residual_and_jacobian(self.L0, Fx, Fz, h, v, self.w, self.EA)
        return pose, Fx, Fz, h, n, v, r, (b, c, e, f)

    def _dn_terms(self, Fx, h, n):
        """d(sum_i Fx_i n_i)/d(B_h) (K, ph, ph): sum_i Fx_i (I - n_i n_i^T) / h_i."""
        ph = self.ph
        eye = np.eye(ph)
        out = None
        for i in range(self.N):
            ni = n[:, i, :]
            term = (eye[None] - ni[:, :, None] * ni[:, None, :]) * (Fx[:, i] / h[:, i])[:, None, None]
            out = term if out is None else out + term
        return out

    def jacobian(self, u):
        N, ph = self.N, self.ph
        p = ph + 1
        pose, Fx, Fz, h, n, _, _, (b, c, e, f) = self._blocks(u)
        J = _zeros(u, (u.shape[0], 3 * N, p + 2 * N))
        i = np.arange(N)
        for k in range(ph):
            J[:, i, k] = -n[..., k]
        J[:, N + i, ph] = -1.0
        J[:, i, p + i] = b
        J[:, i, p + N + i] = c
        J[:, N + i, p + i] = e
        J[:, N + i, p + N + i] = f
        if ph == 1:
            J[:, 2 * N, 0] = 0.0
        else:
            dn = self._dn_terms(Fx, h, n)
            for k in range(ph):
                for m in range(ph):
                    J[:, 2 * N + k, m] = dn[:, k, m]
        for k in range(ph):
            J[:, 2 * N + k, p + i] = n[..., k]
        J[:, 2 * N + ph, p + N + i] = 1.0
        return J

    def newton_step(self, u):
        du, r, _ = self._newton_step(u)
        return du, r

    def _newton_step(self, u):
        """:meth:`newton_step` ``(du, r)`` and the horizontal and vertical distances
        ``(h, v)`` (K, N) (m) of its geometry at u."""
        ph = self.ph
        pose, Fx, Fz, h, n, v, (r_h, r_v), (b, c, e, f) = self._blocks(u)
        # per cable: [b c; e f] (dFx, dFz) = -(r_h, r_v) + (n . dB_h, dz)
        det = b * f - c * e
        ax = (-r_h * f + r_v * c) / det
        az = (-r_v * b + r_h * e) / det
        # dFx_i = ax_i + (f n_i . dBh - c dz)/det ; dFz_i = az_i + (-e n_i . dBh + b dz)/det
        Px = np.concatenate([(f / det)[..., None] * n, (-c / det)[..., None]], axis=2)  # (K,N,p)
        Pz = np.concatenate([(-e / det)[..., None] * n, (b / det)[..., None]], axis=2)
        eq_h = np.einsum("kn,knj->kj", Fx, n)
        eq_v = Fz.sum(axis=1) + self.M * G
        A = np.einsum("kni,knj->kij", n, Px)  # (K, ph, p)
        if ph > 1:
            A[:, :, :ph] += self._dn_terms(Fx, h, n)
        rhs_h = -eq_h - np.einsum("kn,kni->ki", ax, n)
        A_full = np.concatenate([A, Pz.sum(axis=1)[:, None, :]], axis=1)
        rhs = np.concatenate([rhs_h, (-eq_v - az.sum(axis=1))[:, None]], axis=1)
        dB = solve_small(A_full, rhs)
        dFx = ax + np.einsum("knj,kj->kn", Px, dB)
        dFz = az + np.einsum("knj,kj->kn", Pz, dB)
        r = np.concatenate([r_h, r_v, eq_h, eq_v[:, None]], axis=1)
        return np.concatenate([dB, dFx, dFz], axis=1), r, (h, v)

    def newton_measures(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`System.newton_measures` bit for bit, with the geometry computed once; one
        problem on Python floats (:meth:`_measures1`), with the same bits."""
        if len(u) == 1:
            try:
                du, rn, step = self._measures1(u[0].tolist())
                return np.array([du]), np.array([rn]), np.array([step])
            except ArithmeticError:  # a division by zero: the arrays give its inf/NaN
                pass
        du, r, (h, v) = self._newton_step(u)
        _, Fx, Fz = self.split(u)
        rn = np.max(np.abs(r) / self._residual_scale(np.sqrt(h * h + v * v), Fx, Fz), axis=1)
        return du, rn, np.max(np.abs(du) / self.variable_scale(u), axis=1)

    def newton_measures1(self):
        return self._measures1 if self.K == 1 else None

    def _measures1(self, u: list[float]) -> tuple[list[float], float, float]:
        """:meth:`newton_measures` of a one-problem batch on Python floats: u (n floats) ->
        du (n floats), the scaled residual and the step's size (the scales of
        :meth:`residual_scale` and :meth:`variable_scale`, in their order of evaluation).
        Raises ArithmeticError (a division by zero) where the arrays give inf/NaN."""
        N, p = self.N, self.ph + 1
        du, r, h, v = self._step1(u)
        Fx, Fz = u[p:p + N], u[p + N:]
        MG = float(self.M[0]) * G
        rho = [math.sqrt(hi * hi + vi * vi) for hi, vi in zip(h, v)]  # chords (m)
        absf = [abs(fx) + abs(fz) for fx, fz in zip(Fx, Fz)]
        force = MG + _sum_floats(absf)
        rn = _nanmax([abs(ri) / s for ri, s in zip(r, rho + rho + [force] * p)])
        fc = 1e-9 * (MG + 1.0)
        fs = [a + fc for a in absf]
        length = _nanmax(self.L0[0].tolist()) + 1e-12
        return du, rn, _nanmax([abs(d) / s for d, s in zip(du, [length] * p + fs + fs)])

    def _step1(self, u: list[float]) -> tuple[list[float], list[float], list[float], list[float]]:
        """:meth:`_newton_step` of a one-problem batch on Python floats: u (n floats) -> du
        (n), r (3N), h and v (N), by its formulas in their order of evaluation: every sum of
        an einsum or a reduction in numpy's order (from 0.0, term after term); the last
        contraction, whose order numpy picks by SIMD lanes, is np.einsum itself. Raises
        ArithmeticError (a division by zero) where the arrays give inf/NaN."""
        N, ph = self.N, self.ph
        p = ph + 1
        h, n, v = _geometry1(self.robot, u[:p])  # n: N rows of ph
        L0, Fx, Fz = self.L0[0].tolist(), u[p:p + N], u[p + N:]
        w, EA = float(self.w[0, 0]), float(self.EA[0, 0])
        r_h, r_v, ax, az, Px, Pz = [], [], [], [], [], []
        for i in range(N):  # per cable: [b c; e f] (dFx, dFz) = -(r_h, r_v) + (n . dB_h, dz)
            (rh, rv), ((_, b, c), (_, e, f)) = cable._evaluate(L0[i], Fx[i], Fz[i], h[i], v[i], w, EA, jacobian=True)
            det = b * f - c * e
            r_h.append(rh)
            r_v.append(rv)
            ax.append((-rh * f + rv * c) / det)
            az.append((-rv * b + rh * e) / det)
            fd, ed = f / det, -e / det
            Px.append([fd * nk for nk in n[i]] + [-c / det])
            Pz.append([ed * nk for nk in n[i]] + [b / det])
        nT, PxT, PzT = list(zip(*n)), list(zip(*Px)), list(zip(*Pz))  # columns (of N cables)
        eq_h = [_dot(Fx, nj) for nj in nT]
        eq_v = _sum_floats(Fz) + float(self.M[0]) * G
        A = [[_dot(nj, col) for col in PxT] for nj in nT]  # sum_i n_i Px_i^T
        if ph > 1:  # + _dn_terms: sum_i (I - n_i n_i^T) Fx_i / h_i
            q = [fx / hi for fx, hi in zip(Fx, h)]
            for j, nj in enumerate(nT):
                for m, nm in enumerate(nT):
                    dn = [((1.0 if j == m else 0.0) - nij * nim) * qi for nij, nim, qi in zip(nj, nm, q)]
                    A[j][m] = A[j][m] + _sum_floats(dn[1:], dn[0])
        A.append([_sum_floats(col) for col in PzT])
        rhs = [-eq - _dot(ax, nj) for eq, nj in zip(eq_h, nT)] + [-eq_v - _sum_floats(az)]
        dB = list(cramer3(*A[0], *A[1], *A[2], *rhs) if p == 3 else cramer2(*A[0], *A[1], *rhs))
        dF = np.einsum("knj,kj->kn", np.array([Px, Pz]), np.array([dB, dB])).tolist()
        du = dB + [a + t for a, t in zip(ax, dF[0])] + [a + t for a, t in zip(az, dF[1])]
        return du, r_h + r_v + eq_h + [eq_v], h, v

    def residual_scale(self, u):
        pose, Fx, Fz = self.split(u)
        h, _, v = geometry(self.robot, pose)
        return self._residual_scale(np.sqrt(h * h + v * v), Fx, Fz)

    def variable_scale(self, u):
        """The largest length (m) for the pose, |Fx| + |Fz| + 1e-9 (M g + 1) (N) for both forces."""
        p, N = self.ph + 1, self.N
        _, Fx, Fz = self.split(u)
        out = np.empty((len(u), p + 2 * N))
        out[:, :p] = self.L0.max(axis=1, keepdims=True) + 1e-12
        out[:, p:p + N] = out[:, p + N:] = self._force_scale(Fx, Fz)
        return out

    def admissible(self, u):
        pose, Fx, _ = self.split(u)
        taut_ok = self.max_tension(u) <= self.max_strain * self.EA[:, 0]
        return np.all(Fx > 0, axis=1) & (pose[:, -1] < 0) & taut_ok

    def signs(self):
        return _sign_bounds((0,) * self.ph + (-1,) + (1,) * self.N + (0,) * self.N)  # z < 0, Fx > 0

    def move_inside(self, u, margin):
        """Also B's horizontal position between the winches' verticals (2-1) or inside their
        triangle (3-1), each barycentric coordinate at least ``POSE_MARGIN`` (an admissible
        root lies there: the cables pull towards the winches), with the straight-leg forces
        of S_r at the moved pose (the guessed forces belonged to the other pose)."""
        ph, N = self.ph, self.N
        lam = barycentric(self.robot, u[:, :ph])
        out = np.flatnonzero(~(lam >= POSE_MARGIN).all(axis=1))
        if len(out):  # coordinates below the margin set to it, the others scaled to sum 1
            lam = lam[out]
            low = lam < POSE_MARGIN
            rest = np.where(low, 0.0, lam).sum(axis=1, keepdims=True)
            lam = np.where(low, POSE_MARGIN, lam * ((1 - POSE_MARGIN * low.sum(axis=1, keepdims=True)) / rest))
            u[out, :ph] = matmul_rows(lam, self.robot.horizontal_anchors)
            with np.errstate(all="ignore"):
                _, Fx, Fz = rigid_forces(self.robot, u[out, :ph + 1], self.M[out])
            u[out, ph + 1:ph + 1 + N], u[out, ph + 1 + N:] = Fx, Fz
        super().move_inside(u, margin)


class MassLimitSystem(System):
    """2-1 mass limit S_M at given poses: IK with M unknown and Fz_k = 0 for the sagging cable.

    ``u = [L0_1, L0_2, Fx_1, Fx_2, Fz_1, Fz_2, M]``; ``sagging`` (K,) is the 0-based k.
    """

    def __init__(self, robot: Robot, pose, sagging):
        if not robot.planar:
            raise ValueError("the mass-limit system is defined for planar 2-1 robots")
        self.robot = robot
        self.pose = np.asarray(pose, dtype=float).reshape(-1, 2)
        self.sagging = np.asarray(sagging, dtype=int).reshape(-1)
        self.M = np.zeros(len(self.pose))

    def names(self) -> list[str]:
        return full_names(self.robot, "ik") + ["M"]

    def take(self, idx) -> "MassLimitSystem":
        return MassLimitSystem(self.robot, self.pose[idx], self.sagging[idx])

    def _ik(self, M) -> IKSystem:
        return IKSystem(self.robot, self.pose, _mid_of(M))

    def residual(self, u):
        K = u.shape[0]
        ik = self._ik(u[:, 6])
        r = _zeros(u, (K, 7))
        r[:, :6] = ik.residual(u[:, :6])
        r[:, 6] = u[np.arange(K), 4 + self.sagging]
        return r

    def jacobian(self, u):
        K = u.shape[0]
        J = np.zeros((K, 7, 7))
        J[:, :6, :6] = self._ik(u[:, 6]).jacobian(u[:, :6])
        J[:, 5, 6] = G
        J[np.arange(K), 6, 4 + self.sagging] = 1.0
        return J

    def residual_scale(self, u):
        s = self._ik(u[:, 6]).residual_scale(u[:, :6])
        return np.concatenate([s, s[:, -1:]], axis=1)

    def variable_scale(self, u):
        s = self._ik(u[:, 6]).variable_scale(u[:, :6])
        return np.concatenate([s, np.abs(u[:, 6:]) + 1e-12], axis=1)

    def admissible(self, u):
        return self._ik(u[:, 6]).admissible(u[:, :6]) & (u[:, 6] > 0)

    def signs(self):
        return _sign_bounds((1,) * 4 + (0,) * 2 + (1,))  # L0, Fx, M > 0


_FORCE = re.compile(r"^(Fx|Fz)(\d+)$")


@dataclass(frozen=True)
class Formulation:
    """Which unknowns a predictor outputs; the equilibrium completes the eliminated forces.

    ``name`` is ``"full"`` or the kept forces joined by ``_``, e.g. ``"Fx1_Fz1_Fz2"`` (the
    paper's first 3-1 model) or ``"Fx2_Fz1_Fz2"`` (its second). A reduced formulation keeps
    ``N - ph`` horizontal and ``N - 1`` vertical forces (3-1: 1 and 2; 2-1: 1 and 1).
    """

    problem: str  # "ik" | "dk"
    name: str = "full"

    def kept(self, robot: Robot) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """0-based kept (Fx, Fz) cable indices."""
        N, ph = robot.n_cables, robot.pose_dim - 1
        if self.name == "full":
            return tuple(range(N)), tuple(range(N))
        fx, fz = [], []
        for part in self.name.split("_"):
            m = _FORCE.match(part)
            if not m or not 1 <= int(m.group(2)) <= N:
                raise ValueError(f"formulation {self.name!r}: bad part {part!r}")
            (fx if m.group(1) == "Fx" else fz).append(int(m.group(2)) - 1)
        if len(set(fx)) != N - ph or len(set(fz)) != N - 1:
            raise ValueError(f"formulation {self.name!r} must keep {N - ph} Fx and {N - 1} Fz")
        return tuple(sorted(set(fx))), tuple(sorted(set(fz)))

    def variables(self, robot: Robot) -> list[str]:
        """Names of the predicted unknowns, in the order of a predictor's outputs."""
        N = robot.n_cables
        fx, fz = self.kept(robot)
        head = [f"L0_{i + 1}" for i in range(N)] if self.problem == "ik" else robot.pose_names
        return head + [f"Fx_{i + 1}" for i in fx] + [f"Fz_{i + 1}" for i in fz]

    def reduce(self, robot: Robot, u: np.ndarray) -> np.ndarray:
        """Kept columns of the full unknown vectors u (K, 3N)."""
        full = full_names(robot, self.problem)
        return u[:, [full.index(n) for n in self.variables(robot)]]

    def complete(self, robot: Robot, pred: np.ndarray, pose: np.ndarray | None, M) -> np.ndarray:
        """Full unknown vectors (K, 3N) from predictions (K, n_vars).

        ``pose`` (K, pose_dim) is the IK input (ignored for DK, whose pose is predicted).
        Eliminated Fx come from the horizontal equilibrium at the pose, eliminated Fz from
        the vertical one. Rows where that is singular come out NaN (Newton reports them).
        """
        N, ph = robot.n_cables, robot.pose_dim - 1
        K = len(pred)
        M = np.broadcast_to(np.asarray(M, dtype=float), (K,))
        fx, fz = self.kept(robot)
        head = pred[:, :N] if self.problem == "ik" else pred[:, :ph + 1]
        pose = pose if self.problem == "ik" else head
        Fx = np.zeros((K, N))
        Fz = np.zeros((K, N))
        Fx[:, fx] = pred[:, len(head[0]):len(head[0]) + len(fx)]
        Fz[:, fz] = pred[:, len(head[0]) + len(fx):]
        ex = [i for i in range(N) if i not in fx]
        ez = [i for i in range(N) if i not in fz]
        if ex:
            _, n, _ = geometry(robot, np.asarray(pose, dtype=float))
            rhs = -np.einsum("kn,knj->kj", Fx[:, fx], n[:, fx, :])
            with np.errstate(all="ignore"):
                Fx[:, ex] = solve_small(np.swapaxes(n[:, ex, :], 1, 2), rhs)
        if ez:
            Fz[:, ez[0]] = -M * G - Fz[:, fz].sum(axis=1)
        return np.concatenate([head, Fx, Fz], axis=1)


def full_names(robot: Robot, problem: str) -> list[str]:
    """Column names of the full unknown vector of ``problem`` ("ik" | "dk")."""
    N = robot.n_cables
    forces = [f"{q}_{i + 1}" for q in ("Fx", "Fz") for i in range(N)]
    if problem == "ik":
        return [f"L0_{i + 1}" for i in range(N)] + forces
    if problem == "dk":
        return robot.pose_names + forces
    raise ValueError(f"problem must be 'ik' or 'dk', got {problem!r}")
