"""``hydra/sweeper=cdpr_optuna``: Hydra's Optuna sweeper with storages given as strings.

Registered with Hydra through the ``hydra.plugins`` entry point (pyproject.toml).

``storage`` accepts what Optuna's own sweeper passes through (None, or an SQLAlchemy URL such
as ``postgresql+psycopg2://...``) and ``journal:PATH``: Optuna's JournalFileBackend on a file,
which is NFS-safe and the embedded default (``results/<name>/optuna.journal``). SQLite URLs
get a 60 s connect timeout (several workers on one file otherwise fail with "database is
locked"). The study is created by the sweeper before any worker starts.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore
from hydra_plugins.hydra_optuna_sweeper.config import OptunaSweeperConf
from hydra_plugins.hydra_optuna_sweeper.optuna_sweeper import OptunaSweeper

__all__ = ["make_storage", "CdprOptunaSweeper", "CdprOptunaSweeperConf"]

JOURNAL = "journal:"


def make_storage(storage: str | None) -> Any:
    """An Optuna storage from a string: None, ``journal:PATH`` or an SQLAlchemy URL."""
    import optuna

    if storage is None:
        return None
    if storage.startswith(JOURNAL):
        path = Path(storage[len(JOURNAL):])
        path.parent.mkdir(parents=True, exist_ok=True)
        from optuna.storages.journal import JournalFileBackend

        return optuna.storages.JournalStorage(JournalFileBackend(str(path)))
    if storage.startswith("sqlite"):
        return optuna.storages.RDBStorage(storage, engine_kwargs={"connect_args": {"timeout": 60}})
    return storage


class CdprOptunaSweeper(OptunaSweeper):
    def __init__(self, storage: str | None = None, **kwargs: Any) -> None:
        super().__init__(storage=make_storage(storage), **kwargs)


@dataclass
class CdprOptunaSweeperConf(OptunaSweeperConf):
    _target_: str = "sweep.optuna_sweeper.CdprOptunaSweeper"
    storage: Any = "journal:${results_root}/${name}/optuna.journal"
    study_name: Any = "${name}"


ConfigStore.instance().store(group="hydra/sweeper", name="cdpr_optuna", node=CdprOptunaSweeperConf,
                             provider="cdpr-sweep")
