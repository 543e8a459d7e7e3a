"""Training engine (sweep.models, sweep.train) and numpy inference (solvers.predictors)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch
from torch import nn

from solvers import predictors
from solvers.predictors import load_predictor, sha256_file
from sweep.models import ACTIVATIONS, MLPSpec, StackedMLP, activation
from sweep.train import TrainConfig, shuffle_generator, train_many, save_artifact

# The activations as the brief states them, written out independently of sweep.models.
TORCH_ACTIVATIONS = {
    "relu": nn.ReLU,
    "leaky_relu": lambda: nn.LeakyReLU(negative_slope=0.01),
    "celu": lambda: nn.CELU(alpha=1.0),
    "elu": lambda: nn.ELU(alpha=1.0),
    "softplus": lambda: nn.Softplus(beta=1.0, threshold=20.0),
    "tanh": nn.Tanh,
    "sigmoid": nn.Sigmoid,
}

N_IN, N_OUT, WIDTH = 3, 2, 16
SPECS = [
    MLPSpec(N_IN, N_OUT, WIDTH, activations=("relu", "tanh")),
    MLPSpec(N_IN, N_OUT, WIDTH, activations=("leaky_relu", "celu")),
    MLPSpec(N_IN, N_OUT, WIDTH, activations=("elu", "softplus")),
    MLPSpec(N_IN, N_OUT, WIDTH, activations=("sigmoid", "relu")),
    MLPSpec(N_IN, N_OUT, WIDTH, activations=("celu", "leaky_relu", "tanh")),
]
SEEDS = [0, 1, 2, 3, 0]
CFG = TrainConfig(epochs=3, batch_size=32, lr=1e-3)


def smooth_data(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) inputs in physical-ish scales -> (n, 2) sine mixes."""
    rng = np.random.default_rng(seed)
    X = rng.uniform([-2.0, 0.0, 5.0], [2.0, 10.0, 6.0], size=(n, N_IN))
    Y = np.c_[np.sin(X[:, 0]) + 0.3 * np.cos(X[:, 1]), 100.0 * np.sin(X[:, 0] + X[:, 2]) * np.cos(0.2 * X[:, 1])]
    return X, Y


def reference_mlp(spec: MLPSpec, seed: int) -> nn.Sequential:
    """The plain torch model, initialized as nn.Linear does after torch.manual_seed(seed)."""
    torch.manual_seed(seed)
    sizes = [spec.n_in] + [spec.width] * len(spec.activations)
    layers: list[nn.Module] = []
    for fan_in, fan_out, name in zip(sizes[:-1], sizes[1:], spec.activations):
        layers += [nn.Linear(fan_in, fan_out), TORCH_ACTIVATIONS[name]()]
    return nn.Sequential(*layers, nn.Linear(spec.width, spec.n_out))


def linear_layers(mlp: nn.Sequential) -> list[tuple[np.ndarray, np.ndarray]]:
    return [(m.weight.detach().T.numpy(), m.bias.detach().numpy()) for m in mlp if isinstance(m, nn.Linear)]


