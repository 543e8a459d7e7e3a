"""``cdpr sweep``: count the jobs, then hand the command line to the Hydra application.

With the basic sweeper (and any launcher: basic, joblib, submitit_local, submitit_slurm)
``-m`` runs one job per bundle of the space: ``bundle=range(0, B)`` is added unless the
command line sets ``bundle`` itself. With ``hydra/sweeper=cdpr_optuna`` (on the command line or
in the experiment's defaults, e.g. ``experiment=smoke_optuna``) each trial is one architecture
drawn into ``arch.*``.
"""

from __future__ import annotations

import sys

from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf, open_dict

from solvers.robot import CONF_DIR

__all__ = ["launch", "plan"]


#: Hydra flags followed by a value (``--info`` only by one of its words)
_FLAG_VALUES = {"--cfg", "-c", "--package", "-p", "--config-path", "-cp", "--config-name", "-cn",
                "--config-dir", "-cd", "--experimental-rerun"}
_INFO_WORDS = {"all", "config", "defaults", "defaults-tree", "plugins", "searchpath"}


def _overrides_only(args: list[str]) -> list[str]:
    """The config overrides of a command line: without Hydra's flags and their values."""
    out, skip = [], False
    for i, arg in enumerate(args):
        if skip:
            skip = False
        elif arg.startswith("-"):
            skip = arg in _FLAG_VALUES or (arg == "--info" and i + 1 < len(args) and args[i + 1] in _INFO_WORDS)
        else:
            out.append(arg)
    return out


def _compose(overrides: list[str]):
    """The config of a sweep command line with its Hydra node, without ``bundle`` and without
    the values being swept (``model.lr=0.003,-1`` cannot be composed: one job at a time)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from . import optuna_sweeper  # noqa: F401  (registers hydra/sweeper=cdpr_optuna)
    from .config import register

    register()
    parser = OverridesParser.create()
    keep = [o for o in _overrides_only(overrides) if not o.startswith("bundle=")
            and (o.startswith("hydra/sweeper=") or not o.startswith(("hydra/", "hydra.", "+hydra")))
            and not parser.parse_override(o).is_sweep_override()]
    with initialize_config_dir(config_dir=str(CONF_DIR)):
        return compose(config_name="config", overrides=keep, return_hydra_config=True)


def _is_optuna(cfg) -> bool:
    """Whether the sweeper (from the command line or the experiment's defaults) is an Optuna one."""
    return "optuna" in str(OmegaConf.select(cfg, "hydra.sweeper._target_", default="")).lower()


def plan(overrides: list[str], cfg=None) -> tuple[str, int, int, int]:
    """``(name, architectures, jobs, bundle_size)`` of a sweep command line (or of its composed ``cfg``)."""
    from .app import bundle_count

    cfg = (_compose(overrides) if cfg is None else cfg).copy()
    with open_dict(cfg):
        del cfg["hydra"]
    obj = OmegaConf.to_object(cfg)
    n_arch, n_jobs = bundle_count(obj)
    return obj.name, n_arch, n_jobs, obj.bundle_size


def launch(overrides: list[str]) -> int:
    """Run ``cdpr sweep OVERRIDES``; returns an exit code."""
    multirun = any(o in ("-m", "--multirun") for o in overrides)
    shown = [o for o in overrides if o in ("--cfg", "-c", "--info", "-i", "--shell-completion", "-sc")]
    if multirun and shown:
        print(f"cdpr sweep: error: {shown[0]} shows the config of one job; drop -m to use it", file=sys.stderr)
        return 2
    args = list(overrides)
    cfg = _compose(overrides) if multirun else None
    if multirun and not _is_optuna(cfg):  # the experiment's defaults may select the sweeper
        name, n_arch, n_jobs, size = plan(overrides, cfg)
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
