"""Initial guesses: the rigid guess S_r (straight, inextensible legs) and component mixing."""

from __future__ import annotations

import math

import numpy as np

from .linalg import cramer2, cramer3, solve_small
from .robot import G, Robot

__all__ = ["rigid_forces", "rigid_ik", "rigid_pose", "rigid_dk", "mix"]

#: depth (relative to the mean L0) of the DK rigid pose when the spheres do not intersect
NO_INTERSECTION_DEPTH = 1e-3


def rigid_forces(robot: Robot, pose: np.ndarray, M) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Chords rho (K, N) and straight-leg forces Fx, Fz (K, N) at poses (K, pose_dim) with
    load masses M (K,); one pose is computed on Python floats (:func:`_rigid_forces1`), with
    the same bits. Rows whose legs do not span the space (B on an anchor, or level with the
    anchors) give inf/NaN."""
    if len(pose) == 1:
        try:
            return _rigid_forces1(robot, pose[0].tolist(), float(np.reshape(M, -1)[0]))
        except ZeroDivisionError:  # the arrays give its inf/NaN
            pass
    ph = robot.pose_dim - 1
    with np.errstate(all="ignore"):
        vec = pose[:, None, :] - robot.pose_anchors[None]  # B - A_i (K, N, pose_dim)
        sq = vec * vec
        h2 = sq[..., 0] if ph == 1 else sq[..., 0] + sq[..., 1]
        rho = np.sqrt(h2 + sq[..., ph])
        u = vec / rho[..., None]
        rhs = np.zeros((len(pose), ph + 1))
        rhs[:, ph] = M
        rhs[:, ph] *= -G
        t = solve_small(np.swapaxes(u, 1, 2), rhs)  # sum_i t_i u_i = (0, .., -M g)
        t /= rho
        return rho, t * np.sqrt(h2), t * vec[..., ph]


def _rigid_forces1(robot: Robot, p: list[float], M: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`rigid_forces` of one pose ``p`` on Python floats, the same operations (a numpy
    call on a small array costs as much as ~20 float operations); raises ZeroDivisionError
    where the arrays give inf/NaN."""
    ph = len(p) - 1
    vec = [[pj - aj for pj, aj in zip(p, a)] for a in robot.pose_anchors.tolist()]
    h2 = [e[0] * e[0] if ph == 1 else e[0] * e[0] + e[1] * e[1] for e in vec]
    rho = [math.sqrt(s + e[ph] * e[ph]) for s, e in zip(h2, vec)]
    rows = [[e[r] / c for e, c in zip(vec, rho)] for r in range(ph + 1)]  # rows of (u_1 .. u_N)
    rhs = [0.0] * ph + [M * -G]
    t = cramer2(*rows[0], *rows[1], *rhs) if ph == 1 else cramer3(*rows[0], *rows[1], *rows[2], *rhs)
    t = [ti / c for ti, c in zip(t, rho)]
    return (np.array([rho]), np.array([[ti * math.sqrt(s) for ti, s in zip(t, h2)]]),
            np.array([[ti * e[ph] for ti, e in zip(t, vec)]]))


def rigid_ik(robot: Robot, pose, M) -> np.ndarray:
    """S_r for the IK: ``[rho_i, Fx_i, Fz_i]`` (K, 3N) from straight-leg statics.

    A negative leg tension t_i (a leg that would push) is kept: it is a guess, not a solution.
    """
    rho, Fx, Fz = rigid_forces(robot, np.atleast_2d(np.asarray(pose, dtype=float)), M)
    return np.concatenate([rho, Fx, Fz], axis=1)


def rigid_pose(robot: Robot, L0) -> tuple[np.ndarray, np.ndarray]:
    """Lower intersection of the spheres |A_i B| = L0_i: poses (K, pose_dim) and a flag (K,)
    that is False where the spheres do not intersect.

    Where they do not intersect the pose is still defined: the horizontal position solving
    the linearized sphere equations (radical centre) at depth ``NO_INTERSECTION_DEPTH`` x
    mean(L0) below the anchor plane.
    """
    L0 = np.atleast_2d(np.asarray(L0, dtype=float))
    Ah = robot.horizontal_anchors
    # 2 (A_i - A_1) . B_h = L0_1^2 - L0_i^2 + |A_i|^2 - |A_1|^2   (anchors at z = 0)
    A = 2.0 * (Ah[1:] - Ah[0])[None].repeat(len(L0), axis=0)
    b = L0[:, :1] ** 2 - L0[:, 1:] ** 2 + (np.sum(Ah[1:] ** 2, axis=1) - np.sum(Ah[0] ** 2))[None]
    with np.errstate(all="ignore"):
        Bh = solve_small(A, b)
        z2 = L0[:, 0] ** 2 - np.sum((Bh - Ah[0]) ** 2, axis=1)
    floor = (NO_INTERSECTION_DEPTH * L0.mean(axis=1)) ** 2
    intersects = z2 > floor
    z = -np.sqrt(np.where(intersects, z2, floor))
    return np.concatenate([Bh, z[:, None]], axis=1), intersects


def rigid_dk(robot: Robot, L0, M) -> np.ndarray:
    """S_r for the DK: ``[pose, Fx_i, Fz_i]`` (K, pose_dim + 2N) at :func:`rigid_pose`."""
    pose, _ = rigid_pose(robot, L0)
    _, Fx, Fz = rigid_forces(robot, pose, M)
    return np.concatenate([pose, Fx, Fz], axis=1)


def mix(base: np.ndarray, donor: np.ndarray, columns) -> np.ndarray:
    """``base`` (K, n) with ``columns`` (indices into n) taken from ``donor`` (K, n)."""
    out = np.array(base, dtype=float, copy=True)
    out[:, columns] = donor[:, columns]
    return out