def reference_train(spec: MLPSpec, seed: int, X: np.ndarray, Y: np.ndarray, cfg: TrainConfig):
    """One model, one Adam, nn.MSELoss per output variable summed; returns (layers, curve)."""
    x_std, y_std = X.std(0), Y.std(0)
    Xs = torch.tensor((X - X.mean(0)) / np.where(x_std > 0, x_std, 1.0), dtype=torch.float32)
    Ys = torch.tensor((Y - Y.mean(0)) / np.where(y_std > 0, y_std, 1.0), dtype=torch.float32)
    mlp = reference_mlp(spec, seed)
    opt = torch.optim.Adam(mlp.parameters(), lr=cfg.lr)
    mse = nn.MSELoss()
    gen = shuffle_generator(seed)
    curve = []
    for _ in range(cfg.epochs):
        perm = torch.randperm(len(X), generator=gen)
        batch_losses = []
        for lo in range(0, len(X), cfg.batch_size):
            idx = perm[lo : lo + cfg.batch_size]
            pred = mlp(Xs[idx])
            loss = sum(mse(pred[:, k], Ys[idx, k]) for k in range(Y.shape[1]))
            opt.zero_grad()
            loss.backward()
            opt.step()
            batch_losses.append(loss.item())
        curve.append(float(np.mean(batch_losses)))
    return linear_layers(mlp), curve


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    """These models are tiny: one thread is faster, and immune to OpenMP stalls on a busy CPU."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def data() -> tuple[np.ndarray, np.ndarray]:
    return smooth_data(150)  # 150 = 4 full batches of 32 + one of 22


@pytest.fixture(scope="module")
def trained(data):
    return train_many(SPECS, SEEDS, *data, CFG, progress=False)


def test_activation_registry():
    assert ACTIVATIONS == ("relu", "leaky_relu", "celu", "elu", "softplus", "tanh", "sigmoid")
    assert set(predictors.ACTIVATIONS) == set(ACTIVATIONS)
    for name in ACTIVATIONS:
        assert repr(activation(name)) == repr(TORCH_ACTIVATIONS[name]())
    with pytest.raises(ValueError, match="expected one of relu, leaky_relu"):
        activation("ReLU")
    with pytest.raises(ValueError, match="unknown activation 'lrelu'"):
        MLPSpec(4, 6, activations=("relu", "lrelu"))


def test_numpy_activations_match_torch():
    x = np.concatenate([np.linspace(-60.0, 60.0, 4801), [-1e4, -745.0, -700.0, -20.0, 20.0, 700.0, 1e4, 0.0]])
    for name in ACTIVATIONS:
        with np.errstate(over="raise", invalid="raise", divide="raise"):
            got = predictors.ACTIVATIONS[name](x)
        want = TORCH_ACTIVATIONS[name]()(torch.tensor(x, dtype=torch.float64)).numpy()
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-300, err_msg=name)


def test_initial_weights_are_nn_linear_and_leave_rng_alone():
    torch.manual_seed(123)
    expected_next = torch.rand(3)
    torch.manual_seed(123)
    stack = StackedMLP(SPECS[:4], SEEDS[:4])
    assert torch.equal(torch.rand(3), expected_next)
    for j, (spec, seed) in enumerate(zip(SPECS[:4], SEEDS[:4])):
        for (w, b), (w_ref, b_ref) in zip(stack.model_layers(j), linear_layers(reference_mlp(spec, seed))):
            np.testing.assert_array_equal(w, w_ref)
            np.testing.assert_array_equal(b, b_ref)


def test_stacked_forward_matches_each_model():
    stack = StackedMLP(SPECS[:4], SEEDS[:4])
    x = torch.randn(4, 7, N_IN)
    out = stack(x)
    for j, (spec, seed) in enumerate(zip(SPECS[:4], SEEDS[:4])):
        torch.testing.assert_close(out[j], reference_mlp(spec, seed)(x[j]))


def test_batched_training_equals_one_by_one(data, trained):
    for model, spec, seed in zip(trained, SPECS, SEEDS):
        layers, curve = reference_train(spec, seed, *data, CFG)
        assert model.spec == spec and model.seed == seed
        for (w, b), (w_ref, b_ref) in zip(model.net.layers, layers, strict=True):
            np.testing.assert_allclose(w, w_ref, rtol=1e-4, atol=1e-5)
            np.testing.assert_allclose(b, b_ref, rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(model.curve, curve, rtol=1e-5)
        assert model.final_loss == model.curve[-1] and len(model.curve) == CFG.epochs


def test_training_is_deterministic(data, trained):
    again = train_many(SPECS, SEEDS, *data, CFG, progress=False)
    for a, b in zip(trained, again):
        assert a.curve == b.curve
        for (wa, ba), (wb, bb) in zip(a.net.layers, b.net.layers):
            np.testing.assert_array_equal(wa, wb)
            np.testing.assert_array_equal(ba, bb)


def test_training_reduces_loss_and_reports_every_epoch():
    X, Y = smooth_data(256, seed=1)
    X = np.c_[X, np.full(len(X), 3.0)]  # a constant input column
    Y = np.c_[Y, np.full(len(Y), -7.0)]  # and a constant output column
    specs = [MLPSpec(4, 3, 32, activations=("tanh", "tanh")), MLPSpec(4, 3, 32, activations=("celu",))]
    cfg = TrainConfig(epochs=120, batch_size=32, lr=3e-3)
    calls: list[tuple] = []
    models = train_many(specs, [5, 6], X, Y, cfg, on_epoch=lambda *a: calls.append(a), progress=False)
    assert len(calls) == len(specs) * cfg.epochs
    for model_index, epoch, loss, per_var, lr, elapsed in calls:
        assert models[model_index].curve[epoch] == loss
        assert loss == pytest.approx(sum(per_var), rel=1e-6) and len(per_var) == 3
        assert lr == cfg.lr and elapsed > 0
    for model in models:
        assert np.isfinite(model.curve).all()
        assert model.final_loss < 0.1 * model.curve[0]
        pred = model.predict(X)
        np.testing.assert_allclose(pred[:, 2], -7.0, atol=0.05)
        assert np.sqrt(np.mean((pred[:, 1] - Y[:, 1]) ** 2)) < 0.3 * Y[:, 1].std()


def test_artifact_round_trip_and_torch_agreement(tmp_path, data, trained):
    X = data[0]
    meta = {"formulation": "test", "inputs": ["a", "b", "c"], "outputs": ["u", "v"], "config": {"epochs": 3}}
    for m, model in enumerate(trained):
        path = tmp_path / "models" / f"m{m}.npz"
        digest = save_artifact(path, model, meta)
        assert digest == sha256_file(path) and sorted(p.name for p in path.parent.iterdir()) == [f"m{i}.npz" for i in range(m + 1)]
        pred = load_predictor(path, sha256=digest)
        assert pred.meta == meta and pred.inputs == ("a", "b", "c") and pred.outputs == ("u", "v")
        assert pred.activations == model.spec.activations and pred.sha256 == digest
        got = pred.predict(X)
        assert got.dtype == np.float64 and got.shape == (len(X), N_OUT)
        np.testing.assert_array_equal(got, model.predict(X))

        mlp = reference_mlp(model.spec, 0)
        with torch.no_grad():
            for lin, (w, b) in zip([l for l in mlp if isinstance(l, nn.Linear)], model.net.layers):
                lin.weight.copy_(torch.from_numpy(w.T))
                lin.bias.copy_(torch.from_numpy(b))
            xs = torch.tensor((X - model.net.x_mean) / model.net.x_std, dtype=torch.float32)
            want = mlp(xs).double().numpy()
        np.testing.assert_allclose((got - model.net.y_mean) / model.net.y_std, want, rtol=1e-5, atol=1e-5)


def test_hash_mismatch_is_refused(tmp_path, trained):
    path = tmp_path / "m.npz"
    digest = save_artifact(path, trained[0], {})
    wrong = ("0" if digest[0] != "0" else "1") + digest[1:]
    with pytest.raises(ValueError, match="sha256 mismatch"):
        load_predictor(path, sha256=wrong)
    assert load_predictor(path, sha256=digest.upper()).meta == {}


def test_predictors_import_without_torch():
    code = "import sys, solvers.predictors; sys.exit(any(m in sys.modules for m in ('torch', 'hydra', 'sweep')))"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
