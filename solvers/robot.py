"""Geometry and cable material of N-1 robots (all cables meet at one platform point B).

Units: m, kg, N; g = 9.81 m/s^2; z points up and the winch points lie at z = 0.
A planar robot (2-1) lives in the x-z plane and its poses are ``(x, z)``; a spatial robot
(3-1) has poses ``(x, y, z)``. Robots and cables are read from ``conf/robot/*.yaml`` and
``conf/cable/*.yaml`` (plain YAML, composed by Hydra in the sweep layer).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path

import numpy as np
import yaml

__all__ = ["G", "Cable", "Robot", "CONF_DIR", "load_cable", "load_robot", "available"]

G = 9.81  # m/s^2
CONF_DIR = Path(os.environ.get("CDPR_CONF", Path(__file__).resolve().parent.parent / "conf"))


@dataclass(frozen=True)
class Cable:
    """Cable material. ``diameter`` (m), ``E`` (N/m^2), ``mu`` (kg/m), ``rated_load`` (N)."""

    name: str
    diameter: float
    E: float
    mu: float
    rated_load: float = float("inf")

    @property
    def EA(self) -> float:
        """Axial stiffness E * pi * (diameter/2)^2 (N)."""
        return self.E * np.pi * (0.5 * self.diameter) ** 2

    @property
    def w(self) -> float:
        """Weight per unit length mu * g (N/m)."""
        return self.mu * G


@dataclass(frozen=True)
class Robot:
    """An N-1 robot: winch points ``anchors`` (N, 3) and identical cables.

    ``planar`` robots have their anchors and poses in the x-z plane (y = 0).
    """

    name: str
    anchors: np.ndarray
    cable: Cable
    planar: bool

    @property
    def n_cables(self) -> int:
        return len(self.anchors)

    @property
    def pose_dim(self) -> int:
        """2 for a planar robot (x, z), 3 for a spatial one (x, y, z)."""
        return 2 if self.planar else 3

    @property
    def horizontal_anchors(self) -> np.ndarray:
        """Horizontal coordinates of the anchors, (N, pose_dim - 1)."""
        return self.anchors[:, :1] if self.planar else self.anchors[:, :2]

    @cached_property
    def barycentric_map(self) -> tuple[np.ndarray, np.ndarray]:
        """(P (ph, N), q (N,)): the barycentric coordinates of a horizontal point (ph =
        pose_dim - 1 coordinates) in the anchor triangle (3-1) or segment (2-1) are xy @ P + q."""
        A = self.horizontal_anchors
        T = (A[:-1] - A[-1]).T  # T (l_1, .., l_{N-1}) = xy - A_N
        Tinv = np.linalg.inv(T)
        P = np.column_stack([Tinv.T, -Tinv.T.sum(axis=1)])
        q = np.eye(len(A))[-1] - A[-1] @ P
        return P, q

    @property
    def pose_anchors(self) -> np.ndarray:
        """The anchors in pose coordinates, (N, pose_dim): (x, z) planar, (x, y, z) spatial."""
        return self.anchors[:, ::2] if self.planar else self.anchors

    @property
    def pose_names(self) -> list[str]:
        return ["x", "z"] if self.planar else ["x", "y", "z"]

    def with_cable(self, cable: Cable) -> "Robot":
        return replace(self, cable=cable)

    def with_d(self, d: float) -> "Robot":
        """A planar robot with A2 = (d, 0)."""
        if not self.planar:
            raise ValueError("d applies to planar 2-1 robots only")
        return replace(self, anchors=_planar_anchors(d))


def _planar_anchors(d: float) -> np.ndarray:
    if not d > 0:
        raise ValueError(f"d must be > 0, got {d}")
    return np.array([[0.0, 0.0, 0.0], [float(d), 0.0, 0.0]])


def _read(group: str, name: str) -> dict:
    path = CONF_DIR / group / f"{name}.yaml"
    if not path.is_file():
        raise ValueError(f"unknown {group} {name!r}; available: {', '.join(available(group))}")
    return yaml.safe_load(path.read_text())


def available(group: str) -> list[str]:
    """Names of the configs in ``conf/<group>/``."""
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))


def load_cable(name: str = "dyneema4", **overrides: float) -> Cable:
    """Cable ``conf/cable/<name>.yaml`` with optional field overrides (e.g. ``mu=0.01``)."""
    data = {**_read("cable", name), **overrides}
    return Cable(name=str(data.pop("name")), **{k: float(v) for k, v in data.items()})


def load_robot(name: str, cable: str | Cable = "dyneema4", d: float | None = None) -> Robot:
    """Robot ``conf/robot/<name>.yaml`` with the given cable (name or :class:`Cable`)."""
    data = _read("robot", name)
    cable = cable if isinstance(cable, Cable) else load_cable(cable)
    if data.get("planar"):
        anchors = _planar_anchors(d if d is not None else data["d"])
    else:
        if d is not None:
            raise ValueError("d applies to planar 2-1 robots only")
        anchors = np.asarray(data["anchors"], dtype=float)
    return Robot(name=data["name"], anchors=anchors, cable=cable, planar=bool(data.get("planar")))
