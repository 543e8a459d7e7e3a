"""Workspace key indicators: grid a workspace, solve the IK exactly, map what designers need.

Per pose: maximum cable tension (N) and which cable, tension ratio (max/min over cables),
clearance of the lowest cable point below B (m, >= 0), Newton calls needed.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from solvers.cable import lowest_point, tensions
from solvers.robot import Robot
from solvers.strategy import Strategy

__all__ = ["grid_poses", "key_indicators", "solve_workspace", "workspace_mass_limits"]


def grid_poses(robot: Robot, z_slices, n: int = 41, margin: float = 0.02) -> np.ndarray:
    """Poses (K, pose_dim) on a regular horizontal grid inside the workspace at each z.

    3-1: points of the anchor triangle at barycentric distance >= ``margin`` from its sides;
    2-1: x in [margin d, (1 - margin) d].
    """
    z_slices = np.atleast_1d(np.asarray(z_slices, dtype=float))
    A = robot.horizontal_anchors
    if robot.planar:
        d = A[1, 0] - A[0, 0]
        x = np.linspace(A[0, 0] + margin * d, A[1, 0] - margin * d, n)
        X, Z = np.meshgrid(x, z_slices, indexing="ij")
        return np.column_stack([X.ravel(), Z.ravel()])
    from solvers.validate import barycentric

    lo, hi = A.min(axis=0), A.max(axis=0)
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n), indexing="ij")
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    xy = xy[np.all(barycentric(robot, xy) >= margin, axis=1)]
    return np.column_stack([np.tile(xy, (len(z_slices), 1)), np.repeat(z_slices, len(xy))])


def key_indicators(robot: Robot, frame: pd.DataFrame) -> pd.DataFrame:
    """Adds T_max (N), T_max_cable (1-based), tension_ratio, clearance (m) to a solution frame."""
    N = robot.n_cables
    w, EA = robot.cable.w, robot.cable.EA
    L0 = frame[[f"L0_{i + 1}" for i in range(N)]].to_numpy()
    Fx = frame[[f"Fx_{i + 1}" for i in range(N)]].to_numpy()
    Fz = frame[[f"Fz_{i + 1}" for i in range(N)]].to_numpy()
    t_b, t_a = tensions(L0, Fx, Fz, w)
    t_max = np.maximum(t_b, t_a)
    _, dz = lowest_point(L0, Fx, Fz, w, EA)
    out = frame.copy()
    out["T_max"] = t_max.max(axis=1)
    out["T_max_cable"] = np.argmax(t_max, axis=1) + 1
    out["tension_ratio"] = t_max.max(axis=1) / t_max.min(axis=1)
    out["clearance"] = -dz.min(axis=1)
    return out


def solve_workspace(robot: Robot, poses: np.ndarray, M: float, strategy: Strategy | None = None,
                    certify: bool = True) -> pd.DataFrame:
    """Exact IK at ``poses`` (K, pose_dim) with load ``M`` (kg), plus the key indicators."""
    strategy = strategy or Strategy(problem="ik", robot=robot.name, cable=robot.cable.name)
    X = np.column_stack([poses, np.full(len(poses), float(M))])
    res = strategy.solve(X, robot=robot, certify=certify)
    return key_indicators(robot, res.to_frame())


def workspace_mass_limits(robot: Robot, frame: pd.DataFrame) -> pd.DataFrame:
    """2-1: adds ``M_limit`` (kg), the mass above which no cable dips below B at each pose."""
    from solvers.mass_limit import mass_at_pose

    out = frame.copy()
    out["M_limit"] = mass_at_pose(robot, frame[["x", "z"]].to_numpy()).M
    return out
