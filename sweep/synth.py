"""Automatic strategy synthesis: which initial guesses to try, and in which order.

A strategy tries candidate guesses one after the other on a problem until Newton converges.
With ``success[c, s]`` (candidate c solves sample s) and ``cost[c, s]`` (what trying c on s
costs: Newton iterations, calls or time), an order pi costs sample s the sum of the costs of
the candidates tried up to the first success, and fails s if none succeeds. The synthesizer
first minimizes failures (it keeps adding candidates while any solves a remaining sample),
then the expected cost: that is min-sum set cover, for which the greedy rule "most newly
solved samples per unit of cost" (Feige, Lovasz, Tetali 2004; Streeter and Golovin 2008 for
costs) is a 4-approximation, the best possible in polynomial time. A local-improvement pass
(adjacent swaps and removals that lower the total cost without adding failures) follows.

Outcomes are evaluated lazily through an :class:`OutcomeSource`: a greedy step only needs the
candidates' outcomes on the samples still unsolved, so component-wise mixtures of thousands of
models are only ever run on the few samples the best single guesses leave.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

__all__ = ["OutcomeSource", "MatrixOutcomes", "LazyOutcomes", "GreedySynthesizer", "order_cost"]


class OutcomeSource(ABC):
    """Outcomes of candidate guesses on a fixed set of S samples, computed on demand.

    Call order: :meth:`names` once; then :meth:`outcomes` any number of times. Implementations
    cache: asking again for samples already evaluated costs nothing.
    """

    @abstractmethod
    def names(self) -> list[str]:
        """Candidate names (C,)."""

    @property
    @abstractmethod
    def n_samples(self) -> int:
        """S."""

    @abstractmethod
    def outcomes(self, candidate: int, samples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(success, cost)`` of ``candidate`` on ``samples`` (indices): bool (n,), float (n,)."""


class MatrixOutcomes(OutcomeSource):
    """Outcomes given as full matrices ``success`` (C, S) and ``cost`` (C, S)."""

    def __init__(self, names: list[str], success: np.ndarray, cost: np.ndarray):
        self._names = list(names)
        self.success = np.asarray(success, dtype=bool)
        self.cost = np.asarray(cost, dtype=float)
        if self.success.shape != self.cost.shape or self.success.shape[0] != len(self._names):
            raise ValueError("success and cost must both be (C, S) with C = len(names)")

    def names(self) -> list[str]:
        return self._names

    @property
    def n_samples(self) -> int:
        return self.success.shape[1]

    def outcomes(self, candidate, samples):
        return self.success[candidate, samples], self.cost[candidate, samples]


class LazyOutcomes(OutcomeSource):
    """Outcomes computed by ``evaluate(candidate, samples) -> (success, cost)`` and cached."""

    def __init__(self, names: list[str], n_samples: int,
                 evaluate: Callable[[int, np.ndarray], tuple[np.ndarray, np.ndarray]]):
        self._names = list(names)
        self._S = n_samples
        self._evaluate = evaluate
        C = len(names)
        self.known = np.zeros((C, n_samples), dtype=bool)
        self.success = np.zeros((C, n_samples), dtype=bool)
        self.cost = np.zeros((C, n_samples))
        self.evaluations = 0  # samples evaluated, summed over candidates

    def names(self) -> list[str]:
        return self._names

    @property
    def n_samples(self) -> int:
        return self._S

    def preset(self, candidate: int, success: np.ndarray, cost: np.ndarray) -> None:
        """Outcomes already known on every sample (e.g. from the sweep's scoring)."""
        self.success[candidate], self.cost[candidate], self.known[candidate] = success, cost, True

    def outcomes(self, candidate, samples):
        samples = np.asarray(samples)
        todo = samples[~self.known[candidate, samples]]
        if len(todo):
            ok, cost = self._evaluate(candidate, todo)
            self.success[candidate, todo], self.cost[candidate, todo] = ok, cost
            self.known[candidate, todo] = True
            self.evaluations += len(todo)
        return self.success[candidate, samples], self.cost[candidate, samples]


def order_cost(source: OutcomeSource, order: list[int]) -> tuple[int, float, np.ndarray]:
    """``(failures, total cost, solved_by)`` of trying ``order`` on every sample.

    ``solved_by[s]`` is the position in ``order`` that solved s, or -1.
    """
    remaining = np.arange(source.n_samples)
    solved_by = np.full(source.n_samples, -1)
    total = 0.0
    for pos, c in enumerate(order):
        if not len(remaining):
            break
        ok, cost = source.outcomes(c, remaining)
        total += float(cost.sum())
        solved_by[remaining[ok]] = pos
        remaining = remaining[~ok]
    return len(remaining), total, solved_by


