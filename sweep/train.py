"""Training engine: many MLPs at once, one :class:`StackedMLP` per (depth, width), and artifacts.

Every model sees the same standardized data set, its own shuffles and its own initial weights;
what it learns does not depend on which models it is trained with (up to float rounding), so a
sweep can batch any architectures and seeds together.
"""

from __future__ import annotations

import hashlib
import io
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

from solvers.predictors import MLP

from .jobs import atomic_write_bytes
from .models import MLPSpec, StackedMLP

#: fused Adam (one kernel for the whole stack, ~8x faster here) exists on CPU from torch 2.4
_FUSED_ADAM = tuple(int(p) for p in torch.__version__.split("+")[0].split(".")[:2]) >= (2, 4)

__all__ = [
    "TrainConfig",
    "TrainedModel",
    "EpochCallback",
    "standardization",
    "shuffle_generator",
    "train_many",
    "save_artifact",
]

# on_epoch(model_index, epoch (0-based), loss_total, loss_per_var, lr, elapsed_s)
EpochCallback = Callable[[int, int, float, list[float], float, float], None]

_SHUFFLE_STREAM = 1  # tags the shuffle seed apart from the init seed (see shuffle_generator)


@dataclass(frozen=True)
class TrainConfig:
    """Minibatch Adam on standardized data (paper: 1500 epochs, batch 90, Adam lr 1e-3)."""

    epochs: int = 1500
    batch_size: int = 90
    lr: float = 1e-3
    device: str = "cpu"  # "cpu" or "cuda" (or "cuda:N")

    def __post_init__(self) -> None:
        if not isinstance(self.epochs, int) or self.epochs < 1:
            raise ValueError(f"epochs must be a positive int, got {self.epochs!r}")
        if not isinstance(self.batch_size, int) or self.batch_size < 1:
            raise ValueError(f"batch_size must be a positive int, got {self.batch_size!r}")
        if not self.lr > 0:
            raise ValueError(f"lr must be > 0, got {self.lr!r}")
        if self.device.split(":")[0] not in ("cpu", "cuda"):
            raise ValueError(f"device must be 'cpu' or 'cuda', got {self.device!r}")


@dataclass(frozen=True, eq=False)
class TrainedModel:
    """One trained MLP in numpy: ``net`` holds its float32 layers and float64 standardization.

    ``curve[e]`` is epoch ``e``'s loss (mean over its batches of the summed per-variable MSE of
    standardized outputs), ``final_loss == curve[-1]``; ``train_s`` is the wall time in seconds of
    the stack the model was trained in (shared by every model of that stack).
    """

    spec: MLPSpec
    seed: int
    net: MLP = field(repr=False)
    final_loss: float
    train_s: float
    curve: list[float] = field(repr=False)

    def predict(self, X: np.ndarray) -> np.ndarray:
        """(K, n_in) inputs -> (K, n_out) float64 outputs in the data's units."""
        return self.net.predict(X)


def standardization(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Float64 column mean and std (ddof 0) of ``A`` (S, n); a constant column gets std 1."""
    A = np.asarray(A, dtype=np.float64)
    mean, std = A.mean(axis=0), A.std(axis=0)
    return mean, np.where(std > 0.0, std, 1.0)


def shuffle_generator(seed: int) -> torch.Generator:
    """The CPU generator of model ``seed``'s shuffles: epoch ``e``'s sample order is the
    ``e``-th ``torch.randperm(S, generator=g)``. Its seed is
    ``SeedSequence([seed, 1]).generate_state(1, uint64)[0]``, a stream apart from the init's."""
    state = np.random.SeedSequence([seed, _SHUFFLE_STREAM]).generate_state(1, np.uint64)[0]
    return torch.Generator().manual_seed(int(state))


class _Stack:
    """The models of one (depth, width): a StackedMLP, its Adam, each model's shuffle generator."""

    def __init__(self, indices: list[int], specs: Sequence[MLPSpec], seeds: Sequence[int], cfg: TrainConfig) -> None:
        self.indices = indices
        self.net = StackedMLP([specs[i] for i in indices], [seeds[i] for i in indices]).to(cfg.device)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=cfg.lr, fused=_FUSED_ADAM)
        self.gens = [shuffle_generator(seeds[i]) for i in indices]
        self.seconds = 0.0

    def run_epoch(self, X: torch.Tensor, Y: torch.Tensor, batch_size: int) -> np.ndarray:
        """One epoch over X (S, n_in), Y (S, n_out); returns (n_models, n_out) per-variable MSE, batch-averaged."""
        start = time.perf_counter()
        n_samples = X.shape[0]
        perms = torch.stack([torch.randperm(n_samples, generator=g) for g in self.gens]).to(X.device)
        n_batches = math.ceil(n_samples / batch_size)
        total = torch.zeros(len(self.indices), Y.shape[1], device=X.device)
        for lo in range(0, n_samples, batch_size):
            idx = perms[:, lo : lo + batch_size]  # (n_models, batch)
            per_var = (self.net(X[idx]) - Y[idx]).square().mean(dim=1)  # (n_models, n_out)
            self.opt.zero_grad(set_to_none=True)
            per_var.sum().backward()
            self.opt.step()
            total += per_var.detach()
        losses = (total / n_batches).cpu().numpy()
        self.seconds += time.perf_counter() - start
        return losses


