"""The strategy synthesizer on synthetic outcome matrices with known optima."""

from itertools import permutations

import numpy as np
import pytest

from sweep.synth import GreedySynthesizer, LazyOutcomes, MatrixOutcomes, order_cost


def brute_force(source):
    """Lexicographic optimum (failures, cost) over every ordered subset of the candidates."""
    C = len(source.names())
    best = None
    for k in range(1, C + 1):
        for order in permutations(range(C), k):
            f, c, _ = order_cost(source, list(order))
            if best is None or (f, c) < best[:2]:
                best = (f, c, list(order))
    return best


def test_finds_the_obvious_optimum():
    S = 100
    success = np.zeros((3, S), dtype=bool)
    success[0, :80] = True          # cheap, solves most
    success[1, 80:] = True          # cheap, solves the rest
    success[2, :] = True            # solves everything but is expensive
    cost = np.array([[1.0] * S, [1.0] * S, [10.0] * S])
    synth = GreedySynthesizer().fit(MatrixOutcomes(["a", "b", "c"], success, cost))
    assert synth.names_ == ["a", "b"]
    assert synth.failures_ == 0
    assert synth.total_cost_ == pytest.approx(100 + 20)
    assert synth.coverage_ == [80, 100]


def test_failures_come_first():
    """A candidate that alone solves the last sample is kept, however expensive."""
    success = np.array([[True, True, False], [False, False, True]])
    cost = np.array([[1.0, 1.0, 1.0], [1e6, 1e6, 1e6]])
    synth = GreedySynthesizer().fit(MatrixOutcomes(["cheap", "rescue"], success, cost))
    assert synth.failures_ == 0 and synth.names_ == ["cheap", "rescue"]


def test_unsolvable_samples_are_counted_not_looped_on():
    success = np.array([[True, False, False]])
    synth = GreedySynthesizer().fit(MatrixOutcomes(["a"], success, np.ones((1, 3))))
    assert synth.failures_ == 2 and synth.names_ == ["a"]


@pytest.mark.parametrize("seed", range(25))
def test_matches_or_stays_within_4x_of_brute_force(seed):
    rng = np.random.default_rng(seed)
    C, S = 5, 40
    success = rng.random((C, S)) < rng.uniform(0.1, 0.7, (C, 1))
    success[rng.integers(0, C), :] |= rng.random(S) < 0.5
    cost = rng.integers(1, 20, (C, S)).astype(float)
    source = MatrixOutcomes([f"c{i}" for i in range(C)], success, cost)
    synth = GreedySynthesizer().fit(source)
    f_opt, c_opt, _ = brute_force(source)
    assert synth.failures_ == f_opt  # every sample any candidate solves is solved
    assert synth.total_cost_ <= 4 * c_opt + 1e-9
    plain = GreedySynthesizer(improve=False).fit(source)
    assert synth.total_cost_ <= plain.total_cost_ + 1e-9  # local improvement never hurts


def test_adversarial_instance_for_greedy():
    """Greedy takes the big set first; the optimum starts with a small cheap one. The
    4-approximation bound still holds, and local improvement recovers the optimum here."""
    S = 12
    success = np.zeros((3, S), dtype=bool)
    success[0, :6] = True     # half the samples, cheap per sample
    success[1, :] = True      # everything, a bit more expensive
    success[2, 6:] = True
    cost = np.array([[1.0] * S, [1.5] * S, [1.0] * S])
    source = MatrixOutcomes(["half", "all", "other_half"], success, cost)
    greedy = GreedySynthesizer(improve=False).fit(source)
    best = brute_force(source)
    assert greedy.total_cost_ <= 4 * best[1]
    improved = GreedySynthesizer().fit(source)
    assert improved.total_cost_ == pytest.approx(best[1])


def test_lazy_outcomes_only_evaluate_remaining_samples():
    S = 1000
    calls = []

    def evaluate(c, samples):
        calls.append((c, len(samples)))
        ok = (samples % 3 == 0) if c == 0 else np.ones(len(samples), dtype=bool)
        return ok, np.full(len(samples), 1.0 + 4 * c)

    source = LazyOutcomes(["third", "rest"], S, evaluate)
    source.preset(0, np.arange(S) % 3 == 0, np.ones(S))
    synth = GreedySynthesizer(improve=False).fit(source)
    assert synth.failures_ == 0 and synth.names_ == ["third", "rest"]
    # candidate 1 was evaluated at most once per sample (probe, then the rest), never again
    assert all(c == 1 for c, _ in calls) and sum(n for _, n in calls) == S and source.evaluations == S


def test_steps_are_reported():
    records = []
    success = np.array([[True, False], [False, True]])
    GreedySynthesizer(on_step=records.append).fit(MatrixOutcomes(["a", "b"], success, np.ones((2, 2))))
    assert [r["candidate"] for r in records] == ["a", "b"]
    assert records[-1]["cumulative_failures"] == 0
    assert set(records[0]) == {"step", "candidate", "newly_solved", "cumulative_failures", "expected_cost"}


def test_probe_mode_matches_exact_greedy_on_a_large_instance():
    rng = np.random.default_rng(7)
    C, S = 30, 5000
    rates = rng.uniform(0.02, 0.9, (C, 1))
    success = rng.random((C, S)) < rates
    cost = rng.integers(2, 30, (C, S)).astype(float)
    source = MatrixOutcomes([f"c{i}" for i in range(C)], success, cost)
    exact = GreedySynthesizer(probe=None, improve=False).fit(source)
    probed = GreedySynthesizer(probe=512, shortlist=8, improve=False).fit(source)
    assert probed.failures_ == exact.failures_
    assert probed.total_cost_ <= 1.02 * exact.total_cost_
