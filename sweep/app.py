"""The Hydra application behind ``cdpr sweep``: one job trains and scores a bundle of MLPs.

A job's identity (its key) is the hash of what determines its output: the dataset and
verification specs, the model settings, the Newton settings and the bundle's architectures.
Done jobs are never rerun; a killed sweep relaunched with the same command finishes the rest.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf

from solvers.problem import input_names, unknown_names
from solvers.robot import CONF_DIR, load_robot

from . import optuna_sweeper  # noqa: F401  (registers hydra/sweeper=cdpr_optuna)
from .config import SweepConfig, register
from .data import Dataset, generate
from .jobs import JobStore, atomic_write_bytes, atomic_write_json, job_key
from .mcaplog import McapLog
from .score import score_mass_limit, score_prediction
from .space import Architecture

__all__ = ["architectures", "job_identity", "run_job", "task", "bundle_count"]

register()


def _as_config(cfg: DictConfig) -> SweepConfig:
    return OmegaConf.to_object(cfg) if isinstance(cfg, DictConfig) else cfg


def architectures(cfg: SweepConfig) -> tuple[Architecture, ...]:
    """The architectures job ``cfg`` trains: bundle ``cfg.bundle`` of the space, or ``cfg.arch``."""
    if cfg.bundle < 0:
        return (cfg.arch.build(cfg.model.width),)
    bundles = cfg.space.build(cfg.model.width).bundles(cfg.bundle_size)
    if cfg.bundle >= len(bundles):
        raise ValueError(f"bundle {cfg.bundle} does not exist: the space has {len(bundles)} bundles")
    return bundles[cfg.bundle]


def bundle_count(cfg: SweepConfig) -> tuple[int, int]:
    """(number of architectures, number of bundle jobs) of a sweep config."""
    space = cfg.space.build(cfg.model.width)
    return space.count(), space.count_bundles(cfg.bundle_size)


def job_identity(cfg: SweepConfig, archs: tuple[Architecture, ...]) -> dict[str, Any]:
    """Everything that determines a job's output (its key is the hash of this)."""
    return {
        "dataset": dataclasses.asdict(cfg.dataset),
        "verify": dataclasses.asdict(cfg.verify),
        "model": dataclasses.asdict(cfg.model),
        "newton": dataclasses.asdict(cfg.newton),
        "architectures": [dataclasses.asdict(a) for a in archs],
    }


def _robot(ds: Dataset):
    spec = ds.spec
    return load_robot(spec.robot, spec.cable, d=spec.d)


def _train_and_score(job_dir: Path, key: str, cfg: SweepConfig, archs: tuple[Architecture, ...],
                     train_set: Dataset, verify_set: Dataset) -> list[dict[str, Any]]:
    import torch

    from .models import MLPSpec
    from .train import TrainConfig, save_artifact, train_many

    if cfg.torch_threads:
        torch.set_num_threads(cfg.torch_threads)
    robot = _robot(train_set)
    problem = train_set.spec.problem
    tcfg = TrainConfig(epochs=cfg.model.epochs, batch_size=cfg.model.batch_size, lr=cfg.model.lr,
                       device=cfg.model.device)
    vf = verify_set.frame
    if problem == "mass_limit":  # X = [d, x_min], Y = [M_l]: scored by score_mass_limit
        Xv, Uv = verify_set.arrays()[:2]
    else:
        Xv = vf[input_names(robot, problem)].to_numpy(dtype=float)
        Uv = vf[unknown_names(robot, problem)].to_numpy(dtype=float)
    rows: list[dict[str, Any]] = []
    converged, iterations, names = [], [], []
    with McapLog(job_dir / "train.mcap") as log:
        for formulation in sorted({a.formulation for a in archs}):
            group = [a for a in archs if a.formulation == formulation]
            X, Y, in_names, out_names = train_set.arrays(formulation)
            specs = [MLPSpec(n_in=X.shape[1], n_out=Y.shape[1], width=a.width, activations=a.activations)
                     for a in group]

            def on_epoch(m, epoch, loss, per_var, lr, elapsed, group=group, out_names=out_names):
                log.write("/train/epoch", {"job_key": key, "model_id": group[m].name, "epoch": epoch,
                                           "loss": loss, "loss_per_variable": dict(zip(out_names, per_var)),
                                           "lr": lr, "elapsed_s": elapsed})

            models = train_many(specs, [a.seed for a in group], X, Y, tcfg, on_epoch=on_epoch)
            for arch, model in zip(group, models):
                meta = {"problem": problem, "robot": robot.name, "cable": robot.cable.name, "d": train_set.spec.d,
                        "formulation": formulation, "inputs": in_names, "outputs": out_names,
                        "architecture": dataclasses.asdict(arch), "dataset": train_set.id, "job_key": key}
                rel = Path("jobs") / key / "models" / f"{arch.name}.npz"
                sha = save_artifact(job_dir / "models" / f"{arch.name}.npz", model, meta)
                t0 = time.perf_counter()
                pred = model.predict(Xv)
                predict_s = time.perf_counter() - t0
                if problem == "mass_limit":
                    metrics, outcomes = score_mass_limit(robot, vf, pred, predict_s, cfg.newton.options())
                else:
                    metrics, _, outcomes = score_prediction(robot, problem, formulation, Xv, Uv, pred, predict_s,
                                                            cfg.newton.options())
                log.write("/score/model", {"model_id": arch.name, "dataset_id": verify_set.id,
                                           "metrics": _nest(metrics), "newton_success": metrics["newton_success"],
                                           "mean_iter": metrics["mean_iter"], "max_iter": metrics["max_iter"],
                                           "predict_us": metrics["predict_us"]})
                rows.append({
                    "model_id": arch.name, "problem": problem, "robot": robot.name, "cable": robot.cable.name,
                    "formulation": formulation, "layers": arch.layers, "activations": "-".join(arch.activations),
                    **{f"activation_{i + 1}": a for i, a in enumerate(arch.activations)},
                    "width": arch.width, "epochs": cfg.model.epochs, "batch_size": cfg.model.batch_size,
                    "lr": cfg.model.lr, "seed": arch.seed, "train_s": model.train_s, "final_loss": model.final_loss,
                    **metrics, "dataset": train_set.id, "verify": verify_set.id, "artifact": str(rel),
                    "sha256": sha,
                })
                converged.append(outcomes.converged)
                iterations.append(outcomes.iterations)
                names.append(arch.name)
    _save_outcomes(job_dir / "outcomes.npz", names, converged, iterations)
    return rows


