"""Candidate guesses for the synthesizer and their Newton outcomes on a sample set.

Candidates: S_r; every trained NN's prediction completed to the full unknown vector; and
component-wise mixtures ``base[block <- donor]`` (a block of unknowns taken from another NN
or from S_r: the paper's N_j^i with block ``Fz_2``, its 2-1 IK L0 combinations, its 81
cross-formulation pairs). Mixtures are bounded: only the ``top_k`` models (by Newton
success) and S_r take part, and blocks are a configured list. Guesses are built with the
runtime's own :class:`~solvers.strategy.Strategy`, so what is scored is what will run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from solvers.newton import NewtonOptions, newton
from solvers.problem import make_system, unknown_names
from solvers.robot import Robot
from solvers.strategy import DEFAULT_GUESS, GuessSpec, Strategy

from .synth import LazyOutcomes

__all__ = ["BLOCKS", "block_columns", "CandidateSet", "build_candidates", "COSTS"]

#: named blocks of unknowns; ``Fz_k``, ``L0_k`` style single names work as well
BLOCKS = {
    "pose": lambda robot: robot.pose_names,
    "L0": lambda robot: [f"L0_{i + 1}" for i in range(robot.n_cables)],
    "Fx": lambda robot: [f"Fx_{i + 1}" for i in range(robot.n_cables)],
    "Fz": lambda robot: [f"Fz_{i + 1}" for i in range(robot.n_cables)],
    "forces": lambda robot: [f"{q}_{i + 1}" for q in ("Fx", "Fz") for i in range(robot.n_cables)],
}

COSTS = ("iterations", "calls", "time")


def block_columns(robot: Robot, problem: str, block: str) -> list[str]:
    """Unknown columns of a block name (``pose``, ``L0``, ``Fx``, ``Fz``, ``forces`` or one
    unknown such as ``Fz_2``); empty when the block does not exist for the problem."""
    names = unknown_names(robot, problem)
    cols = BLOCKS[block](robot) if block in BLOCKS else [block]
    return [c for c in cols if c in names]


@dataclass
class CandidateSet:
    """Candidate guesses (``specs``) over the sources of ``strategy`` and their lazy outcomes."""

    strategy: Strategy
    specs: list[GuessSpec]
    outcomes: LazyOutcomes


def build_candidates(strategy: Strategy, robot: Robot, models: pd.DataFrame, X: np.ndarray,
                     blocks: list[str], top_k: int, cost: str = "iterations",
                     preset: dict[str, tuple[np.ndarray, np.ndarray]] | None = None) -> CandidateSet:
    """Candidates over S_r and the NN sources of ``strategy`` on samples ``X`` (S, n_in).

    ``models`` has one row per NN source (``model_id``, ``newton_success``); ``preset`` maps a
    source name to its already known (converged, iterations) on X (from the sweep's scoring).
    """
    if cost not in COSTS:
        raise ValueError(f"cost must be one of {COSTS}, got {cost!r}")
    problem = strategy.problem
    ranked = list(models.sort_values("newton_success", ascending=False)["model_id"])
    mixers = [DEFAULT_GUESS] + ranked[:top_k]
    specs = [GuessSpec(DEFAULT_GUESS)] + [GuessSpec(m) for m in ranked]
    for block in blocks:
        cols = tuple(block_columns(robot, problem, block))
        if not cols:
            continue
        for base in mixers:
            for donor in mixers:
                if base != donor:
                    specs.append(GuessSpec(base, donor, cols))
    system = make_system(robot, problem, X)
    source_guess: dict[str, np.ndarray] = {}
    names = unknown_names(robot, problem)
    opts: NewtonOptions = strategy.newton

    def guess(spec: GuessSpec, idx: np.ndarray) -> np.ndarray:
        for src in (spec.base, spec.donor):
            if src is not None and src not in source_guess:
                source_guess[src] = strategy.source_guess(src, robot, X)
        g = source_guess[spec.base][idx].copy()
        if spec.donor is not None:
            cols = [names.index(c) for c in spec.columns]
            g[:, cols] = source_guess[spec.donor][idx][:, cols]
        return g

    def evaluate(c: int, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t0 = time.perf_counter()
        res = newton(system.take(idx), guess(specs[c], idx), opts)
        dt = (time.perf_counter() - t0) * 1e6 / len(idx)
        return res.converged, _cost(cost, res.iterations, dt)

    lazy = LazyOutcomes([s.name for s in specs], len(X), evaluate)
    known = {} if preset is None or cost == "time" else preset  # scoring recorded no per-attempt time
    for name, (conv, iters) in known.items():
        lazy.preset([s.name for s in specs].index(name), conv, _cost(cost, iters, np.nan))
    return CandidateSet(strategy=strategy, specs=specs, outcomes=lazy)


def _cost(kind: str, iterations: np.ndarray, time_us) -> np.ndarray:
    """Cost of one attempt per sample: Newton iterations + 1 (the guess and the first
    residual), 1 per call, or microseconds."""
    if kind == "iterations":
        return iterations.astype(float) + 1.0
    if kind == "calls":
        return np.ones(len(iterations))
    return np.broadcast_to(np.asarray(time_us, dtype=float), iterations.shape).copy()
