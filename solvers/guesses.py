"""Initial guesses: the rigid guess S_r (straight, inextensible legs) and component mixing."""

from __future__ import annotations

import numpy as np

from .linalg import solve_small
from .robot import G, Robot

__all__ = ["rigid_forces", "rigid_ik", "rigid_pose", "rigid_dk", "mix"]

#: depth (relative to the mean L0) of the DK rigid pose when the spheres do not intersect
NO_INTERSECTION_DEPTH = 1e-3


def rigid_forces(robot: Robot, pose: np.ndarray, M) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Chords rho (K, N) and straight-leg forces Fx, Fz (K, N) at poses (K, pose_dim)."""
    ph = robot.pose_dim - 1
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


def rigid_ik(robot: Robot, pose, M) -> np.ndarray:
    """S_r for the IK: ``[rho_i, Fx_i, Fz_i]`` (K, 3N) from straight-leg statics.

    A negative leg tension t_i (a leg that would push) is kept: it is a guess, not a solution.
    """
    pose = np.atleast_2d(np.asarray(pose, dtype=float))
    with np.errstate(all="ignore"):
        rho, Fx, Fz = rigid_forces(robot, pose, M)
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
    with np.errstate(all="ignore"):
        _, Fx, Fz = rigid_forces(robot, pose, M)
    return np.concatenate([pose, Fx, Fz], axis=1)


def mix(base: np.ndarray, donor: np.ndarray, columns) -> np.ndarray:
    """``base`` (K, n) with ``columns`` (indices into n) taken from ``donor`` (K, n)."""
    out = np.array(base, dtype=float, copy=True)
    out[:, columns] = donor[:, columns]
    return out
