"""Training and verification datasets (paper V and VI): exact labels, parquet, cached by spec.

A :class:`DatasetSpec` (flat, primitive fields: usable as a Hydra structured config) names a
domain and its filters; :func:`generate` labels every input row with the robust solver
(``Strategy(...).solve(X, fallback=True, certify=False)``: S_r + Newton, then continuation),
keeps the rows with ``status == 'ok'`` that pass the filters, and writes::

    root/<name>-<hash12>/data.parquet   the rows
                        spec.json      the resolved spec (hash12 = sweep.jobs.job_key of it)
                        meta.json      row and drop counts, sha256 of data.parquet, time, versions

meta.json is written last: a folder without it (or whose parquet does not match its sha256)
is regenerated; a complete one is a cache hit. Units: m, kg, N.

Kinds (the named specs live in ``conf/dataset/<name>.yaml``):

- ``ik31_grid`` (paper VI.A): xy on a triangular lattice with ``xy_divisions`` steps per side
  of the anchor triangle shrunk so that its sides lie ``xy_margin`` m inside the vertical
  planes of the prism ((n+1)(n+2)/2 points: n = 19 -> 210, the paper had 202);
  z on ``z_range``, M on ``M_range``.
- ``dk31_grid`` (paper VI.B) and ``dk21`` (V.B): every L0_i on ``L0_range``, M on ``M_range``.
- ``ik21`` (V.A): x on ``n_x`` points of [x_min, d - x_min], z on ``n_z`` points of
  [-d/2, -1]; per pose ``n_masses`` masses log-spaced from ``mass_min`` up to (excluding) the
  pose's mass limit (:func:`solvers.mass_limit.mass_at_pose`); poses whose limit is not
  above ``mass_min`` give no rows.
- ``mass_limit21`` (V.A.2): ``n_d`` values of d on ``d_range`` (d > 2 leaves a non-empty
  workspace z in [-d/2, -1]) times ``n_ratio`` values of x_min/d log-spaced on
  ``x_min_ratio``; label M_l and where it is attained (x, z), by
  :func:`solvers.mass_limit.workspace_mass_limit`.
- ``random``: ``size`` kept rows drawn from ``seed`` over the same domains, continuous:
  3-1 IK xy uniform in the shrunk triangle, except a share ``near_plane_share`` at a distance
  uniform in ``near_plane_distance`` from a random vertical plane of the prism; z uniform on
  ``z_range``; M uniform (log-uniform if ``M_log``) on ``M_range``. 2-1 IK: x, z uniform,
  M log-uniform from ``mass_min`` to the pose's limit. DK: L0_i, M uniform on the grid's
  ranges. Mass limit: d uniform, x_min/d log-uniform. Candidates are drawn as one stream (one
  row of uniforms each) and the first ``size`` kept ones are the set, so the result does not
  depend on the batch size.

Columns of IK/DK rows: :func:`solvers.problem.solution_names` (``x, [y,] z, M, L0_i, Fx_i,
Fz_i``), then per cable ``T_B_i, T_A_i`` (tensions at B and A, N) and ``low_i`` (altitude of
cable i's lowest point minus z_B, m, <= 0), then ``sr_converged`` and ``sr_iterations``: Newton
from S_r alone with the spec's settings (the paper's plain Newton). Mass-limit rows: ``d,
x_min, M_l, x, z``.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import hashlib
import importlib.metadata
import io
import json
import logging
import numbers
import platform
import re
import time
import typing
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, Optional

import numpy as np
import pandas as pd
import yaml
from tqdm import tqdm

from solvers.cable import lowest_point, tensions
from solvers.mass_limit import mass_at_pose, workspace_mass_limit
from solvers.newton import NewtonOptions, newton
from solvers.problem import input_names, make_system, rigid_guess, solution_names, solution_table
from solvers.robot import CONF_DIR, Robot, load_robot
from solvers.strategy import Strategy
from solvers.systems import Formulation

from .jobs import atomic_write_bytes, atomic_write_json, job_key, to_jsonable

__all__ = ["KINDS", "DatasetSpec", "Dataset", "generate", "load_spec", "available_specs", "DATASET_DIR"]

log = logging.getLogger(__name__)

#: kind -> (problem, planar robot?) of the paper's sets; ``random`` takes any combination
KINDS: dict[str, tuple[str, bool] | None] = {
    "ik31_grid": ("ik", False),
    "dk31_grid": ("dk", False),
    "ik21": ("ik", True),
    "dk21": ("dk", True),
    "mass_limit21": ("mass_limit", True),
    "random": None,
}
PROBLEMS = ("ik", "dk", "mass_limit")
#: the ranges each grid kind steps through
_GRID_RANGES = {"ik31_grid": ("z_range", "M_range"), "dk31_grid": ("L0_range", "M_range"),
                "dk21": ("L0_range", "M_range")}
DATASET_DIR = CONF_DIR / "dataset"
MASS_LIMIT_COLUMNS = ["d", "x_min", "M_l", "x", "z"]
_NEWTON = NewtonOptions()
_MAX_OVERSAMPLING = 100  # random sets give up after size * this many candidates


@dataclass  # not frozen: OmegaConf makes frozen structured configs read-only
class DatasetSpec:
    """A dataset: domain, filters and the Newton settings of the S_r outcome (see module doc).

    Ranges ``(first, last, step)`` are grids including ``last`` when it lies on the grid;
    random sets draw in ``[first, last]`` (``(first, last)`` is enough for them). Lists are
    accepted for tuples (YAML, Hydra).
    """

    name: str
    kind: str
    problem: str  # ik | dk | mass_limit
    robot: str  # cdpr21 | cdpr31
    cable: str = "dyneema4"
    d: Optional[float] = None  # m, 2-1 only (None: conf/robot default; mass_limit: per row)
    seed: int = 0
    size: int = 1000  # random sets: rows kept
    subsample: int = 1  # grids: label every subsample-th input row (1: the full grid)
    # 3-1 IK domain
    z_range: tuple[float, ...] = (-20.0, -6.0, 2.0)  # m
    xy_divisions: int = 19
    xy_margin: float = 0.1  # m inside the vertical planes of the prism
    near_plane_share: float = 0.0  # random 3-1 IK: share of poses near a vertical plane
    near_plane_distance: tuple[float, float] = (0.05, 0.5)  # m
    # loads and lengths
    M_range: tuple[float, ...] = (1.0, 101.0, 10.0)  # kg
    M_log: bool = False  # random sets: log-uniform M
    L0_range: tuple[float, ...] = (1.0, 31.0, 2.0)  # m, DK
    # 2-1 IK domain
    x_min: float = 0.2  # m
    n_x: int = 48
    n_z: int = 17
    n_masses: int = 12
    mass_min: float = 0.1  # kg
    # 2-1 mass limit domain
    d_range: tuple[float, float] = (2.2, 20.0)  # m
    x_min_ratio: tuple[float, float] = (0.01, 0.2)  # x_min / d
    n_d: int = 173
    n_ratio: int = 5
    mass_limit_grid: int = 41  # n_grid of workspace_mass_limit
    # filters
    lowest_point_margin: Optional[float] = None  # m: drop rows with a cable point below z_B - margin
    filter_tension: bool = False  # drop rows with a tension above max_tension
    max_tension: Optional[float] = None  # N (set: filter on; None with the filter: cable rated load)
    # Newton settings of the S_r outcome (and of the labelling strategy)
    max_iter: int = _NEWTON.max_iter
    tol: float = _NEWTON.tol
    eps: float = _NEWTON.eps

    def __post_init__(self) -> None:
        hints = typing.get_type_hints(type(self))
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _coerce(f.name, hints[f.name], getattr(self, f.name)))
        self._check()

    # -- validation ----------------------------------------------------------------------
    def _check(self) -> None:
        _require(self.kind in KINDS, f"kind must be one of {list(KINDS)}, got {self.kind!r}")
        _require(self.problem in PROBLEMS, f"problem must be one of {PROBLEMS}, got {self.problem!r}")
        robot = self.make_robot()
        expected = KINDS[self.kind]
        if expected is not None:
            _require((self.problem, robot.planar) == expected,
                     f"kind {self.kind!r} is the {expected[0]} of a {'planar' if expected[1] else 'spatial'} "
                     f"robot, got problem={self.problem!r} robot={self.robot!r}")
        if self.problem == "mass_limit":
            _require(robot.planar, "the mass limit is defined for planar 2-1 robots")
            _require(self.d is None, "mass-limit sets vary d per row (d_range): leave d unset")
        _require(self.seed >= 0, f"seed must be >= 0, got {self.seed}")
        for key in ("size", "subsample", "xy_divisions", "n_x", "n_z", "n_masses", "n_d", "n_ratio"):
            _require(getattr(self, key) >= 1, f"{key} must be >= 1, got {getattr(self, key)}")
        _require(self.mass_limit_grid >= 2, f"mass_limit_grid must be >= 2, got {self.mass_limit_grid}")
        for key in _GRID_RANGES.get(self.kind, ()):
            _require(len(getattr(self, key)) == 3, f"{key}: kind {self.kind!r} needs (first, last, step)")
        _check_range("z_range", self.z_range, hi=0.0)
        _check_range("M_range", self.M_range, lo=0.0)
        _check_range("L0_range", self.L0_range, lo=0.0)
        _check_range("near_plane_distance", self.near_plane_distance, lo=0.0)
        _check_range("d_range", self.d_range, lo=2.0)
        _check_range("x_min_ratio", self.x_min_ratio, lo=0.0, hi=0.5)
        _require(0.0 <= self.near_plane_share <= 1.0, f"near_plane_share must lie in [0, 1], got {self.near_plane_share}")
        _require(self.mass_min > 0, f"mass_min must be > 0, got {self.mass_min}")
        if robot.planar:
            span = robot.anchors[1, 0]
            _require(0 < self.x_min < 0.5 * span, f"x_min must lie in (0, d/2) = (0, {0.5 * span}), got {self.x_min}")
            _require(span > 2.0 or self.problem != "ik", f"d = {span} leaves no workspace z in [-d/2, -1]")
        else:
            inradius = _incircle(robot)[1]
            _require(0 <= self.xy_margin < inradius, f"xy_margin must lie in [0, {inradius:.4g}), got {self.xy_margin}")
            _require(self.near_plane_distance[1] < inradius,
                     f"near_plane_distance must stay below the inradius {inradius:.4g}")
        if self.lowest_point_margin is not None:
            _require(self.lowest_point_margin >= 0, f"lowest_point_margin must be >= 0, got {self.lowest_point_margin}")
        if self.max_tension is not None:
            _require(self.max_tension > 0, f"max_tension must be > 0, got {self.max_tension}")
        self.newton_options()  # NewtonOptions validates max_iter, tol, eps

    # -- derived -------------------------------------------------------------------------
    def make_robot(self) -> Robot:
        """The robot with the spec's cable (and d for 2-1)."""
        return load_robot(self.robot, self.cable, d=self.d)

    def newton_options(self) -> NewtonOptions:
        """The paper's plain Newton with the spec's settings: the ``sr_*`` columns measure its
        S_r claims (the labels are the unique roots whichever Newton finds them)."""
        return NewtonOptions(max_iter=self.max_iter, tol=self.tol, eps=self.eps, interior=None)

    def resolved(self) -> "DatasetSpec":
        """Defaults filled from conf: d of 2-1 kinematics, the tension limit (rated load)."""
        changes: dict[str, Any] = {}
        robot = self.make_robot()
        if robot.planar and self.problem != "mass_limit":
            changes["d"] = float(robot.anchors[1, 0])
        if self.filter_tension or self.max_tension is not None:
            changes["filter_tension"] = True
            changes["max_tension"] = self.max_tension if self.max_tension is not None else robot.cable.rated_load
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def key(self) -> str:
        """12 hex digits of :func:`sweep.jobs.job_key` of the resolved spec."""
        return job_key(self.resolved().to_dict())[:12]

    def folder(self, root: Path) -> Path:
        return Path(root) / f"{self.name}-{self.key()}"


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise ValueError(f"DatasetSpec: {message}")


