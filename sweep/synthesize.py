"""``cdpr synth RUN_DIR``: from a finished sweep to a checked strategy YAML.

1. the sweep's models (results table) become NN sources of a :class:`Strategy`;
2. candidates (S_r, each NN, bounded mixtures) are scored lazily on the synthesis set (the
   sweep's verification set; the single-NN outcomes recorded by the jobs are reused);
3. :class:`~sweep.synth.GreedySynthesizer` picks the order;
4. the strategy is run, without the fallback, on a held-out set disjoint from the synthesis
   set (a fresh random set of the same domain with another seed), and its figures are stored
   with it; every step and the result go to ``RUN_DIR/synth.mcap``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from solvers.newton import NewtonOptions
from solvers.problem import input_names
from solvers.robot import CONF_DIR, load_robot
from solvers.strategy import DEFAULT_GUESS, GuessSpec, Strategy

from .candidates import build_candidates
from .data import DatasetSpec, generate
from .jobs import JobStore, consolidate
from .mcaplog import McapLog
from .synth import GreedySynthesizer

__all__ = ["SynthOptions", "SynthResult", "synthesize", "heldout_check", "install", "DEFAULT_BLOCKS"]

DEFAULT_BLOCKS = {"ik": ["Fz_2", "L0", "L0_1", "L0_2", "forces"], "dk": ["Fz_2", "pose", "forces"]}


@dataclass(frozen=True)
class SynthOptions:
    """heldout_size: rows of the held-out set; heldout_seed_offset: its seed minus the
    synthesis set's; top_k: models that take part in mixtures; blocks: mixed unknown blocks
    (None: DEFAULT_BLOCKS of the problem); cost: iterations | calls | time; max_length:
    guesses at most; synth_size: use only the first rows of the synthesis set (None: all)."""

    heldout_size: int = 2000
    heldout_seed_offset: int = 1000
    top_k: int = 9
    blocks: tuple[str, ...] | None = None
    cost: str = "iterations"
    max_length: int = 16
    synth_size: int | None = None


@dataclass
class SynthResult:
    strategy: Strategy
    path: Path
    heldout: dict[str, Any]
    coverage: list[int] = field(default_factory=list)
    steps: list[dict] = field(default_factory=list)
    candidates: int = 0
    evaluations: int = 0


def _sweep_specs(run_dir: Path) -> tuple[DatasetSpec, DatasetSpec, NewtonOptions]:
    """The datasets and Newton settings shared by every finished job of the sweep."""
    store = JobStore(run_dir)
    keys = sorted(store.done_keys())
    if not keys:
        raise ValueError(f"{run_dir}: no finished jobs (run `cdpr sweep` first)")
    shared = ("dataset", "verify", "newton")
    configs = [json.loads((store.job_dir(k) / "config.json").read_text()) for k in keys]
    first = configs[0]
    for key, config in zip(keys, configs):
        differ = [g for g in shared if config.get(g) != first.get(g)]
        if differ:
            raise ValueError(f"{run_dir}: jobs {keys[0]} and {key} differ in {', '.join(differ)}: the outcomes "
                             "of one synthesis must come from one setting; sweep under another name or remove "
                             "the stale jobs")
    return DatasetSpec(**first["dataset"]), DatasetSpec(**first["verify"]), NewtonOptions(**first["newton"])


def _preset(run_dir: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    out = {}
    for path in sorted((run_dir / "jobs").glob("*/outcomes.npz")):
        with np.load(path, allow_pickle=False) as data:
            for name, conv, iters in zip(data["names"], data["converged"], data["iterations"]):
                out[str(name)] = (conv, iters)
    return out


def heldout_check(strategy: Strategy, X: np.ndarray) -> dict[str, Any]:
    """Figures of ``strategy`` alone (no fallback) on inputs X, and where the fallback is needed."""
    robot = strategy.make_robot()
    alone = strategy.solve(X, robot=robot, fallback=False, certify=False)
    valid = alone.status != "invalid"
    ok = alone.status == "ok"
    names = [g.name for g in strategy.order]
    curve = [int(np.sum(np.isin(alone.guess[ok], names[:k + 1]))) for k in range(len(names))]
    figures = {
        "rows": int(valid.sum()), "failures": int(np.sum(alone.status == "failed")),
        "invalid": int(np.sum(~valid)),
        "mean_newton_calls": float(alone.newton_calls[ok].mean()) if ok.any() else float("nan"),
        "max_newton_calls": int(alone.newton_calls[ok].max()) if ok.any() else 0,
        "mean_iterations": float(alone.iterations[ok].mean()) if ok.any() else float("nan"),
        "time_us_per_solve": float(alone.time_us[valid].mean()) if valid.any() else float("nan"),
        "coverage": curve,
    }
    rigid = Strategy(problem=strategy.problem, robot=strategy.robot, cable=strategy.cable, d=strategy.d,
                     newton=strategy.newton)
    figures["sr_success"] = float(np.mean(rigid.solve(X[valid], robot=robot, fallback=False, certify=False).success))
    if figures["failures"]:
        rescued = strategy.solve(X[alone.status == "failed"], robot=robot, fallback=True, certify=False)
        figures["fallback_solved"] = int(np.sum(rescued.status == "ok"))
    return figures


def synthesize(run_dir: str | Path, options: SynthOptions = SynthOptions(), progress: bool = True) -> SynthResult:
    """Fit a strategy on the sweep in ``run_dir``, check it on a held-out set, write the YAML."""
    run_dir = Path(run_dir)
    table = consolidate(run_dir)
    train_spec, verify_spec, newton = _sweep_specs(run_dir)
    robot = load_robot(verify_spec.robot, verify_spec.cable, d=verify_spec.d)
    problem = verify_spec.problem
    root = run_dir.parent / "datasets"
    verify = generate(verify_spec, root=root, progress=progress)
    X = verify.frame[input_names(robot, problem)].to_numpy(dtype=float)
    sources: dict[str, dict[str, Any]] = {DEFAULT_GUESS: {"kind": "rigid"}}
    for row in table.itertuples():
        sources[row.model_id] = {"kind": "nn", "artifact": row.artifact, "sha256": row.sha256,
                                 "formulation": row.formulation}
    strategy = Strategy(problem=problem, robot=robot.name, cable=robot.cable.name, d=verify_spec.d,
                        sources=sources, newton=newton, root=run_dir)
    preset = _preset(run_dir)
    n = len(X) if options.synth_size is None else min(options.synth_size, len(X))
    preset = {k: (c[:n], i[:n]) for k, (c, i) in preset.items()}
    blocks = list(options.blocks or DEFAULT_BLOCKS[problem])
    cands = build_candidates(strategy, robot, table[["model_id", "newton_success"]], X[:n], blocks,
                             options.top_k, options.cost, preset)
    t0 = time.perf_counter()
    with McapLog(run_dir / "synth.mcap") as log:
        synth = GreedySynthesizer(max_length=options.max_length, on_step=lambda r: log.write("/synth/step", r))
        synth.fit(cands.outcomes)
        fit_s = time.perf_counter() - t0
        strategy.order = [cands.specs[c] for c in synth.order_]
        if all(g.name != DEFAULT_GUESS for g in strategy.order):
            # S_r costs nothing to build and generalizes: try it last when the synthesis set did
            # not need it (measured: without it 39 of 20,000 held-out 3-1 IK poses failed)
            strategy.order.append(GuessSpec(DEFAULT_GUESS))
        used = {DEFAULT_GUESS} | {s for g in strategy.order for s in (g.base, g.donor) if s}
        strategy.sources = {k: v for k, v in sources.items() if k in used}
        held_spec = dataclasses.replace(verify_spec, seed=verify_spec.seed + options.heldout_seed_offset,
                                        size=options.heldout_size)
        held = generate(held_spec, root=root, progress=progress)
        Xh = held.frame[input_names(robot, problem)].to_numpy(dtype=float)
        figures = heldout_check(strategy, Xh)
        figures.update({"synthesis_rows": n, "synthesis_failures": int(synth.failures_),
                        "synthesis_expected_cost": float(synth.expected_cost_), "cost": options.cost,
                        "candidates": len(cands.specs), "fit_s": fit_s, "heldout_dataset": held.id,
                        "synthesis_dataset": verify.id})
        strategy.heldout = figures
        log.write("/synth/strategy", {"guesses": [g.name for g in strategy.order],
                                      "heldout": {k: v for k, v in figures.items()
                                                  if isinstance(v, (int, float)) and not isinstance(v, bool)}})
    path = run_dir / "strategy.yaml"
    strategy.save(path)
    return SynthResult(strategy=strategy, path=path, heldout=figures, coverage=synth.coverage_,
                       steps=synth.steps_, candidates=len(cands.specs), evaluations=cands.outcomes.evaluations)


def install(strategy_path: Path, name: str) -> Path:
    """Copy a strategy to ``conf/strategy/NAME.yaml`` with artifact paths relative to it."""
    strategy = Strategy.load(strategy_path)
    target_dir = CONF_DIR / "strategy"
    for spec in strategy.sources.values():
        if spec["kind"] == "nn":
            spec["artifact"] = os.path.relpath(strategy.root / spec["artifact"], target_dir)
    target = target_dir / f"{name}.yaml"
    strategy.save(target)
    Strategy.load(target)  # the installed copy resolves its artifacts and hashes
    return target
