"""``cdpr report RUN_DIR``: a markdown summary of a sweep with PNG plots.

Plots: error distributions per variable of the top models (on the verification set), the
Pareto front of error against Newton success, the strategy's coverage curve (when the sweep
has a ``strategy.yaml``) and the workspace maps found in the run folder.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from solvers.predictors import load_predictor
from solvers.problem import input_names
from solvers.strategy import Strategy
from solvers.systems import Formulation

from .data import Dataset
from .plots import coverage_curve, error_distributions, pareto
from .results import format_table, load, query

__all__ = ["write_report"]


def _error_plot(run_dir: Path, top, out: Path) -> list[Path]:
    """One error-distribution PNG per formulation among the top models."""
    paths = []
    verify = Dataset.open(run_dir.parent / "datasets" / top["verify"].iloc[0])
    robot = verify.robot
    problem = verify.spec.problem
    X = verify.frame[input_names(robot, problem)].to_numpy(dtype=float)
    for form, part in top.groupby("formulation"):
        variables = Formulation(problem, form).variables(robot)
        truth = verify.frame[variables].to_numpy(dtype=float)
        errors = {}
        for row in part.itertuples():
            pred = load_predictor(run_dir / row.artifact, row.sha256).predict(X)
            errors[row.model_id] = np.abs(pred - truth)
        paths.append(error_distributions(errors, variables, out / f"errors_{form}.png",
                                         f"{run_dir.name}: absolute errors on {verify.id} ({len(X)} rows)"))
    return paths


def write_report(run_dir: str | Path, out: str | Path | None = None, top: int = 6) -> Path:
    """Write ``report.md`` and its PNGs to ``out`` (default ``RUN_DIR/report``); returns the md path."""
    run_dir = Path(run_dir)
    out = Path(out) if out else run_dir / "report"
    out.mkdir(parents=True, exist_ok=True)
    table = load(run_dir)
    ok = table[table["status"] == "ok"].copy()
    mape_cols = [c for c in ok.columns if c.startswith("mape_")]
    ok["mape_mean"] = ok[mape_cols].mean(axis=1)
    best = query(ok, sort=["-newton_success", "mape_mean"], top=top)
    lines = [f"# Sweep `{run_dir.name}`", "",
             f"{len(ok)} models trained and scored, {int((table['status'] == 'failed').sum())} failed jobs.", "",
             f"## Top {len(best)} models by Newton success from their prediction", "",
             format_table(best, "markdown", ["model_id", "formulation", "final_loss", "mape_mean", "newton_success",
                                             "mean_iter", "max_iter", "predict_us"]), ""]
    images = _error_plot(run_dir, best, out)
    images.append(pareto(ok, "mape_mean", "newton_success", out / "pareto.png",
                         "mean absolute percentage error over predicted variables (%)",
                         "Newton success from the prediction"))
    strategy_path = run_dir / "strategy.yaml"
    if strategy_path.is_file():
        strategy = Strategy.load(strategy_path)
        h = strategy.heldout
        names = [g.name for g in strategy.order]
        images.append(coverage_curve(names, h["coverage"], h["rows"], out / "coverage.png",
                                     f"{run_dir.name}: strategy coverage on the held-out set ({h['rows']} rows)"))
        lines += ["## Synthesized strategy", "", "Order: " + " -> ".join(f"`{n}`" for n in names), "",
                  "| held-out figure | value |", "|---|---|"]
        lines += [f"| {k} | {v:.4g} |" if isinstance(v, float) else f"| {k} | {v} |"
                  for k, v in h.items() if k != "coverage"]
        lines.append("")
    images += sorted(p for p in run_dir.glob("workspace*.png"))
    lines += ["## Plots", ""] + [f"![{p.stem}]({os.path.relpath(p, out)})" for p in images]
    md = out / "report.md"
    md.write_text("\n".join(lines) + "\n")
    return md
