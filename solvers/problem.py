"""Problem kinds (IK, DK): input and unknown columns, systems, rigid guesses, validation."""

from __future__ import annotations

import numpy as np

from .guesses import rigid_dk, rigid_ik
from .robot import Robot
from .systems import DKSystem, IKSystem, full_names
from .validate import validate_dk, validate_ik

__all__ = ["PROBLEMS", "input_names", "unknown_names", "solution_names", "make_system", "rigid_guess", "validate"]

PROBLEMS = ("ik", "dk")


def _check(problem: str) -> None:
    if problem not in PROBLEMS:
        raise ValueError(f"problem must be one of {PROBLEMS}, got {problem!r}")


def input_names(robot: Robot, problem: str) -> list[str]:
    """Input columns: IK ``x, [y,] z, M``; DK ``L0_1 .. L0_N, M``."""
    _check(problem)
    head = robot.pose_names if problem == "ik" else [f"L0_{i + 1}" for i in range(robot.n_cables)]
    return head + ["M"]


def unknown_names(robot: Robot, problem: str) -> list[str]:
    """Columns of the full unknown vector (the layout of the systems)."""
    _check(problem)
    return full_names(robot, problem)


def solution_names(robot: Robot) -> list[str]:
    """Solution columns of both problems: ``x, [y,] z, M`` then ``L0_i, Fx_i, Fz_i`` per cable."""
    per_cable = [f"{q}_{i + 1}" for i in range(robot.n_cables) for q in ("L0", "Fx", "Fz")]
    return robot.pose_names + ["M"] + per_cable


def _split(robot: Robot, problem: str, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    X = np.asarray(X, dtype=float)
    n_in = (robot.pose_dim if problem == "ik" else robot.n_cables) + 1  # len(input_names(...))
    if X.ndim != 2 or X.shape[1] != n_in or problem not in PROBLEMS:
        raise ValueError(f"{problem} inputs must be (K, {len(input_names(robot, problem))}): "
                         f"{input_names(robot, problem)}; got shape {X.shape}")
    return X[:, :-1], X[:, -1]


def make_system(robot: Robot, problem: str, X: np.ndarray) -> IKSystem | DKSystem:
    """The system of inputs ``X`` (K, n_in) in :func:`input_names` order."""
    head, M = _split(robot, problem, X)
    return IKSystem(robot, head, M) if problem == "ik" else DKSystem(robot, head, M)


def rigid_guess(robot: Robot, problem: str, X: np.ndarray) -> np.ndarray:
    """S_r as a full unknown vector (K, 3N)."""
    head, M = _split(robot, problem, X)
    return rigid_ik(robot, head, M) if problem == "ik" else rigid_dk(robot, head, M)


def validate(robot: Robot, problem: str, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Valid rows (K,) and messages (K,)."""
    head, M = _split(robot, problem, X)
    return validate_ik(robot, head, M) if problem == "ik" else validate_dk(robot, head, M)


def solution_table(robot: Robot, problem: str, X: np.ndarray, u: np.ndarray) -> dict[str, np.ndarray]:
    """Columns of :func:`solution_names` from inputs ``X`` and full unknowns ``u`` (K, 3N)."""
    cols = dict(zip(input_names(robot, problem), np.asarray(X, dtype=float).T))
    cols.update(zip(unknown_names(robot, problem), u.T))
    return {name: cols[name] for name in solution_names(robot)}
