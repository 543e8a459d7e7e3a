"""Per-row validation of IK and DK inputs (DESIGN.md, "Invalid input").

Each check returns a boolean mask of the rows it rejects and a message; the first failing
check of a row gives its message. Valid rows go on to the solver, the rest are reported
with ``status=invalid``.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .linalg import filled, matmul_rows
from .robot import Robot

__all__ = ["validate_ik", "validate_dk", "barycentric"]

#: relative distance (to the robot size) under which a pose counts as on a vertical plane
PLANE_TOLERANCE = 1e-12


def barycentric(robot: Robot, xy: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (K, N) of horizontal points (K, pose_dim - 1) in the anchor
    triangle (3-1) or segment (2-1)."""
    P, q = robot.barycentric_map
    lam = matmul_rows(xy, P)
    lam += q
    return lam


def _first_message(checks: list[tuple[np.ndarray, str]]) -> tuple[np.ndarray, np.ndarray]:
    """Valid rows (K,) and the message of each row's first failing check (K,): ``checks``
    are (mask (K,) or (K, c) of rejected rows, one message per column)."""
    masks, texts = [], []
    for mask, text in checks:
        masks.append(mask)
        texts += [text] if isinstance(text, str) else text
    masks = np.concatenate([m.reshape(len(m), -1) for m in masks], axis=1)
    bad = masks.any(axis=1)
    message = filled(len(masks), "", object)
    if np.count_nonzero(bad):
        message[bad] = np.array(texts, dtype=object)[masks[bad].argmax(axis=1)]
    return ~bad, message


@functools.cache
def _plane_messages(N: int, planar: bool) -> list[str]:
    """The message of a pose on each vertical plane of the robot (below a winch for 2-1)."""
    if planar:
        return [f"B is exactly below winch {i + 1}: no equilibrium" for i in range(N)]
    others = [[c + 1 for c in range(N) if c != i] for i in range(N)]
    return [f"B is on the vertical plane through A{j} and A{k}: no equilibrium" for j, k in others]


def validate_ik(robot: Robot, pose: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Valid rows (K,) and messages (K,) for IK inputs ``pose`` (K, pose_dim), ``M`` (K,)."""
    if len(pose) == 1 and _valid1_ik(robot, pose, float(M[0])):
        return np.ones(1, dtype=bool), filled(1, "", object)
    finite = np.isfinite(pose).all(axis=1)
    finite &= np.isfinite(M)
    safe = pose if np.count_nonzero(finite) == len(finite) else np.where(finite[:, None], pose, -1.0)
    N = robot.n_cables
    checks = [
        (~finite, "non-finite input"),
        (~(M > 0), "load mass M must be > 0"),
        (safe[:, -1] >= 0, "B must lie below the winch plane (z < 0)"),
    ]
    if robot.planar:
        x, xa = safe[:, 0], robot.anchors[:, 0]
        size = float(xa.max() - xa.min())
        checks.append((np.abs(x[:, None] - xa[None]) <= PLANE_TOLERANCE * size, _plane_messages(N, True)))
        checks.append(((x < xa[0]) | (x > xa[1]), "B is outside the span A1-A2: a cable would have to push"))
    else:
        lam = barycentric(robot, safe[:, :2])
        checks.append((np.abs(lam) <= PLANE_TOLERANCE, _plane_messages(N, False)))
        checks.append(((lam < 0).any(axis=1), "B is outside the prism through the winch points"))
    return _first_message(checks)


def _valid1_ik(robot: Robot, pose: np.ndarray, M: float) -> bool:
    """Whether one pose (1, pose_dim) passes every check of :func:`validate_ik`: the same
    comparisons of the same numbers, on Python floats (the common case of a single solve,
    without the checks' numpy calls)."""
    p = pose[0].tolist()
    if not (all(map(math.isfinite, p)) and math.isfinite(M) and M > 0 and p[-1] < 0):
        return False
    if robot.planar:
        xa = robot.anchors[:, 0].tolist()
        tol = PLANE_TOLERANCE * (max(xa) - min(xa))
        return xa[0] <= p[0] <= xa[1] and all(abs(p[0] - a) > tol for a in xa)
    P, q = robot.barycentric_map  # barycentric()'s operations on floats
    x, y = p[0], p[1]
    return min(x * a + y * b + c for a, b, c in zip(*P.tolist(), q.tolist())) > PLANE_TOLERANCE


def validate_dk(robot: Robot, L0: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Valid rows (K,) and messages (K,) for DK inputs ``L0`` (K, N), ``M`` (K,).

    Lengths with no admissible equilibrium are found by the robust solver, not here.
    """
    finite = np.isfinite(L0).all(axis=1)
    finite &= np.isfinite(M)
    return _first_message([
        (~finite, "non-finite input"),
        (~(M > 0), "load mass M must be > 0"),
        (~(L0 > 0).all(axis=1), "cable lengths L0 must be > 0"),
    ])
