"""MLP inference in numpy from exported ``.npz`` artifacts (no torch: this runs at solve time).

Artifact format ``cdpr-mlp/1`` (``np.savez``, loadable with ``allow_pickle=False``):

- ``format``: 0-d unicode, ``"cdpr-mlp/1"``
- ``activations``: (depth,) unicode, one canonical name per hidden layer
- ``W0, b0, ..., W{depth}, b{depth}``: float32 ``W`` (fan_in, fan_out), ``b`` (fan_out,), input
  layer first; the output layer has no activation
- ``x_mean, x_std`` (n_in,), ``y_mean, y_std`` (n_out,): float64 standardization, the network
  maps ``(x - x_mean) / x_std`` to ``(y - y_mean) / y_std``
- ``meta``: 0-d unicode JSON object written by the trainer (formulation, variable names
  ``inputs``/``outputs``, training config, ...)
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from pathlib import Path
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "FORMAT",
    "ACTIVATIONS",
    "MLP",
    "Predictor",
    "load_predictor",
    "sha256_file",
]

FORMAT = "cdpr-mlp/1"

Layers = Sequence[tuple[np.ndarray, np.ndarray]]


def _elu(x: np.ndarray) -> np.ndarray:
    # alpha = 1, so ELU and CELU coincide: max(0, x) + min(0, exp(x) - 1).
    return np.where(x > 0.0, x, np.expm1(np.minimum(x, 0.0)))


def _softplus(x: np.ndarray) -> np.ndarray:
    # beta = 1, threshold = 20 as torch: identity above the threshold, log(1 + e^x) below.
    return np.where(x > 20.0, x, np.logaddexp(0.0, x))


def _sigmoid(x: np.ndarray) -> np.ndarray:
    # exp(-log(1 + e^-x)): no overflow, relative accuracy kept in both tails.
    return np.exp(-np.logaddexp(0.0, -x))


# The canonical activations of sweep.models, with the same (torch default) parameters.
ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "relu": lambda x: np.maximum(x, 0.0),
    "leaky_relu": lambda x: np.where(x >= 0.0, x, 0.01 * x),
    "celu": _elu,
    "elu": _elu,
    "softplus": _softplus,
    "tanh": np.tanh,
    "sigmoid": _sigmoid,
}


def _check_network(layers: Layers, activations: Sequence[str], x_mean: np.ndarray, y_mean: np.ndarray) -> None:
    """ValueError unless the layer shapes chain from n_in to n_out with one activation per hidden layer."""
    unknown = [a for a in activations if a not in ACTIVATIONS]
    if unknown:
        raise ValueError(f"unknown activation(s) {unknown}; valid names: {', '.join(ACTIVATIONS)}")
    if len(layers) != len(activations) + 1:
        raise ValueError(f"{len(layers)} layers for {len(activations)} hidden activations")
    fan_in = x_mean.shape[0]
    for i, (w, b) in enumerate(layers):
        if w.ndim != 2 or w.shape[0] != fan_in or b.shape != (w.shape[1],):
            raise ValueError(f"layer {i}: W {w.shape}, b {b.shape} do not follow fan_in {fan_in}")
        fan_in = w.shape[1]
    if fan_in != y_mean.shape[0]:
        raise ValueError(f"output layer has {fan_in} outputs, normalization has {y_mean.shape[0]}")


@dataclass(frozen=True, eq=False)
class MLP:
    """An MLP and its standardization: ``layers`` ((W (fan_in, fan_out), b (fan_out,)), ...),
    input layer first, one activation per hidden layer (the output layer has none); the
    network maps ``(x - x_mean) / x_std`` (n_in,) to ``(y - y_mean) / y_std`` (n_out,)."""

    layers: Layers
    activations: tuple[str, ...]
    x_mean: np.ndarray
    x_std: np.ndarray
    y_mean: np.ndarray
    y_std: np.ndarray

    @property
    def n_in(self) -> int:
        return self.x_mean.shape[0]

    @property
    def n_out(self) -> int:
        return self.y_mean.shape[0]

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Unstandardized float64 predictions (K, n_out) for inputs ``X`` (K, n_in), in the data's units."""
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != self.n_in:
            raise ValueError(f"X must have shape (K, {self.n_in}), got {X.shape}")
        h = (X - self.x_mean) / self.x_std
        for (w, b), name in zip(self.layers, self.activations):
            h = ACTIVATIONS[name](h @ w + b)
        w, b = self.layers[-1]
        return (h @ w + b) * self.y_std + self.y_mean

    def artifact_arrays(self, meta: dict[str, Any]) -> dict[str, np.ndarray]:
        """The named arrays of a ``cdpr-mlp/1`` artifact (for ``np.savez(file, **arrays)``)."""
        x_mean, x_std, y_mean, y_std = (np.asarray(a, dtype=np.float64)
                                        for a in (self.x_mean, self.x_std, self.y_mean, self.y_std))
        _check_network(self.layers, self.activations, x_mean, y_mean)
        arrays = {
            "format": np.array(FORMAT),
            "activations": np.array(list(self.activations), dtype=np.str_),
            "x_mean": x_mean,
            "x_std": x_std,
            "y_mean": y_mean,
            "y_std": y_std,
            "meta": np.array(json.dumps(meta, sort_keys=True)),
        }
        for i, (w, b) in enumerate(self.layers):
            arrays[f"W{i}"] = np.asarray(w, dtype=np.float32)
            arrays[f"b{i}"] = np.asarray(b, dtype=np.float32)
        return arrays


