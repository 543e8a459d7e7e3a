"""``cdpr sweep``: count the jobs, then hand the command line to the Hydra application.

With the basic sweeper (and any launcher: basic, joblib, submitit_local, submitit_slurm)
``-m`` runs one job per bundle of the space: ``bundle=range(0, B)`` is added unless the
command line sets ``bundle`` itself. With ``hydra/sweeper=cdpr_optuna`` each trial is one
architecture drawn into ``arch.*``.
"""

from __future__ import annotations

import sys

from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from solvers.robot import CONF_DIR

__all__ = ["launch", "plan"]


def _config_overrides(overrides: list[str]) -> list[str]:
    """The overrides that change the job config (not Hydra's own groups or flags)."""
    return [o for o in overrides if not o.startswith(("-", "hydra/", "hydra.", "+hydra"))]


def plan(overrides: list[str]) -> tuple[str, int, int, int]:
    """``(name, architectures, jobs, bundle_size)`` of a sweep command line."""
    from .app import bundle_count
    from .config import register

    register()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        cfg = compose(config_name="config", overrides=[o for o in _config_overrides(overrides) if not o.startswith("bundle=")])
    obj = OmegaConf.to_object(cfg)
    n_arch, n_jobs = bundle_count(obj)
    return obj.name, n_arch, n_jobs, obj.bundle_size


def launch(overrides: list[str]) -> int:
    """Run ``cdpr sweep OVERRIDES``; returns an exit code."""
    multirun = any(o in ("-m", "--multirun") for o in overrides)
    optuna = any(o.startswith("hydra/sweeper=") and "optuna" in o for o in overrides)
    args = list(overrides)
    if multirun and not optuna:
        name, n_arch, n_jobs, size = plan(overrides)
        print(f"sweep {name}: {n_arch} architectures in {n_jobs} jobs (bundles of <= {size} models)", flush=True)
        if not any(o.startswith("bundle=") for o in overrides):
            args.append(f"bundle=range(0,{n_jobs})")
    from .app import task

    sys.argv = ["cdpr sweep", *args]
    try:
        task()
    except SystemExit as exc:  # hydra exits on config errors with a message already printed
        return int(exc.code or 0)
    return 0