def _check_range(name: str, rng: tuple[float, ...], lo: float | None = None, hi: float | None = None) -> None:
    """(first, last[, step]): first <= last, step > 0, strictly inside (lo, hi)."""
    _require(len(rng) in (2, 3), f"{name}: expected (first, last) or (first, last, step), got {rng}")
    first, last = rng[0], rng[1]
    _require(first <= last, f"{name}: first {first} must be <= last {last}")
    _require(len(rng) < 3 or rng[2] > 0, f"{name}: step must be > 0, got {rng[-1]}")
    _require(lo is None or first > lo, f"{name}: values must be > {lo}, got {first}")
    _require(hi is None or last < hi, f"{name}: values must be < {hi}, got {last}")


def _coerce(name: str, hint: Any, value: Any) -> Any:
    """``value`` converted to the field type ``hint`` (lists -> tuples, ints -> floats), or ValueError."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is typing.Union:
        if value is None:
            return None
        (hint,) = [a for a in args if a is not type(None)]
        origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is tuple:
        if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
            raise ValueError(f"DatasetSpec.{name}: expected a sequence, got {value!r}")
        items = list(value)
        if args[-1] is not Ellipsis and len(items) != len(args):
            raise ValueError(f"DatasetSpec.{name}: expected {len(args)} values, got {items!r}")
        return tuple(_coerce(name, args[0], v) for v in items)
    ok = {
        bool: isinstance(value, bool),
        int: isinstance(value, numbers.Real) and not isinstance(value, bool) and float(value).is_integer(),
        float: isinstance(value, numbers.Real) and not isinstance(value, bool),
        str: isinstance(value, str),
    }[hint]
    if not ok or (hint is float and not np.isfinite(value)):
        raise ValueError(f"DatasetSpec.{name}: expected a finite {hint.__name__}, got {value!r}")
    return hint(value)


# -- named specs ---------------------------------------------------------------------------
def available_specs() -> list[str]:
    """Names of the specs in ``conf/dataset/``."""
    return sorted(p.stem for p in DATASET_DIR.glob("*.yaml"))


def load_spec(name: str, **overrides: Any) -> DatasetSpec:
    """The spec ``conf/dataset/<name>.yaml`` with field ``overrides`` (e.g. ``size=50``)."""
    path = DATASET_DIR / f"{name}.yaml"
    if not path.is_file():
        raise ValueError(f"unknown dataset {name!r}; available: {', '.join(available_specs())}")
    data = {"name": name, **(yaml.safe_load(path.read_text()) or {}), **overrides}
    unknown = set(data) - {f.name for f in dataclasses.fields(DatasetSpec)}
    if unknown:
        raise ValueError(f"{path}: unknown DatasetSpec field(s) {sorted(unknown)}")
    return DatasetSpec(**data)


# -- domains ---------------------------------------------------------------------------------
def _grid_values(rng: tuple[float, float, float]) -> np.ndarray:
    """first, first + step, ... up to last (inclusive when on the grid)."""
    first, last, step = rng
    return first + step * np.arange(int(np.floor((last - first) / step + 1e-9)) + 1)


def _lerp(rng: tuple[float, ...], u: np.ndarray) -> np.ndarray:
    """rng[0] + (rng[1] - rng[0]) u."""
    return rng[0] + (rng[1] - rng[0]) * u


def _log_lerp(lo: float, hi: float | np.ndarray, u: np.ndarray) -> np.ndarray:
    """lo (hi / lo)^u: log-uniform for uniform u."""
    return lo * (np.asarray(hi) / lo) ** u


def _product(*factors: np.ndarray) -> np.ndarray:
    """Rows of the Cartesian product of factors (n_i,) or (n_i, c_i); the last varies fastest."""
    factors = tuple(f.reshape(len(f), -1) for f in factors)
    idx = np.meshgrid(*[np.arange(len(f)) for f in factors], indexing="ij")
    return np.concatenate([f[i.ravel()] for f, i in zip(factors, idx)], axis=1)


def _incircle(robot: Robot) -> tuple[np.ndarray, float]:
    """Incenter (2,) and inradius (m) of the anchor triangle of a 3-1 robot."""
    A = robot.horizontal_anchors
    sides = np.linalg.norm(A[[1, 2, 0]] - A[[2, 0, 1]], axis=1)  # side i is opposite vertex i
    e1, e2 = A[1] - A[0], A[2] - A[0]
    area = 0.5 * abs(e1[0] * e2[1] - e1[1] * e2[0])
    return sides @ A / sides.sum(), 2.0 * area / sides.sum()


def _inner_triangles(robot: Robot, margin: np.ndarray) -> np.ndarray:
    """Vertices (K, 3, 2) of the triangles whose sides lie ``margin`` (K,) m inside the prism's."""
    centre, inradius = _incircle(robot)
    scale = 1.0 - np.atleast_1d(margin) / inradius
    return centre + (robot.horizontal_anchors - centre)[None] * scale[:, None, None]


