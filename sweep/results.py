"""Results tables: load one or several sweeps, filter, sort, aggregate, format.

One row per (model, verification set). The table of a sweep is kept up to date by the
Hydra callback as jobs finish (``results/<sweep>/results.parquet``); :func:`load` reads it
once per sweep (no per-job files) and appends one row per failed job with its error.
"""

from __future__ import annotations

import glob
import json
from pathlib import Path

import pandas as pd

from .jobs import JobStore, consolidate

__all__ = ["load", "query", "format_table", "load_optuna", "load_curves", "FORMATS"]

FORMATS = ("table", "csv", "json", "markdown")
_DEFAULT_COLS = ["sweep", "model_id", "formulation", "layers", "activations", "final_loss", "newton_success",
                 "mean_iter", "max_iter", "predict_us", "status"]


def _run_dirs(paths: list[str | Path]) -> list[Path]:
    out: list[Path] = []
    for p in paths:
        matches = sorted(glob.glob(str(p))) or [str(p)]
        for m in matches:
            path = Path(m)
            if not (path / "jobs").is_dir():
                raise ValueError(f"{path}: not a sweep folder (no jobs/)")
            out.append(path)
    return out


def _failed_rows(run_dir: Path) -> pd.DataFrame:
    """Failed jobs: those whose function raised (``jobs/<key>/error.json``) and those that
    failed before they had a key (``failed/*.json``, e.g. a bad config value)."""
    store = JobStore(run_dir)
    records = [(key, store.job_dir(key) / "error.json") for key in sorted(store.failed_keys())]
    records += [(None, p) for p in sorted((run_dir / "failed").glob("*.json"))]
    rows = []
    for key, path in records:
        err = json.loads(path.read_text()) if path.is_file() else {}
        rows.append({"job_key": key, "status": "failed", "overrides": " ".join(err.get("overrides", [])) or None,
                     "error": f"{err.get('type', 'error')}: {err.get('message', '')}".strip()})
    return pd.DataFrame(rows)


def load(*paths: str | Path) -> pd.DataFrame:
    """The results of the sweeps in ``paths`` (folders or globs such as ``results/*``)."""
    frames = []
    for run_dir in _run_dirs(list(paths)):
        ok = consolidate(run_dir).assign(status="ok")
        frames.append(pd.concat([ok, _failed_rows(run_dir)], ignore_index=True).assign(sweep=run_dir.name))
    if not frames:
        raise ValueError("no sweep folders given")
    table = pd.concat(frames, ignore_index=True)
    for col in ("layers", "width", "epochs", "batch_size", "seed", "max_iter"):
        if col in table:
            table[col] = table[col].astype("Int64")
    for col in ("problem", "robot", "formulation", "activations", "status", "sweep"):
        if col in table:
            table[col] = table[col].astype("string")
    return table


def query(table: pd.DataFrame, where: str | None = None, sort: list[str] | None = None,
          top: int | None = None, group_by: list[str] | None = None) -> pd.DataFrame:
    """Filter with a pandas expression, group (mean of numeric columns + ``n``), sort
    (``-col`` descending), keep the first ``top`` rows."""
    out = table.query(where, engine="python") if where else table
    if group_by:
        missing = [g for g in group_by if g not in out.columns]
        if missing:
            raise ValueError(f"--group-by: unknown column(s) {missing}")
        grouped = out.groupby(group_by, dropna=False)
        out = grouped.mean(numeric_only=True).assign(n=grouped.size()).reset_index()
    if sort:
        cols = [s.lstrip("-") for s in sort]
        missing = [c for c in cols if c not in out.columns]
        if missing:
            raise ValueError(f"--sort: unknown column(s) {missing}")
        out = out.sort_values(cols, ascending=[not s.startswith("-") for s in sort], kind="stable")
    return out.head(top) if top else out


def format_table(table: pd.DataFrame, fmt: str = "table", cols: list[str] | None = None) -> str:
    """The table as text: ``table`` (aligned), ``csv``, ``json`` (records) or ``markdown``."""
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {FORMATS}")
    if cols:
        missing = [c for c in cols if c not in table.columns]
        if missing:
            raise ValueError(f"--cols: unknown column(s) {missing}")
        table = table[cols]
    elif fmt in ("table", "markdown"):
        table = table[[c for c in _DEFAULT_COLS if c in table.columns] or list(table.columns)]
    if fmt == "csv":
        return table.to_csv(index=False)
    if fmt == "json":
        return table.to_json(orient="records", indent=1)
    if fmt == "markdown":
        return table.to_markdown(index=False, floatfmt=".4g")
    return table.to_string(index=False, float_format=lambda v: f"{v:.4g}")


def load_optuna(run_dir: str | Path, storage: str | None = None, study_name: str | None = None) -> pd.DataFrame:
    """Trials of the sweep's Optuna study (default: the journal file in ``run_dir``) joined
    with its results table on the architecture (``model_id``)."""
    import optuna

    from .config import ArchConfig
    from .optuna_sweeper import JOURNAL, make_storage

    run_dir = Path(run_dir)
    storage = storage or f"{JOURNAL}{run_dir / 'optuna.journal'}"
    study = optuna.load_study(study_name=study_name or run_dir.name, storage=make_storage(storage))
    trials = study.trials_dataframe()
    results = consolidate(run_dir)
    width = int(results["width"].iloc[0]) if len(results) else 200

    def model_id(row) -> str | None:
        params = {k[len("params_arch."):]: v for k, v in row.items() if k.startswith("params_arch.") and pd.notna(v)}
        if "layers" not in params:
            return None
        fields = {k: (int(v) if k in ("layers", "seed") else v) for k, v in params.items()}
        return ArchConfig(**fields).build(width).name

    trials["model_id"] = trials.apply(model_id, axis=1)
    return trials.merge(results, on="model_id", how="left")


def load_curves(run_dir: str | Path) -> pd.DataFrame:
    """Training curves read back from the jobs' MCAP logs (topic ``/train/epoch``):
    one row per (model, epoch) with job_key, model_id, epoch, loss, lr, elapsed_s and
    ``loss_<variable>`` columns."""
    from .mcaplog import read

    rows = []
    for path in sorted(Path(run_dir).glob("jobs/*/train.mcap")):
        for _, msg, _ in read(path, topics=["/train/epoch"]):
            per_var = {f"loss_{k}": v for k, v in msg["loss_per_variable"].items()}
            rows.append({k: msg[k] for k in ("job_key", "model_id", "epoch", "loss", "lr", "elapsed_s")} | per_var)
    return pd.DataFrame(rows)