@dataclass(frozen=True, eq=False)
class Predictor(MLP):
    """A loaded artifact: its MLP (float64, read-only arrays), the trainer's ``meta`` and the
    file's ``sha256``. ``predict`` maps (K, n_in) inputs to (K, n_out) outputs."""

    meta: dict[str, Any]
    sha256: str

    @property
    def inputs(self) -> tuple[str, ...] | None:
        """Input variable names from ``meta["inputs"]``, if the trainer recorded them."""
        names = self.meta.get("inputs")
        return None if names is None else tuple(names)

    @property
    def outputs(self) -> tuple[str, ...] | None:
        """Output variable names from ``meta["outputs"]``, if the trainer recorded them."""
        names = self.meta.get("outputs")
        return None if names is None else tuple(names)


def _float64_readonly(a: np.ndarray) -> np.ndarray:
    a = a.astype(np.float64)
    a.setflags(write=False)
    return a


def load_predictor(path: str | os.PathLike[str], sha256: str | None = None) -> Predictor:
    """Load a ``cdpr-mlp/1`` artifact; ValueError if its sha256 differs from ``sha256`` (hex) or it is malformed."""
    data = Path(path).read_bytes()
    digest = hashlib.sha256(data).hexdigest()
    if sha256 is not None and digest != sha256.lower():
        raise ValueError(f"sha256 mismatch for {os.fspath(path)}: expected {sha256}, file has {digest}")
    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        if "format" not in z.files or str(z["format"]) != FORMAT:
            raise ValueError(f"{os.fspath(path)} is not a {FORMAT} artifact")
        try:
            activations = tuple(str(a) for a in z["activations"])
            layers = tuple(
                (_float64_readonly(z[f"W{i}"]), _float64_readonly(z[f"b{i}"])) for i in range(len(activations) + 1)
            )
            x_mean, x_std, y_mean, y_std = (_float64_readonly(z[k]) for k in ("x_mean", "x_std", "y_mean", "y_std"))
            meta = json.loads(str(z["meta"]))
        except KeyError as missing:
            raise ValueError(f"{os.fspath(path)} lacks {missing}") from None
    _check_network(layers, activations, x_mean, y_mean)
    predictor = Predictor(layers, activations, x_mean, x_std, y_mean, y_std, meta, digest)
    for names, n, what in ((predictor.inputs, predictor.n_in, "inputs"), (predictor.outputs, predictor.n_out, "outputs")):
        if names is not None and len(names) != n:
            raise ValueError(f"meta[{what!r}] names {len(names)} variables, the network has {n}")
    return predictor


def sha256_file(path: str | os.PathLike[str]) -> str:
    """Hex sha256 of the file's bytes."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()
