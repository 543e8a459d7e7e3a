"""Architecture sweep spaces: layer counts x per-layer activation combinations.

A :class:`Space` describes a set of MLP architectures without materialising it: its size
(:meth:`Space.count`, :meth:`Space.count_bundles`) is computed arithmetically, so even spaces
with billions of members can be sized instantly. Iteration order is deterministic:
formulation, then depth, then activation combination, then seed. Every (formulation, depth)
group is contiguous, which is what a batched many-model trainer bundles over.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass

from solvers.predictors import ACTIVATIONS as _NUMPY_ACTIVATIONS

__all__ = ["ACTIVATIONS", "MODES", "Architecture", "Space", "check_activation"]

#: Canonical activation names (solvers.predictors runs them in numpy, sweep.models in torch).
ACTIVATIONS: tuple[str, ...] = tuple(_NUMPY_ACTIVATIONS)

#: ``product``: every ordered per-layer combination; ``same``: one activation for all layers;
#: ``explicit``: the listed combinations only.
MODES: tuple[str, ...] = ("product", "same", "explicit")


def check_activation(name: str) -> str:
    """Return ``name`` if it is a canonical activation, else raise ``ValueError``."""
    if name not in ACTIVATIONS:
        raise ValueError(f"unknown activation {name!r}; expected one of {', '.join(ACTIVATIONS)}")
    return name


def _check_formulation(name: str) -> str:
    # Architecture names use "-" as separator, so a formulation must not contain one.
    if not isinstance(name, str) or not name or "-" in name or any(c.isspace() for c in name):
        raise ValueError(f"bad formulation name {name!r}: non-empty, without '-' or spaces")
    return name


def _check_int(what: str, value: int, minimum: int) -> None:
    if isinstance(value, bool) or int(value) != value or value < minimum:
        raise ValueError(f"{what} must be an integer >= {minimum}, got {value!r}")


def _check_unique(what: str, values: tuple) -> None:
    if not values:
        raise ValueError(f"{what} must not be empty")
    if len(set(values)) != len(values):
        raise ValueError(f"{what} contains duplicates: {values!r}")


@dataclass(frozen=True)
class Architecture:
    """One MLP to train: an activation per hidden layer, a common width, outputs, seed."""

    activations: tuple[str, ...]
    width: int
    formulation: str
    seed: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "activations", tuple(self.activations))
        if not self.activations:
            raise ValueError("an architecture needs at least one hidden layer")
        for name in self.activations:
            check_activation(name)
        _check_int("width", self.width, 1)
        _check_int("seed", self.seed, 0)
        _check_formulation(self.formulation)

    @property
    def layers(self) -> int:
        """Number of hidden layers."""
        return len(self.activations)

    @property
    def name(self) -> str:
        """Readable unique id, e.g. ``"3x200-relu-celu-relu-Fx1_Fz1_Fz2-s0"``."""
        return "-".join(
            [f"{self.layers}x{self.width}", *self.activations, self.formulation, f"s{self.seed}"]
        )


@dataclass(frozen=True)
class Space:
    """A sweep space of :class:`Architecture` s.

    Parameters
    ----------
    layers
        Hidden-layer counts (``product`` and ``same`` modes).
    activations
        Activation names to combine (``product`` and ``same`` modes).
    mode
        One of :data:`MODES`.
    explicit
        The activation combinations of ``explicit`` mode (``layers`` and ``activations`` are
        then ignored); depths follow from the combinations' lengths.
    width
        Neurons per hidden layer.
    formulations
        Output formulations (``"full"`` or a reduced one such as ``"Fx1_Fz1_Fz2"``).
    seeds
        Initialisation seeds; every architecture is trained once per seed.

    Lists (e.g. from a Hydra config) are accepted and stored as tuples.
    """

    layers: tuple[int, ...] = ()
    activations: tuple[str, ...] = ACTIVATIONS
    mode: str = "product"
    explicit: tuple[tuple[str, ...], ...] = ()
    width: int = 200
    formulations: tuple[str, ...] = ("full",)
    seeds: tuple[int, ...] = (0,)

    def __post_init__(self) -> None:
        for field in ("layers", "activations", "formulations", "seeds"):
            object.__setattr__(self, field, tuple(getattr(self, field)))
        object.__setattr__(self, "explicit", tuple(tuple(c) for c in self.explicit))
        if self.mode not in MODES:
            raise ValueError(f"unknown space mode {self.mode!r}; expected one of {MODES}")
        if self.mode == "explicit":
            _check_unique("explicit combinations", self.explicit)
            for combination in self.explicit:
                if not combination:
                    raise ValueError("an explicit combination must not be empty")
                for name in combination:
                    check_activation(name)
        else:
            if self.explicit:
                raise ValueError(f"explicit combinations need mode='explicit', not {self.mode!r}")
            _check_unique("layers", self.layers)
            for depth in self.layers:
                _check_int("a layer count", depth, 1)
            _check_unique("activations", self.activations)
            for name in self.activations:
                check_activation(name)
        _check_unique("formulations", self.formulations)
        for name in self.formulations:
            _check_formulation(name)
        _check_unique("seeds", self.seeds)
        for seed in self.seeds:
            _check_int("a seed", seed, 0)
        _check_int("width", self.width, 1)

    @property
    def depths(self) -> tuple[int, ...]:
        """Hidden-layer counts in iteration order."""
        if self.mode == "explicit":
            return tuple(dict.fromkeys(len(c) for c in self.explicit))
        return self.layers

    def _combination_count(self, depth: int) -> int:
        if self.mode == "product":
            return len(self.activations) ** depth
        if self.mode == "same":
            return len(self.activations)
        return sum(len(c) == depth for c in self.explicit)

    def _combinations(self, depth: int) -> Iterator[tuple[str, ...]]:
        if self.mode == "product":
            return itertools.product(self.activations, repeat=depth)
        if self.mode == "same":
            return ((name,) * depth for name in self.activations)
        return (c for c in self.explicit if len(c) == depth)

    def _groups(self) -> Iterator[tuple[int, Iterator[Architecture]]]:
        """(size, architectures) per (formulation, depth) group, in iteration order."""
        for formulation in self.formulations:
            for depth in self.depths:
                size = self._combination_count(depth) * len(self.seeds)
                members = (
                    Architecture(combination, self.width, formulation, seed)
                    for combination in self._combinations(depth)
                    for seed in self.seeds
                )
                yield size, members

    def count(self) -> int:
        """Number of architectures (exact integer arithmetic, no enumeration)."""
        return sum(size for size, _ in self._groups())

    def __iter__(self) -> Iterator[Architecture]:
        for _, members in self._groups():
            yield from members

    def bundles(self, max_models: int) -> list[tuple[Architecture, ...]]:
        """Split the space into bundles for a batched trainer.

        A bundle holds at most ``max_models`` architectures of one depth and formulation;
        every architecture is in exactly one bundle, in iteration order.
        """
        _check_max_models(max_models)
        result = []
        for _, members in self._groups():
            while bundle := tuple(itertools.islice(members, max_models)):
                result.append(bundle)
        return result

    def count_bundles(self, max_models: int) -> int:
        """``len(self.bundles(max_models))`` without enumerating the space."""
        _check_max_models(max_models)
        return sum(math.ceil(size / max_models) for size, _ in self._groups())


def _check_max_models(max_models: int) -> None:
    _check_int("max_models", max_models, 1)
