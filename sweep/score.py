"""Scoring trained predictors on a verification set: error metrics and Newton success.

For each model: mean / max absolute error and absolute percentage error per predicted
variable (and on the completed full unknown vector), the share of samples where Newton from
its completed prediction converges, mean / max iterations when it does, and the prediction
time. The per-sample outcome (converged, iterations) of every candidate guess is kept as a
matrix for the synthesizer (:mod:`sweep.synth`).

Mass-limit models (problem ``mass_limit``, X = [d, x_min], Y = [M_l]) are scored by
:func:`score_mass_limit`: the same error metrics on M_l, then Newton on S_M
(:class:`~solvers.systems.MassLimitSystem`) at the pose where M_l is attained, started from
the NN's M (the other unknowns: S_r at that pose and mass).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from solvers.linalg import solve_small
from solvers.newton import NewtonOptions, newton
from solvers.problem import make_system, unknown_names
from solvers.robot import G, Robot
from solvers.systems import Formulation, IKSystem, MassLimitSystem

__all__ = ["Outcomes", "error_metrics", "newton_outcomes", "score_prediction", "MassLimitRows",
           "mass_limit_rigid_guess", "score_mass_limit"]

#: relative floor of the percentage errors: |truth| below FLOOR * mean |truth| counts as FLOOR * mean
APE_FLOOR = 1e-3


@dataclass
class Outcomes:
    """Per-sample outcome of one guess on the verification set: ``converged`` (S,) bool,
    ``iterations`` (S,) int (Newton steps taken, also when it failed), ``time_us`` (S,) float
    (the batch's wall time shared equally)."""

    converged: np.ndarray
    iterations: np.ndarray
    time_us: np.ndarray

    def summary(self) -> dict[str, float]:
        ok = self.converged
        return {
            "newton_success": float(ok.mean()),
            "mean_iter": float(self.iterations[ok].mean()) if ok.any() else float("nan"),
            "max_iter": int(self.iterations[ok].max()) if ok.any() else -1,
        }


def error_metrics(pred: np.ndarray, truth: np.ndarray, names: list[str], prefix: str = "") -> dict[str, float]:
    """``mae_<v>``, ``max_<v>``, ``mape_<v>``, ``maxape_<v>`` (percent) per column ``v``.

    Columns with NaN predictions (e.g. a singular completion) count those rows as inf error.
    """
    err = np.abs(pred - truth)
    err = np.where(np.isfinite(err), err, np.inf)
    denom = np.maximum(np.abs(truth), APE_FLOOR * np.mean(np.abs(truth), axis=0))
    ape = 100.0 * err / denom
    out: dict[str, float] = {}
    for j, name in enumerate(names):
        out[f"{prefix}mae_{name}"] = float(err[:, j].mean())
        out[f"{prefix}max_{name}"] = float(err[:, j].max())
        out[f"{prefix}mape_{name}"] = float(ape[:, j].mean())
        out[f"{prefix}maxape_{name}"] = float(ape[:, j].max())
    return out


def newton_outcomes(robot: Robot, problem: str, X: np.ndarray, guess: np.ndarray,
                    options: NewtonOptions) -> Outcomes:
    """Newton from full guesses (S, n) on the problems X (S, n_in)."""
    t0 = time.perf_counter()
    res = newton(make_system(robot, problem, X), guess, options)
    dt = (time.perf_counter() - t0) * 1e6 / max(len(X), 1)
    return Outcomes(converged=res.converged, iterations=res.iterations, time_us=np.full(len(X), dt))


def score_prediction(robot: Robot, problem: str, formulation: str, X: np.ndarray, U: np.ndarray,
                     pred: np.ndarray, predict_s: float, options: NewtonOptions) -> tuple[dict, np.ndarray, Outcomes]:
    """Metrics of one model's predictions ``pred`` (S, n_vars) against exact solutions ``U`` (S, n).

    Returns ``(row, guess, outcomes)``: the metrics row, the completed full guesses (S, n) and
    the Newton outcomes from them.
    """
    form = Formulation(problem, formulation)
    names = form.variables(robot)
    row = error_metrics(pred, form.reduce(robot, U), names)
    pose = X[:, :-1] if problem == "ik" else None
    guess = form.complete(robot, pred, pose, X[:, -1])
    full = error_metrics(guess, U, unknown_names(robot, problem), prefix="full_")
    row.update({k: v for k, v in full.items() if k.startswith("full_mae") or k.startswith("full_max_")})
    outcomes = newton_outcomes(robot, problem, X, guess, options)
    row.update(outcomes.summary())
    row["predict_us"] = predict_s * 1e6 / max(len(X), 1)
    return row, guess, outcomes


class MassLimitRows(MassLimitSystem):
    """S_M of the 2-1 robot at one pose per row, each row with its own winch distance ``d``
    (K,): A1 = (0, 0), A2 = (d, 0). ``robot`` gives the cable (its own d is not used).

    Rows are independent, so one batched Newton solves a whole verification set.
    """

    def __init__(self, robot: Robot, d, pose, sagging):
        super().__init__(robot, pose, sagging)
        self.d = np.asarray(d, dtype=float).reshape(-1)
        x, z = self.pose[:, 0], self.pose[:, 1]
        h = np.stack([x, self.d - x], axis=1)
        n = np.stack([np.ones_like(x), -np.ones_like(x)], axis=1)[..., None]  # A_i -> B, horizontal
        self._geometry = (h, n, np.stack([z, z], axis=1))

    def take(self, idx) -> "MassLimitRows":
        return MassLimitRows(self.robot, self.d[idx], self.pose[idx], self.sagging[idx])

    def _ik(self, M) -> IKSystem:
        return IKSystem(self.robot, self.pose, np.asarray(M, dtype=float), _geometry=self._geometry)


def mass_limit_rigid_guess(d: np.ndarray, pose: np.ndarray, M: np.ndarray) -> np.ndarray:
    """S_M guesses (K, 7): S_r of the 2-1 IK at ``pose`` (K, 2) for the mass ``M`` (K,), then M."""
    x, z = pose[:, 0], pose[:, 1]
    h = np.stack([x, d - x], axis=1)
    v = np.stack([z, z], axis=1)
    rho = np.hypot(h, v)
    legs = np.stack([np.stack([x, x - d], axis=1) / rho, v / rho], axis=1)  # (K, 2 axes, 2 legs): (B - A_i)/rho_i
    with np.errstate(all="ignore"):
        t = solve_small(legs, np.stack([np.zeros_like(x), -M * G], axis=1))
    return np.column_stack([rho, t * h / rho, t * v / rho, M])


def score_mass_limit(robot: Robot, frame, pred: np.ndarray, predict_s: float,
                     options: NewtonOptions) -> tuple[dict, Outcomes]:
    """Metrics of a mass-limit model's predictions ``pred`` (S, 1) on the verification rows
    ``frame`` (columns ``d, x_min, M_l, x, z``): error metrics on M_l (``mape_M_l`` etc., in %),
    Newton on S_M at (x, z) from the NN's M (``newton_success``, ``mean_iter``, ``max_iter``),
    ``newton_exact`` (share converged to M_l within 1e-6 relative) and ``predict_us``."""
    truth = frame[["M_l"]].to_numpy(dtype=float)
    row = error_metrics(pred, truth, ["M_l"])
    d = frame["d"].to_numpy(dtype=float)
    pose = frame[["x", "z"]].to_numpy(dtype=float)
    M = pred[:, 0]
    system = MassLimitRows(robot, d, pose, np.where(pose[:, 0] <= 0.5 * d, 1, 0))
    t0 = time.perf_counter()
    res = newton(system, mass_limit_rigid_guess(d, pose, M), options)
    dt = (time.perf_counter() - t0) * 1e6 / max(len(d), 1)
    outcomes = Outcomes(converged=res.converged, iterations=res.iterations, time_us=np.full(len(d), dt))
    row.update(outcomes.summary())
    exact = res.converged & (np.abs(res.x[:, 6] - truth[:, 0]) <= 1e-6 * truth[:, 0])
    row["newton_exact"] = float(exact.mean())
    row["newton_us"] = dt
    row["predict_us"] = predict_s * 1e6 / max(len(d), 1)
    return row, outcomes
