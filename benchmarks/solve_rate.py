"""Exact 3-1 solves per second at several batch sizes (S_r + Newton; + robust fallback; + certificate).

    python benchmarks/solve_rate.py [--sizes 1 100 10000 100000] [--repeat 3] [--singles 300]
                                    [--newton interior|plain]

Random problems over the physics-core workspace (3-1: inside the triangle incl. poses 0.05 m
from the vertical planes, z in [-25, -2], M log-uniform in [0.01, 500] kg; DK: the lengths of
those IK solutions). Batch size 1 is the mean over ``singles`` different problems solved one
at a time. Each figure is the best of ``repeat`` runs; all ratios come from one run.
``--newton plain`` runs the paper's plain Newton instead of the default interior Newton.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from helpers import random_masses, random_poses  # noqa: E402

from solvers import NewtonOptions, load_robot, solve  # noqa: E402

MODES = {  # name: (fallback, certify)
    "S_r+Newton": (False, False),
    "+fallback": (True, False),
    "+fallback+certify": (True, True),
}


def _time(fn, repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _per_solve(problem: str, robot, X: np.ndarray, size: int, singles: int, repeat: int, **kw) -> float:
    """Seconds per solve: one batch of the first ``size`` rows, or for size 1 the first
    ``singles`` rows solved one at a time."""
    if size == 1:
        rows = [X[i:i + 1] for i in range(singles)]
        return _time(lambda: [solve(problem, robot, r, **kw) for r in rows], repeat) / singles
    return _time(lambda: solve(problem, robot, X[:size], **kw), repeat) / size


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 100, 10_000, 100_000])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--singles", type=int, default=300, help="problems solved one at a time for batch size 1")
    ap.add_argument("--newton", choices=["interior", "plain"], default="interior")
    args = ap.parse_args()
    newton = NewtonOptions() if args.newton == "interior" else NewtonOptions(interior=None)
    robot = load_robot("cdpr31")
    rng = np.random.default_rng(0)
    n = max(args.sizes + [args.singles])
    pose, M = random_poses(robot, n, rng), random_masses(robot, n, rng)
    X_ik = np.column_stack([pose, M])
    ik = solve("ik", robot, X_ik, certify=False)
    X_dk = np.column_stack([ik.x[:, :3], M])
    print(f"Newton: {args.newton}")
    print(f"{'problem':<5} {'batch':>7} " + " ".join(f"{m:>24}" for m in MODES) + "   S_r ok   cert/plain")
    for problem, X in (("ik", X_ik), ("dk", X_dk)):
        for size in args.sizes:
            rates, times = [], {}
            for mode, (fallback, certify) in MODES.items():
                t = _per_solve(problem, robot, X, size, args.singles, args.repeat, fallback=fallback, certify=certify,
                               newton=newton)
                times[mode] = t
                rates.append(f"{1 / t:>12,.0f}/s {t * 1e6:>8.1f} us")
            sr = solve(problem, robot, X[:args.singles if size == 1 else size], fallback=False, certify=False,
                       newton=newton)
            ratio = times["+fallback+certify"] / times["+fallback"]
            print(f"{problem:<5} {size:>7} " + " ".join(f"{r:>24}" for r in rates)
                  + f"   {np.mean(sr.status == 'ok'):6.1%}   {ratio:5.2f}x")


if __name__ == "__main__":
    main()
