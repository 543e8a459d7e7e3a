"""Cost of the Krawczyk certificate relative to the batched solve (S_r + Newton), 3-1 IK and DK.

    python benchmarks/certify_rate.py [--sizes 10000 100000] [--repeat 3] [--robot cdpr31]

For each problem and batch size: the Newton solve from S_r (``solvers.guesses.rigid_ik`` /
``rigid_dk`` + ``solvers.newton.newton`` on ``IKSystem`` / ``DKSystem``, its thread pool
included), the certification (``solvers.certify.krawczyk``, threads too) of its converged rows,
and their ratio (the target: <= 0.5 for the 3-1 IK). Every figure is the best of ``repeat``
runs, Newton and certification interleaved in the same runs, so the ratio stays meaningful on
a shared machine where absolute times are not. DK batches are the converged IK rows' L0.
Random problems as in tests/helpers.py (3-1: inside the triangle incl. poses 0.05 m from the
vertical planes, z in [-25, -2], M log-uniform in [0.01, 500] kg; DK: the L0 of those IK roots).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from helpers import random_masses, random_poses  # noqa: E402

from solvers import load_robot  # noqa: E402
from solvers.certify import krawczyk  # noqa: E402
from solvers.guesses import rigid_dk, rigid_ik  # noqa: E402
from solvers.newton import NewtonOptions, newton  # noqa: E402
from solvers.systems import DKSystem, IKSystem  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--robot", default="cdpr31")
    args = ap.parse_args()
    robot = load_robot(args.robot)
    opts = NewtonOptions()
    rng = np.random.default_rng(0)
    n = max(args.sizes)
    pose, M = random_poses(robot, n, rng), random_masses(robot, n, rng)
    ik_all = newton(IKSystem(robot, pose, M), rigid_ik(robot, pose, M), opts)
    L0 = ik_all.x[:, :robot.n_cables]
    print(f"robot {robot.name}, eps {opts.eps:g}; best of {args.repeat}, newton and certify interleaved")
    print(f"{'problem':<7} {'batch':>7} {'newton s':>9} {'us/row':>7} {'conv':>7} {'certify s':>9} "
          f"{'us/conv':>7} {'certified':>9} {'cert/newton':>11}")
    for problem in ("ik", "dk"):
        for size in args.sizes:
            if problem == "ik":
                system = IKSystem(robot, pose[:size], M[:size])
                guess = lambda: rigid_ik(robot, pose[:size], M[:size])  # noqa: E731
            else:
                ok = ik_all.converged[:size]
                system = DKSystem(robot, L0[:size][ok], M[:size][ok])
                guess = lambda: rigid_dk(robot, system.L0, system.M)  # noqa: E731
            t_newton = t_cert = np.inf
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                res = newton(system, guess(), opts)
                t_newton = min(t_newton, time.perf_counter() - t0)
                conv = np.flatnonzero(res.converged)
                sub, x = system.take(conv), res.x[conv]
                t0 = time.perf_counter()
                cert = krawczyk(sub, x, opts.eps)
                t_cert = min(t_cert, time.perf_counter() - t0)
            K = system.K
            print(f"{problem:<7} {K:>7} {t_newton:>9.3f} {t_newton / K * 1e6:>7.2f} {len(conv):>7} "
                  f"{t_cert:>9.3f} {t_cert / max(len(conv), 1) * 1e6:>7.2f} {cert.mean():>9.2%} "
                  f"{t_cert / t_newton:>11.2f}")


if __name__ == "__main__":
    main()