@dataclass
class GreedySynthesizer:
    """Greedy min-sum set cover with costs, then local improvement.

    Parameters are the configuration (scikit-learn style); :meth:`fit` learns ``order_``
    (candidate indices), ``names_``, ``failures_``, ``total_cost_``, ``coverage_`` (samples
    solved after each position) and ``steps_`` (one record per greedy step).

    max_length: at most this many guesses in the order.
    improve: run the local-improvement pass.
    probe: when more than ``probe`` samples remain, every candidate is first scored on a
        random ``probe`` of them and only the ``shortlist`` best (plus ties with no probe
        success excluded) are scored on all remaining samples; None scores all exactly.
    shortlist: candidates scored exactly per step in probe mode.
    seed: seeds the probe draws.
    on_step: called with each step's record (e.g. to log it to MCAP).
    """

    max_length: int = 16
    improve: bool = True
    probe: int | None = 256
    shortlist: int = 8
    seed: int = 0
    on_step: Callable[[dict], None] | None = None
    order_: list[int] = field(default_factory=list, init=False)

    def _ratios(self, source: OutcomeSource, candidates: list[int], samples: np.ndarray) -> dict[int, tuple[float, int, float]]:
        """``{c: (newly solved per unit cost, newly solved, cost)}`` on ``samples``."""
        out = {}
        for c in candidates:
            ok, cost = source.outcomes(c, samples)
            new, total = int(ok.sum()), float(cost.sum())
            if new:
                out[c] = (new / max(total, 1e-12), new, total)
        return out

    def _choose(self, source: OutcomeSource, open_: list[int], remaining: np.ndarray,
                rng: np.random.Generator) -> tuple[int | None, int, float]:
        """The greedy choice on ``remaining``: (candidate, newly solved, cost)."""
        if self.probe is not None and len(remaining) > self.probe:
            probe = rng.choice(remaining, self.probe, replace=False)
            rough = self._ratios(source, open_, probe)
            open_ = sorted(rough, key=lambda c: -rough[c][0])[:self.shortlist]
        exact = self._ratios(source, open_, remaining)
        if not exact:
            return None, 0, 0.0
        best = max(exact, key=lambda c: (exact[c][0], -c))
        return best, exact[best][1], exact[best][2]

    def fit(self, source: OutcomeSource) -> "GreedySynthesizer":
        names = source.names()
        rng = np.random.default_rng(self.seed)
        remaining = np.arange(source.n_samples)
        order: list[int] = []
        steps = []
        total = 0.0
        while len(remaining) and len(order) < self.max_length:
            open_ = [c for c in range(len(names)) if c not in order]
            best, best_new, best_cost = self._choose(source, open_, remaining, rng)
            if best is None:
                break
            ok, _ = source.outcomes(best, remaining)
            remaining = remaining[~ok]
            order.append(best)
            total += best_cost
            record = {"step": len(order), "candidate": names[best], "newly_solved": best_new,
                      "cumulative_failures": int(len(remaining)), "expected_cost": total / source.n_samples}
            steps.append(record)
            if self.on_step:
                self.on_step(record)
        if self.improve:
            order = self._improve(source, order)
        self.order_ = order
        self.names_ = [names[c] for c in order]
        self.failures_, self.total_cost_, solved_by = order_cost(source, order)
        self.coverage_ = [int(np.sum((solved_by >= 0) & (solved_by <= k))) for k in range(len(order))]
        self.steps_ = steps
        self.n_samples_ = source.n_samples
        return self

    @staticmethod
    def _improve(source: OutcomeSource, order: list[int]) -> list[int]:
        """Adjacent swaps and removals, while they lower the cost without adding failures."""
        fails, cost, _ = order_cost(source, order)
        improved = True
        while improved:
            improved = False
            candidates = [order[:k] + order[k + 1:] for k in range(len(order))]
            candidates += [order[:k] + [order[k + 1], order[k]] + order[k + 2:] for k in range(len(order) - 1)]
            for trial in candidates:
                f, c, _ = order_cost(source, trial)
                if f <= fails and c < cost - 1e-9:
                    order, fails, cost, improved = trial, f, c, True
                    break
        return order

    @property
    def expected_cost_(self) -> float:
        return self.total_cost_ / self.n_samples_
