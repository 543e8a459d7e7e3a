"""PNG plots (matplotlib, headless)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from solvers.robot import Robot  # noqa: E402

__all__ = ["workspace_map"]


def workspace_map(robot: Robot, frame: pd.DataFrame, column: str, path: str | Path,
                  label: str | None = None, dpi: int = 110) -> Path:
    """Map of ``column`` over the workspace: one panel per z-slice (3-1) or an x-z map (2-1).

    The maximum is marked; rows without a value (failed or invalid) are left blank.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    label = label or column
    ok = frame[frame[column].notna()]
    vmin, vmax = ok[column].min(), ok[column].max()
    if robot.planar:
        fig, ax = plt.subplots(figsize=(6.4, 4.0))
        sc = ax.scatter(ok["x"], ok["z"], c=ok[column], s=12, cmap="viridis", vmin=vmin, vmax=vmax)
        top = ok.loc[ok[column].idxmax()]
        ax.plot(top["x"], top["z"], "r*", ms=14, label=f"max {top[column]:.4g} at ({top['x']:.2f}, {top['z']:.2f})")
        ax.plot(robot.anchors[:, 0], robot.anchors[:, 2], "ks", ms=8)
        ax.set(xlabel="x (m)", ylabel="z (m)", title=f"{robot.name}: {label}")
        ax.legend(loc="lower right", fontsize=8)
        fig.colorbar(sc, ax=ax, label=label)
    else:
        slices = np.sort(ok["z"].unique())[::-1]
        fig, axes = plt.subplots(1, len(slices), figsize=(4.2 * len(slices), 4.0), squeeze=False)
        tri = np.vstack([robot.anchors[:, :2], robot.anchors[:1, :2]])
        for ax, z in zip(axes[0], slices):
            part = ok[ok["z"] == z]
            sc = ax.scatter(part["x"], part["y"], c=part[column], s=10, cmap="viridis", vmin=vmin, vmax=vmax)
            top = part.loc[part[column].idxmax()]
            ax.plot(top["x"], top["y"], "r*", ms=14)
            ax.plot(tri[:, 0], tri[:, 1], "k-", lw=1)
            ax.set(title=f"z = {z:g} m, max {top[column]:.4g}", xlabel="x (m)", ylabel="y (m)", aspect="equal")
        fig.colorbar(sc, ax=list(axes[0]), label=label, shrink=0.85)
        fig.suptitle(f"{robot.name} ({robot.cable.name}): {label}")
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
