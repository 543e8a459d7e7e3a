"""Solving strategies: ordered initial guesses for Newton, then the robust solver as fallback.

A :class:`Strategy` tries its guesses in order, each only on the rows still unsolved, and
finally (``fallback=True``) the continuation solver of :mod:`solvers.continuation`. Guesses:

- ``rigid``: S_r;
- ``nn``: a predictor artifact (numpy, no pickle; its sha256 is checked on load) whose
  outputs are one :class:`~solvers.systems.Formulation`'s unknowns, completed to a full guess;
- ``mix``: the guess ``base`` with the named unknowns (``columns``) taken from ``donor``
  (the paper's N_j^i: model j with model i's Fz_2).

YAML layout (written by the synthesizer, read here)::

    problem: dk            robot: cdpr31      cable: dyneema4     d: null
    newton: {max_iter: 30, tol: 1.0e-11, eps: 1.0e-08}
    sources:               # named base guesses
      S_r: {kind: rigid}
      m1: {kind: nn, artifact: models/m1.npz, sha256: ..., formulation: Fx1_Fz1_Fz2}
    order:                 # the guesses, tried in this order
      - S_r
      - m1
      - {base: m1, donor: S_r, columns: [Fz_2]}
    heldout: {...}         # the figures the strategy was accepted with
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .certify import krawczyk
from .continuation import ContinuationOptions, solve_dk_robust, solve_ik_robust
from .linalg import filled
from .newton import NewtonOptions, NewtonStatus, newton
from .problem import input_names, make_system, rigid_guess, unknown_names, validate
from .robot import Robot, load_robot
from .systems import Formulation

__all__ = ["GuessSpec", "Strategy", "SolveResult", "DEFAULT_GUESS"]

DEFAULT_GUESS = "S_r"


@dataclass(frozen=True)
class GuessSpec:
    """One entry of a strategy's order: a source name, or a mix of two sources."""

    base: str
    donor: str | None = None
    columns: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        if self.donor is None:
            return self.base
        return f"{self.base}[{','.join(self.columns)}<-{self.donor}]"

    @classmethod
    def parse(cls, entry: str | dict) -> "GuessSpec":
        if isinstance(entry, str):
            return cls(entry)
        return cls(entry["base"], entry["donor"], tuple(entry["columns"]))

    def dump(self) -> str | dict:
        if self.donor is None:
            return self.base
        return {"base": self.base, "donor": self.donor, "columns": list(self.columns)}


@dataclass
class SolveResult:
    """Outcome of a batch, one entry per input row (in input order).

    x: full unknown vectors (K, n) in :func:`~solvers.problem.unknown_names` order (NaN where
    not solved); status: ``ok | failed | invalid``; message; guess: name of the guess that
    converged (``robust`` for the fallback); newton_calls, iterations (totals over calls);
    certified: Krawczyk proof of a unique root within ``eps``; residual: scaled residual;
    time_us: wall time per row (each stage's time shared among the rows it processed).
    """

    problem: str
    robot: Robot
    X: np.ndarray
    x: np.ndarray
    status: np.ndarray
    message: np.ndarray
    guess: np.ndarray
    newton_calls: np.ndarray
    iterations: np.ndarray
    certified: np.ndarray
    residual: np.ndarray
    time_us: np.ndarray
    options: dict = field(default_factory=dict)

    @property
    def success(self) -> np.ndarray:
        return self.status == "ok"

    def to_frame(self):
        """pandas DataFrame with the DESIGN.md solution columns."""
        import pandas as pd

        from .problem import solution_table

        table = solution_table(self.robot, self.problem, self.X, self.x)
        table.update(status=self.status, message=self.message, newton_calls=self.newton_calls,
                     iterations=self.iterations, guess=self.guess, certified=self.certified,
                     time_us=self.time_us, residual=self.residual)
        return pd.DataFrame(table)


