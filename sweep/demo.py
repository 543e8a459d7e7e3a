"""The main job on embedded defaults (``make demo``)."""

from __future__ import annotations

from pathlib import Path


from solvers.robot import load_robot

from .plots import workspace_map
from .tables import write_table
from .workspace import grid_poses, solve_workspace

__all__ = ["run_demo"]


def run_demo(out: Path, M: float = 10.0, z_slices=(-4.0, -10.0, -20.0), n: int = 61) -> None:
    """Solve a 3-1 workspace grid exactly and write a CSV and a PNG map of the maximum tension."""
    robot = load_robot("cdpr31")
    poses = grid_poses(robot, z_slices, n)
    frame = solve_workspace(robot, poses, M)
    csv = out / "workspace_ik31.csv"
    write_table(frame, csv)
    png = workspace_map(robot, frame, "T_max", out / "workspace_ik31_Tmax.png", label="max cable tension (N)")
    ok = frame["status"] == "ok"
    top = frame.loc[frame["T_max"].idxmax()]
    print(f"{len(frame)} poses, M = {M} kg: {int(ok.sum())} ok, {int(frame['certified'].sum())} certified, "
          f"guesses {frame['guess'].value_counts().to_dict()}")
    print(f"max tension {top['T_max']:.1f} N (cable {int(top['T_max_cable'])}) at "
          f"({top['x']:.2f}, {top['y']:.2f}, {top['z']:.2f}); mean Newton calls {frame['newton_calls'].mean():.2f}")
    print(f"wrote {csv}\nwrote {png}")
