"""MLP architectures: the activation registry, one plain MLP, and many same-depth MLPs stacked.

Seeds and initial weights: the model with seed ``s`` starts from exactly the weights that
``torch.manual_seed(s); build_mlp(spec)`` gives, i.e. the CPU default generator seeded with ``s``
and then, for each ``nn.Linear`` from the input layer to the output layer, its weight drawn before
its bias (``nn.Linear.reset_parameters``: both uniform in +-1/sqrt(fan_in)). Activations own no
parameters and draw nothing. :func:`initial_layers` does this on a forked CPU generator, so the
caller's global RNG state (CPU and CUDA) is left as it was.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from .space import ACTIVATIONS, check_activation

__all__ = [
    "ACTIVATIONS",
    "activation",
    "MLPSpec",
    "build_mlp",
    "initial_layers",
    "StackedMLP",
]

# Canonical names -> torch modules with torch's default parameters (LeakyReLU slope 0.01,
# CELU/ELU alpha 1, Softplus beta 1 threshold 20). solvers.predictors mirrors them in numpy.
_ACTIVATIONS: dict[str, Callable[[], nn.Module]] = {
    "relu": nn.ReLU,
    "leaky_relu": nn.LeakyReLU,
    "celu": nn.CELU,
    "elu": nn.ELU,
    "softplus": nn.Softplus,
    "tanh": nn.Tanh,
    "sigmoid": nn.Sigmoid,
}
assert tuple(_ACTIVATIONS) == ACTIVATIONS, "torch and numpy activations must match"


def activation(name: str) -> nn.Module:
    """A fresh torch module for the canonical activation ``name`` (ValueError on other names)."""
    check_activation(name)
    return _ACTIVATIONS[name]()


@dataclass(frozen=True)
class MLPSpec:
    """An MLP: ``len(activations)`` hidden layers of ``width`` neurons, then a linear output.

    ``activations[l]`` follows hidden layer ``l``; the output layer has no activation.
    """

    n_in: int
    n_out: int
    width: int = 200
    activations: tuple[str, ...] = field(kw_only=True)

    def __post_init__(self) -> None:
        object.__setattr__(self, "activations", tuple(self.activations))
        for name in ("n_in", "n_out", "width"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"MLPSpec.{name} must be a positive int, got {value!r}")
        if not self.activations:
            raise ValueError("MLPSpec.activations must name at least one hidden layer")
        for name in self.activations:
            check_activation(name)

    @property
    def depth(self) -> int:
        """Number of hidden layers."""
        return len(self.activations)

    @property
    def layer_sizes(self) -> list[tuple[int, int]]:
        """(fan_in, fan_out) of every linear layer, input layer first, output layer last."""
        sizes = [self.n_in, *([self.width] * self.depth), self.n_out]
        return list(zip(sizes[:-1], sizes[1:]))


def build_mlp(spec: MLPSpec) -> nn.Sequential:
    """The plain torch MLP ``Linear, act, ..., Linear``, initialized from torch's global RNG."""
    layers: list[nn.Module] = []
    for (fan_in, fan_out), name in zip(spec.layer_sizes, spec.activations):
        layers += [nn.Linear(fan_in, fan_out), activation(name)]
    layers.append(nn.Linear(*spec.layer_sizes[-1]))
    return nn.Sequential(*layers)


def initial_layers(spec: MLPSpec, seed: int) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """Initial float32 CPU ``(W (fan_in, fan_out), b (fan_out,))`` per layer for ``seed``.

    Equal to the (transposed) weights of ``torch.manual_seed(seed); build_mlp(spec)``; the global
    RNG state is restored afterwards.
    """
    with torch.random.fork_rng(devices=[]):
        torch.default_generator.manual_seed(seed)
        mlp = build_mlp(spec)
    return [(m.weight.detach().T.contiguous(), m.bias.detach()) for m in mlp if isinstance(m, nn.Linear)]


class _PerModelActivation(nn.Module):
    """Applies ``names[m]`` to slice ``m`` of a (n_models, batch, width) tensor.

    Models are gathered by activation (one contiguous chunk per distinct name), each chunk goes
    through its activation, and the inverse permutation restores the model order.
    """

    def __init__(self, names: Sequence[str]) -> None:
        super().__init__()
        distinct = sorted(set(names))
        order = sorted(range(len(names)), key=lambda m: distinct.index(names[m]))
        self.acts = nn.ModuleList(activation(name) for name in distinct)
        self.sizes = [names.count(name) for name in distinct]
        self.register_buffer("order", torch.tensor(order), persistent=False)
        self.register_buffer("inverse", torch.argsort(torch.tensor(order)), persistent=False)

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        if len(self.acts) == 1:
            return self.acts[0](h)
        chunks = h.index_select(0, self.order).split(self.sizes)
        out = torch.cat([act(chunk) for act, chunk in zip(self.acts, chunks)])
        return out.index_select(0, self.inverse)


class StackedMLP(nn.Module):
    """``n_models`` MLPs of one shape (n_in, n_out, width, depth), activations free per model/layer.

    Layer ``l`` holds ``weights[l]`` (n_models, fan_in, fan_out) and ``biases[l]``
    (n_models, 1, fan_out); model ``m`` is initialized by :func:`initial_layers` from ``seeds[m]``.
    """

    def __init__(self, specs: Sequence[MLPSpec], seeds: Sequence[int]) -> None:
        super().__init__()
        if not specs or len(specs) != len(seeds):
            raise ValueError(f"need one seed per spec and at least one spec, got {len(specs)} specs, {len(seeds)} seeds")
        shapes = {(s.n_in, s.n_out, s.width, s.depth) for s in specs}
        if len(shapes) != 1:
            raise ValueError(f"StackedMLP needs one (n_in, n_out, width, depth) for all models, got {sorted(shapes)}")
        self.specs = tuple(specs)
        by_layer = list(zip(*(initial_layers(spec, seed) for spec, seed in zip(specs, seeds))))  # [l][m] = (W, b)
        self.weights = nn.ParameterList(nn.Parameter(torch.stack([w for w, _ in layer])) for layer in by_layer)
        self.biases = nn.ParameterList(nn.Parameter(torch.stack([b for _, b in layer]).unsqueeze(1)) for layer in by_layer)
        self.acts = nn.ModuleList(
            _PerModelActivation([spec.activations[l] for spec in specs]) for l in range(specs[0].depth)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(n_models, batch, n_in) -> (n_models, batch, n_out)."""
        for w, b, act in zip(self.weights, self.biases, self.acts):
            x = act(torch.baddbmm(b, x, w))
        return torch.baddbmm(self.biases[-1], x, self.weights[-1])

    def model_layers(self, m: int) -> list[tuple[np.ndarray, np.ndarray]]:
        """Model ``m``'s float32 ``(W (fan_in, fan_out), b (fan_out,))`` per layer, as numpy copies."""
        return [
            (w[m].detach().cpu().numpy().copy(), b[m, 0].detach().cpu().numpy().copy())
            for w, b in zip(self.weights, self.biases)
        ]