def _nest(metrics: dict[str, float]) -> dict[str, dict[str, float]]:
    """``{"mae_L0_1": v, ...}`` -> ``{"L0_1": {"mae": v, ...}, ...}`` for the MCAP schema."""
    out: dict[str, dict[str, float]] = {}
    for name, value in metrics.items():
        kind, sep, var = name.partition("_")
        if sep and kind in ("mae", "max", "mape", "maxape"):
            out.setdefault(var, {})[kind] = value
    return out


def _save_outcomes(path: Path, names: list[str], converged: list, iterations: list) -> None:
    import io

    buf = io.BytesIO()
    np.savez(buf, names=np.array(names), converged=np.array(converged, dtype=bool),
             iterations=np.array(iterations, dtype=np.int32))
    atomic_write_bytes(path, buf.getvalue())


#: Seconds between checks while another process holds a job's claim (see :func:`run_job`).
BUSY_POLL_S = 2.0


class JobFailed(RuntimeError):
    """A job whose function raised; its error is recorded in ``jobs/<key>/error.json``."""


def record_failure(cfg: DictConfig, exc: BaseException) -> Path:
    """Record a job that failed before it had a key (e.g. a bad config value) under
    ``results/<name>/failed/<hash of its overrides>.json``."""
    import traceback

    from hydra.core.hydra_config import HydraConfig

    overrides = list(HydraConfig.get().overrides.task) if HydraConfig.initialized() else []
    path = Path(cfg.results_root) / cfg.name / "failed" / f"{job_key({'overrides': overrides})}.json"
    atomic_write_json(path, {"overrides": overrides, "type": type(exc).__name__, "message": str(exc),
                             "traceback": traceback.format_exc()})
    return path


def run_job(cfg: SweepConfig, progress: bool = False) -> dict[str, Any]:
    """Run (or reuse) the job of ``cfg``; returns ``{"key", "status", "rows", "objective"}``."""
    archs = architectures(cfg)
    train_set = generate(cfg.dataset, root=Path(cfg.results_root) / "datasets", progress=progress)
    verify_set = generate(cfg.verify, root=Path(cfg.results_root) / "datasets", progress=progress)
    identity = job_identity(cfg, archs)
    key = job_key(identity)
    store = JobStore(Path(cfg.results_root) / cfg.name)

    def attempt():
        return store.run(key, identity, lambda d: _train_and_score(d, key, cfg, archs, train_set, verify_set),
                         raise_errors=False)

    result = attempt()
    if result.status == "busy":
        # Another live process runs this very job: two concurrent Optuna trials drew the same
        # architecture, or a task of an earlier launch of the sweep still runs. Wait for it and
        # reuse its result (or take the job over once its claim is released or stale).
        print(f"job {key}: running in another process ({store.job_dir(key) / JobStore.CLAIM}); waiting",
              flush=True)
        while result.status == "busy":
            time.sleep(BUSY_POLL_S)
            result = attempt()
    if result.status == "failed":
        raise JobFailed(f"job {key} failed: {result.error['type']}: {result.error['message']}")
    rows = result.metrics or []
    values = [r.get(cfg.objective) for r in rows if r.get(cfg.objective) is not None]
    return {"key": key, "status": result.status, "rows": rows,
            "objective": float(np.mean(values)) if values else float("nan")}


#: the config-selected targets Hydra may instantiate: our callbacks and sweeper, the launcher
#: and sweeper plugins, Optuna's samplers
TRUSTED_TARGETS = ["sweep.*", "hydra_plugins.*", "hydra._internal.core_plugins.*", "optuna.samplers.*"]


@hydra.main(config_path=str(CONF_DIR), config_name="config", execution_whitelist=TRUSTED_TARGETS)
def task(cfg: DictConfig) -> float:
    """One Hydra job; returns the objective for the Optuna sweeper."""
    try:
        out = run_job(_as_config(cfg))
    except JobFailed:
        raise
    except Exception as exc:
        record_failure(cfg, exc)
        raise
    print(f"job {out['key']}: {out['status']}, {len(out['rows'])} models, {cfg.objective} = {out['objective']:.4g}")
    return out["objective"]


if __name__ == "__main__":
    sys.exit(task())
