"""Sweep spaces: counts, iteration, bundles."""

from __future__ import annotations

import collections
import time

import pytest

from sweep.space import ACTIVATIONS, Architecture, Space

MASS_LIMIT_FUNCTIONS = ("relu", "leaky_relu", "celu", "softplus", "elu")


def paper_space() -> Space:
    return Space(
        layers=(2, 3, 4),
        activations=("relu", "leaky_relu", "celu"),
        mode="same",
        formulations=("Fx1_Fz1_Fz2", "Fx2_Fz1_Fz2"),
    )


SMALL_SPACES = [
    Space(layers=(1, 2, 3), activations=("relu", "tanh", "elu")),
    Space(layers=(3, 1), activations=ACTIVATIONS, mode="same", seeds=(0, 1, 2)),
    Space(layers=(2,), activations=("celu",), formulations=("full", "Fx1_Fz1_Fz2"), seeds=(4, 5)),
    Space(
        mode="explicit",
        explicit=(("relu", "celu"), ("tanh",), ("celu", "relu"), ("sigmoid", "elu", "elu")),
        seeds=(0, 1),
    ),
    paper_space(),
]


def test_full_product_count_is_instant():
    assert Space(layers=range(1, 7), activations=ACTIVATIONS).count() == 137_256
    t0 = time.perf_counter()
    huge = Space(layers=range(1, 41), seeds=range(10), formulations=("full", "Fx1_Fz1_Fz2"))
    assert huge.count() == 2 * 10 * sum(7**n for n in range(1, 41))
    assert huge.count_bundles(64) > 0
    assert time.perf_counter() - t0 < 0.1


def test_paper_space():
    space = paper_space()
    assert space.count() == 18
    names = [a.name for a in space]
    assert names[0] == "2x200-relu-relu-Fx1_Fz1_Fz2-s0"
    assert names[-1] == "4x200-celu-celu-celu-celu-Fx2_Fz1_Fz2-s0"
    assert len(set(names)) == 18


def test_mass_limit_space():
    product = Space(layers=(2, 3, 4, 5), activations=MASS_LIMIT_FUNCTIONS)
    same = Space(layers=(2, 3, 4, 5), activations=MASS_LIMIT_FUNCTIONS, mode="same")
    assert product.count() == 25 + 125 + 625 + 3125 == 3900
    assert same.count() == 20
    assert sum(1 for _ in product) == 3900


@pytest.mark.parametrize("space", SMALL_SPACES)
def test_iteration_matches_count_and_is_deterministic(space: Space):
    archs = list(space)
    assert len(archs) == space.count()
    assert len(set(archs)) == len(archs)
    assert archs == list(space)


@pytest.mark.parametrize("space", SMALL_SPACES)
@pytest.mark.parametrize("max_models", [1, 2, 5, 1000])
def test_bundles_cover_space_once(space: Space, max_models: int):
    bundles = space.bundles(max_models)
    assert len(bundles) == space.count_bundles(max_models)
    assert [a for b in bundles for a in b] == list(space)
    for bundle in bundles:
        assert 1 <= len(bundle) <= max_models
        assert len({(a.layers, a.formulation) for a in bundle}) == 1
    # only the last bundle of each (depth, formulation) group may be short
    groups = collections.Counter((b[0].layers, b[0].formulation) for b in bundles)
    short = collections.Counter(
        (b[0].layers, b[0].formulation) for b in bundles if len(b) < max_models
    )
    assert all(short[g] <= 1 for g in groups)
    assert space.bundles(max_models) == bundles


def test_product_order_and_explicit_depth_groups():
    space = Space(layers=(2,), activations=("relu", "tanh"), seeds=(0, 1))
    assert [a.activations for a in space][::2] == [
        ("relu", "relu"),
        ("relu", "tanh"),
        ("tanh", "relu"),
        ("tanh", "tanh"),
    ]
    assert [a.seed for a in space][:2] == [0, 1]
    explicit = SMALL_SPACES[3]
    assert explicit.depths == (2, 1, 3)
    assert [b[0].layers for b in explicit.bundles(10)] == [2, 1, 3]


def test_architecture():
    arch = Architecture(["relu", "celu", "relu"], 200, "Fx1_Fz1_Fz2", 0)
    assert arch.activations == ("relu", "celu", "relu")
    assert arch.layers == 3
    assert arch.name == "3x200-relu-celu-relu-Fx1_Fz1_Fz2-s0"


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"layers": (2,), "activations": ("relu", "gelu")}, "unknown activation 'gelu'"),
        ({"layers": (2,), "mode": "all"}, "unknown space mode"),
        ({"layers": ()}, "layers must not be empty"),
        ({"layers": (0,)}, "layer count"),
        ({"layers": (2, 2)}, "duplicates"),
        ({"layers": (2,), "explicit": (("relu",),)}, "mode='explicit'"),
        ({"mode": "explicit"}, "explicit combinations must not be empty"),
        ({"mode": "explicit", "explicit": (("swish",),)}, "unknown activation"),
        ({"layers": (2,), "formulations": ("a-b",)}, "formulation"),
        ({"layers": (2,), "seeds": (-1,)}, "seed"),
        ({"layers": (2,), "width": 0}, "width"),
    ],
)
def test_invalid_spaces(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Space(**kwargs)


def test_invalid_bundle_size_and_architecture():
    with pytest.raises(ValueError, match="max_models"):
        paper_space().bundles(0)
    with pytest.raises(ValueError, match="max_models"):
        paper_space().count_bundles(0)
    with pytest.raises(ValueError, match="at least one hidden layer"):
        Architecture((), 200, "full", 0)
    with pytest.raises(ValueError, match="unknown activation"):
        Architecture(("ReLU",), 200, "full", 0)
