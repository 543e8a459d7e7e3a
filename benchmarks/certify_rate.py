"""Certification cost against the batched solve, per row (3-1 IK and DK by default).

    python benchmarks/certify_rate.py [--sizes 10000 100000] [--repeat 3] [--robot cdpr31]

For each problem and batch size: the solve (``solvers.solve`` with ``fallback=True,
certify=False``: S_r, Newton and the robust fallback) per row, the certification
(``solvers.certify.krawczyk`` with its defaults) of the solved rows per solved row, and the
ratio of the two totals: what certifying adds to the solve (the target: <= 0.5 for the 3-1 IK).
Every figure is the best of ``repeat`` runs, solve and certification interleaved in the same
runs, so that the ratio stays meaningful on a shared machine where absolute times are not.
Random problems as in tests/helpers.py (3-1: inside the triangle incl. poses 0.05 m from the
vertical planes, z in [-25, -2], M log-uniform in [0.01, 500] kg; DK: the L0 of those IK
solutions).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from helpers import random_masses, random_poses  # noqa: E402

from solvers import load_robot, solve  # noqa: E402
from solvers.certify import krawczyk  # noqa: E402
from solvers.problem import make_system  # noqa: E402


def problems(robot, n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Inputs X (n, n_in) of the IK and the DK (the lengths of the IK solutions)."""
    rng = np.random.default_rng(seed)
    pose, M = random_poses(robot, n, rng), random_masses(robot, n, rng)
    X_ik = np.column_stack([pose, M])
    ik = solve("ik", robot, X_ik, certify=False)
    return {"ik": X_ik, "dk": np.column_stack([ik.x[:, :robot.n_cables], M])}


def rate(problem: str, robot, X: np.ndarray, repeat: int,
         certifiers: dict[str, Callable] | None = None) -> dict[str, float]:
    """Best-of-``repeat`` seconds of the solve of X and of each certifier (name: a function
    like :func:`krawczyk`) on the solved rows, interleaved; with the solved and certified counts."""
    certifiers = {"krawczyk": krawczyk} if certifiers is None else certifiers
    best = dict.fromkeys(["solve", *certifiers], np.inf)
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = solve(problem, robot, X, certify=False)
        best["solve"] = min(best["solve"], time.perf_counter() - t0)
        ok = np.flatnonzero(res.status == "ok")
        system, x = make_system(robot, problem, X[ok]), res.x[ok]
        for name, certify in certifiers.items():
            t0 = time.perf_counter()
            cert = certify(system, x, res.options["eps"])
            best[name] = min(best[name], time.perf_counter() - t0)
    return best | {"solved": len(ok), "certified": int(cert.sum())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--robot", default="cdpr31")
    args = ap.parse_args()
    robot = load_robot(args.robot)
    inputs = problems(robot, max(args.sizes))
    print(f"robot {robot.name}; best of {args.repeat}, solve and certify interleaved")
    print(f"{'problem':<7} {'batch':>7} {'solve us/row':>12} {'solved':>7} {'certify us/row':>14} "
          f"{'certified':>9} {'cert/solve':>10}")
    for problem, X in inputs.items():
        for size in args.sizes:
            t = rate(problem, robot, X[:size], args.repeat)
            print(f"{problem:<7} {size:>7} {t['solve'] / size * 1e6:>12.2f} {t['solved']:>7} "
                  f"{t['krawczyk'] / max(t['solved'], 1) * 1e6:>14.2f} {t['certified'] / max(t['solved'], 1):>9.2%} "
                  f"{t['krawczyk'] / t['solve']:>10.2f}")


if __name__ == "__main__":
    main()
