"""Per-row validation of IK and DK inputs (DESIGN.md, "Invalid input").

Each check returns a boolean mask of the rows it rejects and a message; the first failing
check of a row gives its message. Valid rows go on to the solver, the rest are reported
with ``status=invalid``.
"""

from __future__ import annotations

import numpy as np

from .robot import Robot

__all__ = ["validate_ik", "validate_dk", "barycentric"]

#: relative distance (to the robot size) under which a pose counts as on a vertical plane
PLANE_TOLERANCE = 1e-12


def barycentric(robot: Robot, xy: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (K, 3) of horizontal points (K, 2) in the anchor triangle."""
    tri = robot.horizontal_anchors
    T = np.stack([tri[0] - tri[2], tri[1] - tri[2]], axis=1)
    l12 = np.linalg.solve(T, (xy - tri[2]).T).T
    return np.concatenate([l12, 1.0 - l12.sum(axis=1, keepdims=True)], axis=1)


def _first_message(K: int, checks: list[tuple[np.ndarray, str]]) -> tuple[np.ndarray, np.ndarray]:
    message = np.full(K, "", dtype=object)
    bad = np.zeros(K, dtype=bool)
    for mask, text in checks:
        new = mask & ~bad
        message[new] = text
        bad |= mask
    return ~bad, message


def validate_ik(robot: Robot, pose: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Valid rows (K,) and messages (K,) for IK inputs ``pose`` (K, pose_dim), ``M`` (K,)."""
    K = len(M)
    finite = np.all(np.isfinite(pose), axis=1) & np.isfinite(M)
    safe = np.where(finite[:, None], pose, -1.0)
    size = np.ptp(robot.anchors[:, :2], axis=0).max()
    checks = [
        (~finite, "non-finite input"),
        (finite & ~(M > 0), "load mass M must be > 0"),
        (safe[:, -1] >= 0, "B must lie below the winch plane (z < 0)"),
    ]
    if robot.planar:
        x = safe[:, 0]
        h = np.abs(x[:, None] - robot.anchors[None, :, 0])
        for i in range(robot.n_cables):
            checks.append((h[:, i] <= PLANE_TOLERANCE * size, f"B is exactly below winch {i + 1}: no equilibrium"))
        checks.append(((x < robot.anchors[0, 0]) | (x > robot.anchors[1, 0]),
                       "B is outside the span A1-A2: a cable would have to push"))
    else:
        lam = barycentric(robot, safe[:, :2])
        on_plane = np.abs(lam) <= PLANE_TOLERANCE
        for i in range(robot.n_cables):
            j, k = [c + 1 for c in range(robot.n_cables) if c != i]
            checks.append((on_plane[:, i], f"B is on the vertical plane through A{j} and A{k}: no equilibrium"))
        checks.append((np.any(lam < 0, axis=1), "B is outside the prism through the winch points"))
    return _first_message(K, checks)


def validate_dk(robot: Robot, L0: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Valid rows (K,) and messages (K,) for DK inputs ``L0`` (K, N), ``M`` (K,).

    Lengths with no admissible equilibrium are found by the robust solver, not here.
    """
    K = len(M)
    finite = np.all(np.isfinite(L0), axis=1) & np.isfinite(M)
    checks = [
        (~finite, "non-finite input"),
        (finite & ~(M > 0), "load mass M must be > 0"),
        (finite & ~np.all(L0 > 0, axis=1), "cable lengths L0 must be > 0"),
    ]
    return _first_message(K, checks)
