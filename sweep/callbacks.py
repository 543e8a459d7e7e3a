"""Hydra callbacks that keep the sweep's results table up to date as jobs finish."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hydra.core.utils import JobReturn
from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from .jobs import JobStore, consolidate

__all__ = ["ResultsCallback"]


def _root(config: DictConfig) -> Path:
    return Path(config.results_root) / config.name


class ResultsCallback(Callback):
    """``on_job_end``: fold the finished job into ``results/<name>/results.parquet``;
    ``on_multirun_end``: a last consolidation and a one-line summary."""

    def on_job_end(self, config: DictConfig, job_return: JobReturn, **kwargs: Any) -> None:
        consolidate(_root(config))

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        root = _root(config)
        table = consolidate(root)
        failed = JobStore(root).failed_keys()
        print(f"results: {len(table)} model rows in {root / 'results.parquet'}"
              + (f"; {len(failed)} failed job(s): see {root}/jobs/<key>/error.json" if failed else ""))


