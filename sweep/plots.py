"""PNG plots (matplotlib, headless)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from solvers.robot import Robot  # noqa: E402

__all__ = ["workspace_map", "error_distributions", "pareto", "coverage_curve"]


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


def error_distributions(errors: dict[str, np.ndarray], variables: list[str], path: str | Path,
                        title: str, dpi: int = 110) -> Path:
    """Box plots of absolute errors per variable (one box per model) on a log axis.

    ``errors`` maps a model name to its (S, n_vars) absolute errors.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    n = len(variables)
    fig, axes = plt.subplots(1, n, figsize=(max(2.2 * n, 6.0), 4.2), squeeze=False)
    names = list(errors)
    for j, (ax, var) in enumerate(zip(axes[0], variables)):
        data = [np.clip(errors[m][:, j], 1e-12, None) for m in names]
        ax.boxplot(data, whis=(0, 100), showfliers=False)
        ax.set_yscale("log")
        ax.set_title(var, fontsize=9)
        ax.set_xticks(range(1, len(names) + 1), [str(i + 1) for i in range(len(names))], fontsize=7)
    axes[0][0].set_ylabel("|prediction - exact|  (m or N)")
    fig.suptitle(title + "\n" + "; ".join(f"{i + 1}: {m}" for i, m in enumerate(names)), fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def pareto(table: pd.DataFrame, x: str, y: str, path: str | Path, xlabel: str, ylabel: str,
           dpi: int = 110) -> Path:
    """Scatter of ``x`` (lower is better) against ``y`` (higher is better), Pareto front drawn."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    t = table[[x, y, "formulation"]].dropna().sort_values([x, y], ascending=[True, False])
    front, best = [], -np.inf
    for i, row in t.iterrows():
        if row[y] > best:
            front.append(i)
            best = row[y]
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for form, part in t.groupby("formulation"):
        ax.scatter(part[x], part[y], s=18, label=form, alpha=0.8)
    f = t.loc[front]
    ax.step(f[x], f[y], where="post", color="k", lw=1, label="Pareto front")
    ax.set(xscale="log", xlabel=xlabel, ylabel=ylabel, title="error vs Newton success")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def coverage_curve(names: list[str], coverage: list[int], rows: int, path: str | Path, title: str,
                   dpi: int = 110) -> Path:
    """Cumulative share of solved rows against the position in the strategy."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pos = np.arange(1, len(coverage) + 1)
    share = np.asarray(coverage, dtype=float) / max(rows, 1)
    fig, ax = plt.subplots(figsize=(max(6.4, 0.6 * len(names) + 2), 4.4))
    ax.plot(pos, share, "o-")
    for p, s in zip(pos, share):
        ax.annotate(f"{s:.2%}", (p, s), textcoords="offset points", xytext=(0, 6), ha="center", fontsize=7)
    ax.set_xticks(pos, [n if len(n) < 28 else n[:25] + "..." for n in names], rotation=35, ha="right", fontsize=7)
    ax.set(ylabel="solved (cumulative share)", ylim=(min(share.min(initial=1.0), 1.0) * 0.95, 1.005), title=title)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