def _triangle_lattice(robot: Robot, n: int, margin: float) -> np.ndarray:
    """(n+1)(n+2)/2 points (K, 2): n steps per side of the triangle ``margin`` m inside the prism."""
    ij = np.array([(i, j, n - i - j) for i in range(n + 1) for j in range(n + 1 - i)], dtype=float)
    return ij / n @ _inner_triangles(robot, np.array([margin]))[0]


def _masses_below_limit(spec: DatasetSpec, robot: Robot, pose: np.ndarray,
                        frac: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """2-1 IK masses mass_min * (M_l / mass_min)^frac (K,) below each pose's limit, and reasons."""
    limit = mass_at_pose(robot, pose).M
    reason = np.where(np.isnan(limit), "mass limit: S_M Newton failed at the pose",
                      np.where(limit > spec.mass_min, "", "mass limit at the pose not above mass_min"))
    M = _log_lerp(spec.mass_min, np.where(reason == "", limit, spec.mass_min), frac)
    return M, reason.astype(object)


def _mass_limit_inputs(d: np.ndarray, ratio: np.ndarray) -> np.ndarray:
    """Rows [d, x_min] (K, 2) from d (K,) and x_min / d (K,)."""
    return np.column_stack([d, ratio * d])


def _grid(spec: DatasetSpec, robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """Input rows (K, n_in) of a grid kind and their pre-solve drop reasons ('' = label it)."""
    N = robot.n_cables
    if spec.kind == "ik31_grid":
        X = _product(_triangle_lattice(robot, spec.xy_divisions, spec.xy_margin),
                     _grid_values(spec.z_range), _grid_values(spec.M_range))
    elif spec.kind in ("dk31_grid", "dk21"):
        X = _product(*[_grid_values(spec.L0_range)] * N, _grid_values(spec.M_range))
    elif spec.kind == "ik21":
        d = robot.anchors[1, 0]
        P = _product(np.linspace(spec.x_min, d - spec.x_min, spec.n_x), np.linspace(-0.5 * d, -1.0, spec.n_z),
                     np.linspace(0.0, 1.0, spec.n_masses + 1)[:-1])[::spec.subsample]
        M, reason = _masses_below_limit(spec, robot, P[:, :2], P[:, 2])
        return np.column_stack([P[:, :2], M]), reason
    else:  # mass_limit21
        P = _product(np.linspace(*spec.d_range, spec.n_d), _log_lerp(*spec.x_min_ratio, np.linspace(0, 1, spec.n_ratio)))
        X = _mass_limit_inputs(P[:, 0], P[:, 1])
    X = X[::spec.subsample]
    return X, np.full(len(X), "", dtype=object)


def _uniform_width(spec: DatasetSpec, robot: Robot) -> int:
    """Uniforms per candidate of a random set."""
    if spec.problem == "mass_limit":
        return 2
    if spec.problem == "dk":
        return robot.n_cables + 1
    return 3 if robot.planar else 6


def _draw(spec: DatasetSpec, robot: Robot, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Candidates (K, n_in) of a random set from uniforms U (K, width) and pre-solve reasons."""
    K = len(U)
    reason = np.full(K, "", dtype=object)

    def mass(u: np.ndarray) -> np.ndarray:
        return _log_lerp(spec.M_range[0], spec.M_range[1], u) if spec.M_log else _lerp(spec.M_range, u)

    if spec.problem == "mass_limit":
        return _mass_limit_inputs(_lerp(spec.d_range, U[:, 0]), _log_lerp(*spec.x_min_ratio, U[:, 1])), reason
    if spec.problem == "dk":
        N = robot.n_cables
        return np.column_stack([_lerp(spec.L0_range, U[:, :N]), mass(U[:, N])]), reason
    if robot.planar:
        d = robot.anchors[1, 0]
        pose = np.column_stack([_lerp((spec.x_min, d - spec.x_min), U[:, 0]), _lerp((-0.5 * d, -1.0), U[:, 1])])
        M, reason = _masses_below_limit(spec, robot, pose, U[:, 2])
        return np.column_stack([pose, M]), reason
    near = U[:, 0] < spec.near_plane_share
    rows = np.arange(K)
    # near a plane: distance delta from side s, uniform along the side of the triangle delta inside
    side = np.minimum((U[:, 1] * 3).astype(int), 2)
    V = _inner_triangles(robot, np.where(near, _lerp(spec.near_plane_distance, U[:, 2]), spec.xy_margin))
    a, b = V[rows, (side + 1) % 3], V[rows, (side + 2) % 3]
    xy_near = a + U[:, 3, None] * (b - a)
    # elsewhere: uniform in the triangle xy_margin inside (barycentric square-root map)
    r = np.sqrt(U[:, 2])
    lam = np.column_stack([1.0 - r, r * (1.0 - U[:, 3]), r * U[:, 3]])
    xy_bulk = np.einsum("kv,kvc->kc", lam, V)
    xy = np.where(near[:, None], xy_near, xy_bulk)
    return np.column_stack([xy, _lerp(spec.z_range, U[:, 4]), mass(U[:, 5])]), reason


# -- labelling ---------------------------------------------------------------------------------
Labeller = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, dict[str, np.ndarray]]]


def _reason(status: str, message: str) -> str:
    """Drop reason of an unsolved row: its status and message without the path parameter t."""
    return f"{status}: {re.sub(r' at t=[^ ]+', '', message)}"


#: drop reasons of the tension filter: before solving (no equilibrium can satisfy it), after solving
TOO_SHORT = "tension above max_tension: lengths too short (L0_i + L0_j < |A_i A_j| / (1 + max_tension / EA))"
TOO_TAUT = "tension above max_tension: at the equilibrium"


def _too_short(robot: Robot, L0: np.ndarray, max_tension: float) -> np.ndarray:
    """DK rows (K,) whose tensions cannot all stay below ``max_tension``.

    A cable stretches at most by the factor 1 + T_max/EA (the tension is largest at an end),
    and |A_i A_j| <= |A_i B| + |B A_j|: shorter pairs need a larger tension somewhere.
    """
    stretch = 1.0 + max_tension / robot.cable.EA
    short = np.zeros(len(L0), dtype=bool)
    for i in range(robot.n_cables):
        for j in range(i + 1, robot.n_cables):
            gap = np.linalg.norm(robot.anchors[i] - robot.anchors[j])
            short |= (L0[:, i] + L0[:, j]) * stretch < gap
    return short


def _kinematics_labeller(spec: DatasetSpec, robot: Robot) -> Labeller:
    """Exact IK/DK labels, tensions, lowest points and the S_r outcome of the kept rows."""
    N, w, EA = robot.n_cables, robot.cable.w, robot.cable.EA
    options = spec.newton_options()
    strategy = Strategy(problem=spec.problem, robot=spec.robot, cable=spec.cable, d=spec.d, newton=options)

    def label(X: np.ndarray, reason: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        reason = reason.copy()
        if spec.problem == "dk" and spec.max_tension is not None:
            reason[(reason == "") & _too_short(robot, X[:, :N], spec.max_tension)] = TOO_SHORT
        todo = np.flatnonzero(reason == "")
        res = strategy.solve(X[todo], robot=robot, fallback=True, certify=False)
        ok = res.status == "ok"
        reason[todo[~ok]] = [_reason(s, m) for s, m in zip(res.status[~ok], res.message[~ok])]
        solved = todo[ok]
        cols = solution_table(robot, spec.problem, X[solved], res.x[ok])
        L0, Fx, Fz = (np.column_stack([cols[f"{q}_{i + 1}"] for i in range(N)]) for q in ("L0", "Fx", "Fz"))
        t_b, t_a = tensions(L0, Fx, Fz, w)
        _, low = lowest_point(L0, Fx, Fz, w, EA)
        drop = np.full(len(solved), "", dtype=object)
        if spec.lowest_point_margin is not None:
            drop[np.min(low, axis=1) < -spec.lowest_point_margin] = "lowest cable point below z_B - lowest_point_margin"
        if spec.max_tension is not None:
            drop[np.max(np.maximum(t_b, t_a), axis=1) > spec.max_tension] = TOO_TAUT
        keep = drop == ""
        reason[solved[~keep]] = drop[~keep]
        Xk = X[solved[keep]]
        sr = newton(make_system(robot, spec.problem, Xk), rigid_guess(robot, spec.problem, Xk), options)
        cols = {k: v[keep] for k, v in cols.items()}
        for q, values in (("T_B", t_b), ("T_A", t_a), ("low", low)):
            cols.update({f"{q}_{i + 1}": values[keep, i] for i in range(N)})
        cols.update(sr_converged=sr.converged, sr_iterations=sr.iterations)
        return reason, cols

    return label


def _mass_limit_labeller(spec: DatasetSpec, robot: Robot) -> Labeller:
    """M_l(d, x_min) and where it is attained, one workspace search per row."""

    def label(X: np.ndarray, reason: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        reason = reason.copy()
        out = np.full((len(X), 3), np.nan)
        for k in np.flatnonzero(reason == ""):
            try:
                out[k] = workspace_mass_limit(robot.with_d(X[k, 0]), X[k, 1], spec.mass_limit_grid)
            except ValueError as exc:
                reason[k] = f"failed: {exc}"
        reason[(reason == "") & ~np.all(np.isfinite(out), axis=1)] = "failed: no finite mass limit"
        keep = reason == ""
        return reason, dict(zip(MASS_LIMIT_COLUMNS, np.column_stack([X, out])[keep].T))

    return label


def _columns(spec: DatasetSpec, robot: Robot) -> list[str]:
    if spec.problem == "mass_limit":
        return list(MASS_LIMIT_COLUMNS)
    per_cable = [f"{q}_{i + 1}" for q in ("T_B", "T_A", "low") for i in range(robot.n_cables)]
    return solution_names(robot) + per_cable + ["sr_converged", "sr_iterations"]


def _label_all(spec: DatasetSpec, robot: Robot, progress: bool, batch_size: int):
    """The kept rows (DataFrame), drop counts and the number of candidates examined."""
    label = (_mass_limit_labeller if spec.problem == "mass_limit" else _kinematics_labeller)(spec, robot)
    batch = min(batch_size, 16) if spec.problem == "mass_limit" else batch_size
    reasons, parts = [], []
    if spec.kind != "random":
        X, pre = _grid(spec, robot)
        with tqdm(total=len(X), desc=spec.name, unit="row", disable=None if progress else True, mininterval=1.0) as bar:
            for start in range(0, len(X), batch):
                r, cols = label(X[start:start + batch], pre[start:start + batch])
                reasons.append(r)
                parts.append(cols)
                bar.update(len(r))
        reasons = np.concatenate(reasons) if reasons else np.empty(0, dtype=object)
    else:
        rng = np.random.default_rng(spec.seed)
        width = _uniform_width(spec, robot)
        kept = drawn = 0
        with tqdm(total=spec.size, desc=spec.name, unit="row", disable=None if progress else True, mininterval=1.0) as bar:
            while kept < spec.size:
                if drawn >= _MAX_OVERSAMPLING * spec.size:
                    raise RuntimeError(f"{spec.name}: only {kept} of {spec.size} rows kept from {drawn} candidates "
                                       f"({dict(Counter(np.concatenate(reasons)))})")
                rate = max(kept / drawn, 0.05) if drawn else 1.0
                n = int(min(batch, np.ceil((spec.size - kept) / rate * 1.1) + 8))
                r, cols = label(*_draw(spec, robot, rng.random((n, width))))
                reasons.append(r)
                parts.append(cols)
                new = int(np.sum(r == ""))
                bar.update(min(new, spec.size - kept))
                kept, drawn = kept + new, drawn + n
        reasons = np.concatenate(reasons)
        last = np.flatnonzero(reasons == "")[spec.size - 1]
        reasons = reasons[:last + 1]  # the candidates examined until the set was complete
    names = _columns(spec, robot)
    frame = pd.DataFrame({c: np.concatenate([p[c] for p in parts]) if parts else [] for c in names})
    if spec.kind == "random":
        frame = frame.iloc[:spec.size].reset_index(drop=True)
    dropped = Counter(r for r in reasons if r)
    return frame, dict(sorted(dropped.items())), len(reasons)


# -- datasets on disk ---------------------------------------------------------------------------
@dataclass
class Dataset:
    """A generated dataset: its resolved spec, folder, meta (meta.json) and rows (lazy)."""

    spec: DatasetSpec
    path: Path
    meta: dict[str, Any]

    DATA = "data.parquet"
    SPEC = "spec.json"
    META = "meta.json"

    @classmethod
    def open(cls, path: str | Path) -> "Dataset":
        """Read a dataset folder (spec.json, meta.json)."""
        path = Path(path)
        spec = DatasetSpec(**json.loads((path / cls.SPEC).read_text()))
        return cls(spec, path, json.loads((path / cls.META).read_text()))

    @cached_property
    def frame(self) -> pd.DataFrame:
        return pd.read_parquet(self.path / self.DATA)

    def __len__(self) -> int:
        return int(self.meta["rows"])

    @property
    def id(self) -> str:
        """``<name>-<hash12>``, the folder name."""
        return self.path.name

    @property
    def robot(self) -> Robot:
        return self.spec.make_robot()

    def arrays(self, formulation: str = "full") -> tuple[np.ndarray, np.ndarray, list[str], list[str]]:
        """Training arrays ``(X (K, n_in), Y (K, n_out), input_names, output_names)``.

        IK/DK: X = the problem's inputs, Y = the unknowns of :class:`~solvers.systems.Formulation`
        ``formulation`` (e.g. ``'Fx1_Fz1_Fz2'``); mass limit: X = [d, x_min], Y = [M_l].
        """
        if self.spec.problem == "mass_limit":
            if formulation != "full":
                raise ValueError(f"the mass-limit set has no formulation {formulation!r} (only 'full')")
            x_names, y_names = ["d", "x_min"], ["M_l"]
        else:
            robot = self.robot
            x_names = input_names(robot, self.spec.problem)
            y_names = Formulation(self.spec.problem, formulation).variables(robot)
        frame = self.frame
        return (frame[x_names].to_numpy(dtype=float), frame[y_names].to_numpy(dtype=float), x_names, y_names)


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for package in ("cdpr-sweep", "numpy", "scipy", "pandas", "pyarrow"):
        try:
            out[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            out[package] = "unknown"
    return out


def _cached(path: Path) -> Dataset | None:
    """The complete dataset in ``path`` (meta.json present, parquet matching its sha256), or None."""
    try:
        dataset = Dataset.open(path)
        intact = _sha256((path / Dataset.DATA).read_bytes()) == dataset.meta["sha256"]
    except (FileNotFoundError, ValueError, KeyError):
        return None
    return dataset if intact else None


def generate(spec: DatasetSpec, root: str | Path = Path("results/datasets"), progress: bool = True,
             batch_size: int = 4096) -> Dataset:
    """Generate ``spec`` into ``root/<name>-<hash12>/`` or return it from there (cache hit).

    ``batch_size`` rows are labelled per solver call (it does not change the result).
    """
    spec = spec.resolved()
    path = spec.folder(Path(root))
    dataset = _cached(path)
    if dataset is not None:
        log.info("cache hit: %s", path)
        return dataset
    log.info("generating %s", path)
    t0, created = time.perf_counter(), dt.datetime.now(dt.timezone.utc).isoformat()
    robot = spec.make_robot()
    frame, dropped, candidates = _label_all(spec, robot, progress, batch_size)
    buffer = io.BytesIO()
    frame.to_parquet(buffer, index=False)
    data = buffer.getvalue()
    meta = to_jsonable({
        "id": path.name, "name": spec.name, "kind": spec.kind, "key": spec.key(),
        "rows": len(frame), "candidates": candidates, "dropped": dropped,
        "columns": list(frame.columns), "sha256": _sha256(data),
        "robot": {"name": robot.name, "anchors": robot.anchors}, "cable": dataclasses.asdict(robot.cable),
        "created": created, "elapsed_s": time.perf_counter() - t0, "versions": _versions(),
    })
    atomic_write_bytes(path / Dataset.DATA, data)
    atomic_write_json(path / Dataset.SPEC, spec.to_dict())
    atomic_write_json(path / Dataset.META, meta)
    log.info("%s: %d rows of %d candidates in %.1f s; dropped %s", path.name, len(frame), candidates,
             meta["elapsed_s"], dropped)
    return Dataset(spec, path, meta)