@dataclass
class Strategy:
    """Ordered guesses + Newton settings for one problem kind of one robot."""

    problem: str
    robot: str = "cdpr31"
    cable: str = "dyneema4"
    d: float | None = None
    sources: dict[str, dict[str, Any]] = field(default_factory=lambda: {DEFAULT_GUESS: {"kind": "rigid"}})
    order: list[GuessSpec] = field(default_factory=lambda: [GuessSpec(DEFAULT_GUESS)])
    newton: NewtonOptions = field(default_factory=NewtonOptions)
    heldout: dict[str, Any] = field(default_factory=dict)
    root: Path = Path(".")
    _predictors: dict = field(default_factory=dict, repr=False)

    # -- YAML ------------------------------------------------------------------------
    @classmethod
    def load(cls, path: str | Path) -> "Strategy":
        """Read a strategy YAML; artifact paths are relative to the file's folder."""
        path = Path(path)
        data = yaml.safe_load(path.read_text())
        strategy = cls(
            problem=data["problem"], robot=data["robot"], cable=data.get("cable", "dyneema4"),
            d=data.get("d"), sources=dict(data["sources"]),
            order=[GuessSpec.parse(e) for e in data["order"]],
            newton=NewtonOptions(**data.get("newton", {})), heldout=dict(data.get("heldout") or {}),
            root=path.resolve().parent,
        )
        strategy.check()
        return strategy

    def newton_options(self) -> dict:
        """The Newton settings as recorded with every result and in the YAML."""
        n = self.newton
        return {"max_iter": n.max_iter, "tol": n.tol, "eps": n.eps, "admissible": n.admissible,
                "interior": n.interior}

    def dump(self) -> dict:
        return {
            "problem": self.problem, "robot": self.robot, "cable": self.cable, "d": self.d,
            "newton": self.newton_options(),
            "sources": self.sources, "order": [g.dump() for g in self.order], "heldout": self.heldout,
        }

    def save(self, path: str | Path) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(yaml.safe_dump(self.dump(), sort_keys=False))
        tmp.replace(path)

    def check(self) -> None:
        """Every guess names known sources; every predictor artifact loads and matches its hash."""
        for g in self.order:
            for src in (g.base, g.donor):
                if src is not None and src not in self.sources:
                    raise ValueError(f"strategy guess {g.name!r} names unknown source {src!r}")
        for name, spec in self.sources.items():
            if spec["kind"] == "nn":
                self._predictor(name)
            elif spec["kind"] != "rigid":
                raise ValueError(f"source {name!r}: unknown kind {spec['kind']!r}")

    def make_robot(self) -> Robot:
        return load_robot(self.robot, self.cable, d=self.d)

    # -- guesses ---------------------------------------------------------------------
    def _predictor(self, name: str):
        if name not in self._predictors:
            from .predictors import load_predictor

            spec = self.sources[name]
            self._predictors[name] = load_predictor(self.root / spec["artifact"], spec.get("sha256"))
        return self._predictors[name]

    def source_guess(self, name: str, robot: Robot, X: np.ndarray) -> np.ndarray:
        """Full guess (K, n) of source ``name`` for inputs X (K, n_in)."""
        spec = self.sources[name]
        if spec["kind"] == "rigid":
            return rigid_guess(robot, self.problem, X)
        pred = self._predictor(name).predict(X)
        form = Formulation(self.problem, spec.get("formulation", "full"))
        pose = X[:, :-1] if self.problem == "ik" else None
        return form.complete(robot, pred, pose, X[:, -1])

    def guess(self, spec: GuessSpec, robot: Robot, X: np.ndarray, cache: dict | None = None) -> np.ndarray:
        """Full guess (K, n) of one order entry; ``cache`` reuses source guesses."""
        cache = {} if cache is None else cache

        def src(name):
            if name not in cache:
                cache[name] = self.source_guess(name, robot, X)
            return cache[name]

        base = src(spec.base)
        if spec.donor is None:
            return base
        names = unknown_names(robot, self.problem)
        cols = [names.index(c) for c in spec.columns]
        out = base.copy()
        out[:, cols] = src(spec.donor)[:, cols]
        return out

    # -- running ---------------------------------------------------------------------
    def solve(self, X: np.ndarray, robot: Robot | None = None, fallback: bool = True,
              certify: bool = True, continuation: ContinuationOptions = ContinuationOptions()) -> SolveResult:
        """Solve every row of ``X`` (K, n_in) (columns: :func:`~solvers.problem.input_names`)."""
        robot = self.make_robot() if robot is None else robot
        X = np.asarray(X, dtype=float)
        K = len(X)
        t0 = time.perf_counter()
        valid, message = validate(robot, self.problem, X)  # message: "" on valid rows
        N = robot.n_cables
        n = 2 * N + (N if self.problem == "ik" else robot.pose_dim)  # len(unknown_names(...))
        x = filled((K, n), np.nan)
        status = filled(K, "failed", object)
        guess = filled(K, "", object)
        calls = np.zeros(K, dtype=np.int32)
        iters = np.zeros(K, dtype=np.int32)
        residual = filled(K, np.nan)
        time_us = np.zeros(K)
        solved = np.zeros(K, dtype=bool)
        newton_status = np.zeros(K, dtype=np.int8)

        def charge(rows, t0):
            if len(rows):
                time_us[rows] += (time.perf_counter() - t0) * 1e6 / len(rows)

        def rows(sys, idx, n):  # the sub-batch idx of sys (of n problems); sys itself if all
            return sys if len(idx) == n else sys.take(idx)

        if np.count_nonzero(valid) == K:
            todo = np.arange(K)
        else:
            status[~valid] = "invalid"
            todo = np.flatnonzero(valid)
        time_us += (time.perf_counter() - t0) * 1e6 / max(K, 1)
        system = make_system(robot, self.problem, X)
        for spec in self.order:
            if not len(todo):
                break
            t0 = time.perf_counter()
            every = len(todo) == K  # todo is arange(K)
            g = self.guess(spec, robot, X if every else X[todo])
            res = newton(rows(system, todo, K), g, self.newton)
            ok = res.converged
            if every and np.count_nonzero(ok) == K:  # the common case, without fancy indexing
                calls += 1
                iters += res.iterations
                x[:], guess[:], residual[:], status[:], solved[:] = res.x, spec.name, res.residual, "ok", True
                time_us += (time.perf_counter() - t0) * 1e6 / K
                todo = todo[:0]
                break
            calls[todo] += 1
            iters[todo] += res.iterations
            done = todo[ok]
            x[done], guess[done], residual[done] = res.x[ok], spec.name, res.residual[ok]
            status[done] = "ok"
            solved[done] = True
            newton_status[todo] = res.status
            charge(todo, t0)
            todo = todo[~ok]
        if len(todo) and not fallback:  # the last Newton outcome says why
            message[todo] = [NewtonStatus(s).message for s in newton_status[todo]]
        if fallback and len(todo):
            t0 = time.perf_counter()
            sub = rows(system, todo, K)
            robust = solve_ik_robust if self.problem == "ik" else solve_dk_robust
            tr = robust(sub, continuation, self.newton)
            calls[todo] += tr.steps
            iters[todo] += tr.iterations
            ok = tr.ok
            x[todo[ok]], guess[todo[ok]] = tr.x[ok], "robust"
            residual[todo[ok]] = rows(sub, np.flatnonzero(ok), len(todo)).scaled_residual(tr.x[ok]) if ok.any() else []
            status[todo[ok]] = "ok"
            solved[todo[ok]] = True
            nb = tr.boundary
            status[todo[nb]] = "invalid"
            message[todo[nb]] = [f"no admissible equilibrium: the length homotopy left the workspace at t={t:.3g}"
                                 for t in tr.t[nb]]
            gave_up = ~ok & ~nb
            message[todo[gave_up]] = [f"robust solver gave up at t={t:.3g}" for t in tr.t[gave_up]]
            charge(todo, t0)
        certified = np.zeros(K, dtype=bool)
        solved = np.flatnonzero(solved) if certify else ()
        if len(solved):
            t0 = time.perf_counter()
            certified[solved] = krawczyk(rows(system, solved, K), x[solved], self.newton.eps)
            charge(solved, t0)
        return SolveResult(self.problem, robot, X, x, status, message, guess, calls, iters, certified,
                           residual, time_us, options=self.newton_options())

    def inputs(self, robot: Robot | None = None) -> list[str]:
        return input_names(self.make_robot() if robot is None else robot, self.problem)
