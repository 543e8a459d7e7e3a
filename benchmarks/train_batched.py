"""Model-epochs per second: the batched engine (sweep.train.train_many) vs one model at a time.

Workload: the paper's 3-1 IK training-set size (17,776 samples, 4 inputs, 6 outputs; synthetic
smooth targets), batch 90, models of 3 hidden layers x 200 whose per-layer activations cycle
through the 27 combinations of relu / leaky_relu / celu. The baseline is the plain loop: one
nn.Sequential with its own torch.optim.Adam per model, same batch size, same loss.

Batched and one-by-one runs alternate over a few rounds, so that load from other processes
affects both alike; each round prints both rates (wall clock) and their ratio, and the totals
are given per wall second and per CPU second of this process (the latter is less sensitive to
other processes on the machine).

    python benchmarks/train_batched.py [--n-models 64] [--epochs 2] [--baseline-epochs 1] [--rounds 4]
"""

from __future__ import annotations

import argparse
import itertools
import time
from collections.abc import Callable

import numpy as np
import torch

from sweep.models import MLPSpec, build_mlp
from sweep.train import TrainConfig, shuffle_generator, standardization, train_many

N_SAMPLES, N_IN, N_OUT = 17_776, 4, 6


def synthetic_ik31(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(x, y, z, M) on the paper's 3-1 ranges -> 6 smooth outputs of cable-like magnitudes."""
    rng = np.random.default_rng(seed)
    X = rng.uniform([1.0, 1.0, -20.0, 1.0], [19.0, 19.0, -6.0, 101.0], size=(N_SAMPLES, N_IN))
    x, y, z, m = X.T
    rho = np.sqrt(x**2 + y**2 + z**2)
    Y = np.c_[rho, np.hypot(20 - x, y) + np.abs(z), np.hypot(10 - x, 20 - y), m * x / rho, -m * np.sin(z), m * y / 10]
    return X, Y


def specs_for(n_models: int) -> list[MLPSpec]:
    combos = list(itertools.product(("relu", "leaky_relu", "celu"), repeat=3))
    return [MLPSpec(N_IN, N_OUT, 200, activations=combos[m % len(combos)]) for m in range(n_models)]


def one_by_one(specs: list[MLPSpec], seeds: list[int], X: np.ndarray, Y: np.ndarray, cfg: TrainConfig) -> None:
    """Train each model in turn with its own Adam (the plain torch loop)."""
    (x_mean, x_std), (y_mean, y_std) = standardization(X), standardization(Y)
    Xs = torch.tensor((X - x_mean) / x_std, dtype=torch.float32, device=cfg.device)
    Ys = torch.tensor((Y - y_mean) / y_std, dtype=torch.float32, device=cfg.device)
    for seed, spec in zip(seeds, specs):
        torch.manual_seed(seed)
        mlp = build_mlp(spec).to(cfg.device)
        opt = torch.optim.Adam(mlp.parameters(), lr=cfg.lr)
        gen = shuffle_generator(seed)
        for _ in range(cfg.epochs):
            perm = torch.randperm(len(Xs), generator=gen).to(cfg.device)
            for lo in range(0, len(Xs), cfg.batch_size):
                idx = perm[lo : lo + cfg.batch_size]
                loss = (mlp(Xs[idx]) - Ys[idx]).square().mean(dim=0).sum()
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
    if cfg.device.startswith("cuda"):
        torch.cuda.synchronize()


def timed(run: Callable[[], object]) -> np.ndarray:
    """(wall seconds, CPU seconds of this process) taken by ``run()``."""
    wall, cpu = time.perf_counter(), time.process_time()
    run()
    return np.array([time.perf_counter() - wall, time.process_time() - cpu])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n-models", type=int, default=64)
    parser.add_argument("--epochs", type=int, default=2, help="epochs of the batched engine per round")
    parser.add_argument("--baseline-epochs", type=int, default=1, help="epochs per model of the one-by-one loop")
    parser.add_argument("--rounds", type=int, default=4, help="alternating batched / one-by-one measurements")
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()

    X, Y = synthetic_ik31()
    specs = specs_for(args.n_models)
    seeds = list(range(len(specs)))
    batched_cfg = TrainConfig(epochs=args.epochs, batch_size=90, device=args.device)
    baseline_cfg = TrainConfig(epochs=args.baseline_epochs, batch_size=90, device=args.device)
    print(
        f"{args.n_models} models x (3 x 200), {N_SAMPLES} samples {N_IN}->{N_OUT}, batch 90, "
        f"device {args.device}, torch {torch.__version__}, {torch.get_num_threads()} threads"
    )
    # Per round: the batched engine on all models, then the one-by-one loop on every
    # rounds-th model, so that across the rounds the loop trains each model once.
    work = np.zeros((2, 2))  # [batched, one-by-one] x [wall, cpu] seconds
    model_epochs = np.zeros(2)
    for r in range(args.rounds):
        batched = timed(lambda: train_many(specs, seeds, X, Y, batched_cfg, progress=False))
        subset = slice(r, None, args.rounds)
        baseline = timed(lambda: one_by_one(specs[subset], seeds[subset], X, Y, baseline_cfg))
        done = np.array([len(specs) * args.epochs, len(specs[subset]) * args.baseline_epochs])
        work += [batched, baseline]
        model_epochs += done
        rates = done / np.array([batched[0], baseline[0]])
        print(f"round {r + 1}: batched {rates[0]:7.3f}, one-by-one {rates[1]:7.3f} model-epochs/s (wall), ratio {rates[0] / rates[1]:5.2f}x")
    for name, col in (("wall", 0), ("CPU", 1)):
        rates = model_epochs / work[:, col]
        print(
            f"total, per {name} second: batched {rates[0]:7.3f}, one-by-one {rates[1]:7.3f} model-epochs/s, "
            f"ratio {rates[0] / rates[1]:5.2f}x"
        )


if __name__ == "__main__":
    main()