def _check_data(specs: Sequence[MLPSpec], seeds: Sequence[int], X: np.ndarray, Y: np.ndarray) -> None:
    if not specs or len(specs) != len(seeds):
        raise ValueError(f"need one seed per spec and at least one spec, got {len(specs)} specs, {len(seeds)} seeds")
    if any(not isinstance(s, (int, np.integer)) or s < 0 for s in seeds):
        raise ValueError("seeds must be non-negative ints")
    if X.ndim != 2 or Y.ndim != 2 or X.shape[0] != Y.shape[0] or X.shape[0] == 0:
        raise ValueError(f"X (S, n_in) and Y (S, n_out) need the same S >= 1, got {X.shape}, {Y.shape}")
    if not (np.isfinite(X).all() and np.isfinite(Y).all()):
        raise ValueError("X and Y must be finite")
    wrong = {(s.n_in, s.n_out) for s in specs} - {(X.shape[1], Y.shape[1])}
    if wrong:
        raise ValueError(f"specs with (n_in, n_out) {sorted(wrong)} do not fit data {(X.shape[1], Y.shape[1])}")


def train_many(
    specs: Sequence[MLPSpec],
    seeds: Sequence[int],
    X: np.ndarray,
    Y: np.ndarray,
    cfg: TrainConfig,
    on_epoch: EpochCallback | None = None,
    progress: bool = True,
) -> list[TrainedModel]:
    """Train model ``m`` = (``specs[m]``, ``seeds[m]``) on X (S, n_in) -> Y (S, n_out), all at once.

    Inputs and outputs are standardized with the training set's mean/std. Model m's loss on a
    batch is the sum over output variables of the MSE of standardized outputs; each epoch visits
    the S samples in model m's own order (:func:`shuffle_generator`) in batches of
    ``cfg.batch_size``, the last one partial. Models of one (depth, width) share a StackedMLP and
    one Adam whose objective is the *sum* of their losses: model m's gradient is then exactly the
    gradient of its own loss, and Adam acts elementwise, so this is one Adam per model. The
    result is deterministic for the seeds (on CPU). ``on_epoch`` is called for every model after
    every epoch, ``elapsed_s`` being its stack's training seconds so far. Results follow ``specs``.
    """
    X, Y = np.asarray(X, dtype=np.float64), np.asarray(Y, dtype=np.float64)
    _check_data(specs, seeds, X, Y)
    (x_mean, x_std), (y_mean, y_std) = standardization(X), standardization(Y)
    for a in (x_mean, x_std, y_mean, y_std):
        a.setflags(write=False)  # shared by all the TrainedModels
    Xs = torch.as_tensor((X - x_mean) / x_std, dtype=torch.float32, device=cfg.device)
    Ys = torch.as_tensor((Y - y_mean) / y_std, dtype=torch.float32, device=cfg.device)

    by_shape: dict[tuple[int, int], list[int]] = {}
    for m, spec in enumerate(specs):
        by_shape.setdefault((spec.depth, spec.width), []).append(m)
    stacks = [_Stack(indices, specs, seeds, cfg) for _, indices in sorted(by_shape.items())]

    curves: list[list[float]] = [[] for _ in specs]
    bar = tqdm(range(cfg.epochs), desc=f"train {len(specs)} MLPs", unit="epoch", disable=None if progress else True, mininterval=1.0)
    for epoch in bar:
        for stack in stacks:
            losses = stack.run_epoch(Xs, Ys, cfg.batch_size)
            for m, per_var in zip(stack.indices, losses):
                curves[m].append(float(per_var.sum()))
                if on_epoch is not None:
                    on_epoch(m, epoch, curves[m][-1], per_var.tolist(), cfg.lr, stack.seconds)
        bar.set_postfix(mean_loss=f"{np.mean([c[-1] for c in curves]):.4g}")

    trained: dict[int, TrainedModel] = {}
    for stack in stacks:
        for j, m in enumerate(stack.indices):
            trained[m] = TrainedModel(
                spec=specs[m],
                seed=int(seeds[m]),
                net=MLP(tuple(stack.net.model_layers(j)), tuple(specs[m].activations), x_mean, x_std, y_mean, y_std),
                final_loss=curves[m][-1],
                train_s=stack.seconds,
                curve=curves[m],
            )
    return [trained[m] for m in range(len(specs))]


def save_artifact(path: str | os.PathLike[str], model: TrainedModel, meta: dict[str, Any]) -> str:
    """Write ``model`` with the JSON-able ``meta`` as a ``cdpr-mlp/1`` ``.npz`` (see
    :mod:`solvers.predictors`), atomically; returns the hex sha256 of the file's bytes."""
    arrays = model.net.artifact_arrays(meta)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    data = buf.getvalue()
    atomic_write_bytes(path, data)
    return hashlib.sha256(data).hexdigest()
