"""Structured configs of a sweep, registered in Hydra's ConfigStore (typos fail loudly).

The primary config ``conf/config.yaml`` composes these groups: ``dataset`` (and
``dataset@verify`` for the verification set), ``model``, ``space``, ``experiment``.
A job trains one bundle of the space's architectures (``bundle`` = its index) or, under the
Optuna sweeper, the single architecture in ``arch``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING

from solvers.newton import NewtonOptions

from .data import DatasetSpec
from .space import Architecture, Space

__all__ = ["ModelConfig", "SpaceConfig", "ArchConfig", "NewtonConfig", "SweepConfig", "register", "MAX_LAYERS"]

MAX_LAYERS = 6


@dataclass
class ModelConfig:
    """MLP training: width (neurons per hidden layer), epochs, batch size, Adam lr, device."""

    width: int = 200
    epochs: int = 1500
    batch_size: int = 90
    lr: float = 1e-3
    device: str = "cpu"


@dataclass
class SpaceConfig:
    """Architectures: layer counts x activation combinations x formulations x seeds (see Space)."""

    layers: list[int] = field(default_factory=lambda: [2, 3, 4])
    activations: list[str] = field(default_factory=lambda: ["relu", "leaky_relu", "celu"])
    mode: str = "same"
    explicit: list[list[str]] = field(default_factory=list)
    formulations: list[str] = field(default_factory=lambda: ["full"])
    seeds: list[int] = field(default_factory=lambda: [0])

    def build(self, width: int) -> Space:
        return Space(layers=tuple(self.layers), activations=tuple(self.activations), mode=self.mode,
                     explicit=tuple(tuple(e) for e in self.explicit), width=width,
                     formulations=tuple(self.formulations), seeds=tuple(self.seeds))


@dataclass
class ArchConfig:
    """One architecture, for the Optuna sweeper: ``layers`` hidden layers (0 = unused) and
    their activations ``activation_1 .. activation_6`` (only the first ``layers`` count)."""

    layers: int = 0
    activation_1: str = "relu"
    activation_2: str = "relu"
    activation_3: str = "relu"
    activation_4: str = "relu"
    activation_5: str = "relu"
    activation_6: str = "relu"
    formulation: str = "full"
    seed: int = 0

    def build(self, width: int) -> Architecture:
        if not 1 <= self.layers <= MAX_LAYERS:
            raise ValueError(f"arch.layers must be in 1..{MAX_LAYERS}, got {self.layers}")
        acts = tuple(getattr(self, f"activation_{i + 1}") for i in range(self.layers))
        return Architecture(activations=acts, width=width, formulation=self.formulation, seed=self.seed)


@dataclass
class NewtonConfig:
    """Newton settings for scoring (the paper's failure threshold is max_iter; ``interior``:
    see :class:`~solvers.newton.NewtonOptions`, null for the paper's plain Newton)."""

    max_iter: int = NewtonOptions.max_iter
    tol: float = NewtonOptions.tol
    eps: float = NewtonOptions.eps
    interior: Optional[float] = NewtonOptions.interior

    def options(self) -> NewtonOptions:
        return NewtonOptions(max_iter=self.max_iter, tol=self.tol, eps=self.eps, interior=self.interior)


@dataclass
class SweepConfig:
    """A sweep: ``name`` is its folder under ``results_root``; the job runs ``bundle``."""

    name: str = "sweep"
    dataset: DatasetSpec = MISSING
    verify: DatasetSpec = MISSING
    model: ModelConfig = field(default_factory=ModelConfig)
    space: SpaceConfig = field(default_factory=SpaceConfig)
    newton: NewtonConfig = field(default_factory=NewtonConfig)
    arch: ArchConfig = field(default_factory=ArchConfig)
    bundle_size: int = 16
    bundle: int = -1  # -1: train ``arch`` (Optuna); k >= 0: the k-th bundle of ``space``
    objective: str = "newton_success"  # the value a job returns to the Optuna sweeper (mean over its models)
    results_root: str = "results"
    # torch threads per job; 1 because jobs usually run side by side (joblib, SLURM arrays):
    # measured here, 2 threads on a busy 2-core machine cost 4x the CPU time of 1. 0: torch's default
    torch_threads: int = 1


def register() -> None:
    """Register the schemas (idempotent)."""
    cs = ConfigStore.instance()
    cs.store(name="cdpr_config", node=SweepConfig, replace=True)
    cs.store(group="model", name="model_schema", node=ModelConfig, replace=True)
    cs.store(group="space", name="space_schema", node=SpaceConfig, replace=True)
