"""Scoring trained predictors on a verification set: error metrics and Newton success.

For each model: mean / max absolute error and absolute percentage error per predicted
variable (and on the completed full unknown vector), the share of samples where Newton from
its completed prediction converges, mean / max iterations when it does, and the prediction
time. The per-sample outcome (converged, iterations) of every candidate guess is kept as a
matrix for the synthesizer (:mod:`sweep.synth`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from solvers.newton import NewtonOptions, newton
from solvers.problem import make_system, unknown_names
from solvers.robot import Robot
from solvers.systems import Formulation

__all__ = ["Outcomes", "error_metrics", "newton_outcomes", "score_prediction"]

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
