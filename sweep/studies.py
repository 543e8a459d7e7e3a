"""The paper's studies rerun by cdpr-sweep (docs/paper.md; tables by benchmarks/paper_tables.py).

Sweep studies are ``experiment=paper_*`` configs run with ``cdpr sweep -m`` and ``cdpr synth``
(:data:`PLAN`; :func:`run_sweeps` runs them and records their wall times). The others are
functions here:

- :func:`table1`: the range of M for which Newton from S_r converges (paper Table I);
- :func:`fig2`: the mass at which cable 2 stops dipping below B (paper Fig. 2) and the shapes;
- :func:`sr_statistics`: Newton from S_r alone on the verification sets and the paper's claims;
- post-sweep analyses of a finished run: :func:`mass_limit_study`, :func:`ik21_pose_error`,
  :func:`dk21_iterations`, :func:`strategy_figures`, :func:`best_models`.

Every function returns plain dicts of numbers (JSON-able) and takes the results root
(``results/``) or a run folder; nothing here trains a model.

    python -m sweep.studies run            # the scaled-down sweeps and syntheses (~20 min, 2 cores)
    python -m sweep.studies run --full     # the paper-size ones (hours)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from solvers.cable import lowest_point, shape
from solvers.guesses import rigid_ik
from solvers.mass_limit import mass_at_pose, mass_limit_guess
from solvers.newton import NewtonOptions, newton
from solvers.robot import load_cable, load_robot
from solvers.systems import IKSystem

__all__ = ["Study", "PLAN", "run_sweeps", "find_run", "table1", "fig2", "fig2_plot", "table1_plot",
           "sr_statistics", "best_models", "mass_limit_study", "ik21_pose_error", "dk21_iterations",
           "strategy_figures", "strategy_check", "TIMINGS", "PAPER_NEWTON", "INTERIOR_NEWTON"]

#: wall times of :func:`run_sweeps`, under the results root
TIMINGS = "paper_timings.json"
#: the paper's plain Newton (what its S_r and NN claims are about) and ours, interior Newton
PAPER_NEWTON, INTERIOR_NEWTON = NewtonOptions(interior=None), NewtonOptions()


@dataclass(frozen=True)
class Study:
    """A sweep study: its experiment (full size) and the synthesis held-out size (0: no synthesis)."""

    key: str
    experiment: str
    heldout: int = 0

    @property
    def small(self) -> str:
        return f"{self.experiment}_small"

    def commands(self, small: bool) -> list[list[str]]:
        name = self.small if small else self.experiment
        cmds = [["cdpr", "sweep", "-m", f"experiment={name}"]]
        if self.heldout:
            cmds.append(["cdpr", "synth", f"results/{name}", "--heldout-size", str(self.heldout)])
        return cmds


PLAN: tuple[Study, ...] = (
    Study("mass_limit", "paper_mass_limit"),
    Study("ik21", "paper_ik21", heldout=20000),
    Study("dk21", "paper_dk21"),
    Study("ik31", "paper_ik31", heldout=20000),
    Study("ik31_lowfilter", "paper_ik31_lowfilter", heldout=20000),
    Study("dk31", "paper_dk31", heldout=10000),
)


def _cli(cmd: list[str], root: Path) -> list[str]:
    """A documented ``cdpr ...`` command as run here (this interpreter, ``results_root``)."""
    base = [sys.executable, "-m", "sweep.cli"]
    if cmd[1] == "sweep":
        return base + cmd[1:] + [f"results_root={root}"]
    return base + [cmd[1], str(root / Path(cmd[2]).name)] + cmd[3:]


def run_sweeps(root: str | Path = "results", small: bool = True, only: list[str] | None = None) -> dict:
    """Run the sweep studies of :data:`PLAN` (scaled-down ones unless ``small=False``) into
    ``root`` and record each command's wall time in ``root/paper_timings.json``."""
    root = Path(root)
    path = root / TIMINGS
    timings = json.loads(path.read_text()) if path.is_file() else {}
    for study in PLAN:
        if only and study.key not in only:
            continue
        name = study.small if small else study.experiment
        record = {"study": study.key, "commands": [], "seconds": []}
        for cmd in study.commands(small):
            t0 = time.perf_counter()
            print(f"[paper] {' '.join(cmd)}", flush=True)
            subprocess.run(_cli(cmd, root), check=True)
            record["commands"].append(" ".join(cmd))
            record["seconds"].append(round(time.perf_counter() - t0, 1))
        record["total_s"] = round(sum(record["seconds"]), 1)
        timings[name] = record
        root.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(timings, indent=1))
    return timings


def find_run(root: str | Path, study: Study) -> Path | None:
    """The run folder of a study: the full-size one when it has finished jobs, else the small one."""
    for name in (study.experiment, study.small):
        run = Path(root) / name
        if (run / "jobs").is_dir() and any((run / "jobs").glob("*/done.json")):
            return run
    return None


# -- Table I --------------------------------------------------------------------------------
def table1(y_values=(10.0, 9.0, 5.0, 3.0, 1.0), x: float = 10.0, z: float = -20.0, M_min: float = 1e-5,
           M_max: float = 1e5, per_decade: int = 40, options: NewtonOptions = PAPER_NEWTON) -> dict[str, Any]:
    """Masses for which Newton from S_r converges on the 3-1 IK at (x, y, z) (paper Table I).

    One batched Newton over every (y, M) of a log grid of M from ``M_min`` to ``M_max``. Per y:
    ``lo``, ``hi`` (smallest and largest converging grid mass), ``runs`` (the maximal intervals
    of consecutive converging grid masses), ``iterations`` (min, max over the converged).
    """
    robot = load_robot("cdpr31")
    n = int(round(np.log10(M_max / M_min) * per_decade)) + 1
    M = np.logspace(np.log10(M_min), np.log10(M_max), n)
    ys = np.asarray(y_values, dtype=float)
    pose = np.column_stack([np.full(len(ys) * n, x), np.repeat(ys, n), np.full(len(ys) * n, z)])
    masses = np.tile(M, len(ys))
    t0 = time.perf_counter()
    res = newton(IKSystem(robot, pose, masses), rigid_ik(robot, pose, masses), options)
    elapsed = time.perf_counter() - t0
    rows = []
    for k, y in enumerate(ys):
        ok = res.converged[k * n:(k + 1) * n]
        it = res.iterations[k * n:(k + 1) * n]
        runs, start = [], None
        for i, c in enumerate(list(ok) + [False]):
            if c and start is None:
                start = i
            elif not c and start is not None:
                runs.append((float(M[start]), float(M[i - 1])))
                start = None
        rows.append({"y": float(y), "lo": float(M[ok][0]) if ok.any() else None,
                     "hi": float(M[ok][-1]) if ok.any() else None, "runs": runs,
                     "converged": ok.tolist(), "iterations": [int(it[ok].min()), int(it[ok].max())] if ok.any() else None})
    return {"x": x, "z": z, "M": M.tolist(), "rows": rows, "problems": int(len(masses)), "solve_s": elapsed,
            "newton": dataclasses.asdict(options)}


def table1_plot(result: dict, path: str | Path) -> Path:
    """Converging masses per y_b (one line each) on a log M axis."""
    plt = _pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    M = np.asarray(result["M"])
    fig, ax = plt.subplots(figsize=(7.0, 3.2))
    for k, row in enumerate(result["rows"]):
        ok = np.asarray(row["converged"])
        ax.scatter(M[ok], np.full(ok.sum(), k), s=4, c="tab:green", marker="s")
        ax.scatter(M[~ok], np.full((~ok).sum(), k), s=4, c="tab:red", marker="s")
    ax.set(xscale="log", xlabel="load mass M (kg)", yticks=range(len(result["rows"])),
           yticklabels=[f"y_b = {r['y']:g} m" for r in result["rows"]],
           title=f"Newton from S_r, 3-1 IK at x_b = {result['x']:g}, z_b = {result['z']:g} m: "
                 "converges (green) / fails (red)")
    ax.title.set_fontsize(9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# -- Fig. 2 ---------------------------------------------------------------------------------
def fig2(d: float = 10.0, pose=(0.2, -5.0), paper_mass: float = 8.7, cable: str = "dyneema4") -> dict[str, Any]:
    """The mass at which cable 2 stops dipping below B at ``pose`` (paper Fig. 2: 8.7 kg).

    ``M_cross`` solves S_M (:func:`solvers.mass_limit.mass_at_pose`); ``low_below`` and
    ``low_above`` are cable 2's lowest point relative to z_B (m) 1 % below and above it;
    ``mu_for_paper_mass`` is the linear density (kg/m) that would put the crossing at
    ``paper_mass`` with everything else unchanged.
    """
    from scipy.optimize import brentq

    robot = load_robot("cdpr21", cable, d=d)
    res = mass_at_pose(robot, [pose])
    M = float(res.M[0])

    def lowest(m: float) -> float:
        sol = _ik21(robot, pose, m)
        return float(lowest_point(sol[1], sol[3], sol[5], robot.cable.w, robot.cable.EA)[1])

    def crossing(mu: float) -> float:
        r = robot.with_cable(load_cable(cable, mu=mu))
        return float(mass_at_pose(r, [pose]).M[0]) - paper_mass

    mu_paper = brentq(crossing, 1e-3, robot.cable.mu, xtol=1e-6)
    return {"d": d, "pose": list(pose), "cable": cable, "mu": robot.cable.mu, "M_cross": M,
            "sagging_cable": int(res.sagging[0]) + 1, "iterations": int(res.iterations[0]),
            "low_below": lowest(0.99 * M), "low_above": lowest(1.01 * M), "low_at_paper_mass": lowest(paper_mass),
            "paper_mass": paper_mass, "mu_for_paper_mass": float(mu_paper)}


def _ik21(robot, pose, M: float) -> np.ndarray:
    """Exact 2-1 IK [L0_1, L0_2, Fx_1, Fx_2, Fz_1, Fz_2] at one pose."""
    from solvers.solve import solve_ik

    res = solve_ik(robot, [pose], [M], certify=False)
    if res.status[0] != "ok":
        raise RuntimeError(f"IK at {pose}, M = {M}: {res.status[0]} {res.message[0]}")
    return res.x[0]


def fig2_plot(result: dict, path: str | Path, masses: tuple[float, float] | None = None) -> Path:
    """The two cables at ``pose`` for a mass below and one above the crossing (paper Fig. 2)."""
    plt = _pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    robot = load_robot("cdpr21", result["cable"], d=result["d"])
    M = result["M_cross"]
    masses = masses or (result["paper_mass"], 1.5 * M)
    xb, zb = result["pose"]
    fig, axes = plt.subplots(2, 1, figsize=(6.4, 6.0), sharex=True)
    for ax, m in zip(axes, masses):
        sol = _ik21(robot, (xb, zb), m)
        for i, (ax_x, sign) in enumerate(((0.0, 1.0), (result["d"], -1.0))):
            sx, sz = shape(sol[i], sol[2 + i], sol[4 + i], robot.cable.w, robot.cable.EA)
            ax.plot(ax_x + sign * sx, sz, lw=1.6, label=f"cable {i + 1}")
        ax.axhline(zb, color="0.6", lw=0.8, ls="--")
        ax.plot([0, result["d"]], [0, 0], "ks", ms=6)
        ax.plot([xb], [zb], "ro", ms=6)
        low = float(lowest_point(sol[1], sol[3], sol[5], robot.cable.w, robot.cable.EA)[1])
        word = "below" if m < M else "above"
        where = f"lowest point {-low:.3f} m below B" if low < 0 else "no point below B"
        ax.set(ylabel="z (m)", title=f"M = {m:.3g} kg ({word} {M:.4g} kg): cable 2 {where}")
        ax.title.set_fontsize(9)
        ax.legend(fontsize=8, loc="lower right")
    axes[1].set_xlabel("x (m)")
    fig.suptitle(f"2-1 robot, d = {result['d']:g} m, B = ({xb:g}, {zb:g}) m, {result['cable']}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# -- S_r statistics ------------------------------------------------------------------------
def _dataset(root: str | Path, spec: str, **overrides):
    """``conf/dataset/<spec>.yaml`` with ``overrides`` (``name=`` renames it), generated or cached."""
    from .data import generate, load_spec

    name = overrides.pop("name", None)
    resolved = load_spec(spec, **overrides)
    if name is not None:
        resolved = dataclasses.replace(resolved, name=name)
    return generate(resolved, root=Path(root) / "datasets", progress=False)


def _sr_figures(frame, d: float | None = None) -> dict[str, Any]:
    """Failures and iterations of Newton from S_r; ``no_sag``: the same on the rows where no
    cable dips below B (every ``low_i`` is 0), ``near_winch``: failures with B less than 1 m
    from a winch's vertical (2-1 sets)."""
    ok = frame["sr_converged"].to_numpy(dtype=bool)
    out = _outcome(ok, frame["sr_iterations"].to_numpy())
    lows = [c for c in frame.columns if c.startswith("low_")]
    if lows:
        flat = (frame[lows].min(axis=1) >= -1e-9).to_numpy()
        out["no_sag"] = {"rows": int(flat.sum()), "failures": int((~ok & flat).sum())}
    if d is not None:
        x = frame["x"].to_numpy(dtype=float)
        near = np.minimum(x, d - x) < 1.0
        out["near_winch"] = {"rows": int(near.sum()), "failures": int((~ok & near).sum())}
    return out


def _sr_newton(ds, **changes):
    """The system of a dataset's inputs and Newton from S_r on it, with the dataset's Newton
    settings (the paper's plain Newton) changed by ``changes``."""
    from solvers.problem import input_names, make_system, rigid_guess

    robot, problem = ds.robot, ds.spec.problem
    X = ds.frame[input_names(robot, problem)].to_numpy(dtype=float)
    system = make_system(robot, problem, X)
    options = dataclasses.replace(ds.spec.newton_options(), **changes)
    return system, newton(system, rigid_guess(robot, problem, X), options)


def _sr_roots(ds) -> dict[str, Any]:
    """Where Newton from S_r ends on a dataset when admissibility is not checked:
    ``any_root`` rows converged to some root, ``nonphysical`` of them to a non-physical one
    (Fx <= 0: the mirrored catenary; DK: B above the winches or a strain over 5 %)."""
    from solvers.newton import NewtonStatus

    system, res = _sr_newton(ds, admissible=False)
    conv = res.status == NewtonStatus.CONVERGED
    return {"any_root": int(conv.sum()), "nonphysical": int((conv & ~system.admissible(res.x)).sum())}


def _sr_interior(ds) -> dict[str, Any]:
    """Newton from S_r on a dataset with interior Newton (ours): failures and iterations."""
    _, res = _sr_newton(ds, interior=INTERIOR_NEWTON.interior)
    return _outcome(res.converged, res.iterations)


def _outcome(ok: np.ndarray, it: np.ndarray) -> dict[str, Any]:
    return {"rows": int(len(ok)), "failures": int((~ok).sum()), "failure_share": float(np.mean(~ok)),
            "mean_iter": float(it[ok].mean()) if ok.any() else None,
            "iterations": [int(it[ok].min()), int(it[ok].max())] if ok.any() else None}


def ik21_above_limit(n: int = 2000, seed: int = 0, factor: float = 10.0,
                     options: NewtonOptions = PAPER_NEWTON) -> dict[str, Any]:
    """Newton from S_r on the 2-1 IK (d = 10 m) with M between the pose's mass limit and
    ``factor`` times it (the paper, V.A.2: for M >= M_l it always converges)."""
    robot = load_robot("cdpr21", d=10.0)
    rng = np.random.default_rng(seed)
    pose = np.column_stack([rng.uniform(0.2, 9.8, n), rng.uniform(-5.0, -1.0, n)])
    limit = mass_at_pose(robot, pose).M
    keep = np.isfinite(limit) & (limit > 0)
    pose, limit = pose[keep], limit[keep]
    M = limit * factor ** rng.random(len(limit))
    res = newton(IKSystem(robot, pose, M), rigid_ik(robot, pose, M), options)
    return {**_outcome(res.converged, res.iterations), "M_over_limit": [1.0, factor]}


def sr_statistics(root: str | Path = "results") -> dict[str, dict[str, Any]]:
    """Newton from S_r alone (the datasets' ``sr_converged``/``sr_iterations``) on the
    verification and training sets of every study, and on the paper's claimed domains:
    ``ik31_paper_domain`` (random poses as verify_ik31 but no near-plane share and M uniform
    in [1, 101] kg, the training grid's range), ``dk21_L0_2d`` (L0 <= 2d = 40 m),
    ``ik21_above_limit`` (M above the pose's mass limit). Each set's ``interior``: the same
    with interior Newton (ours)."""
    sets = {
        "ik21_verify": ("verify_ik21", {"size": 2000}), "ik21_train": ("ik21", {}),
        "dk21_verify": ("verify_dk21", {"size": 499}), "dk21_train": ("dk21", {}),
        "dk21_L0_2d": ("verify_dk21", {"name": "sr_dk21_L0_2d", "L0_range": (1.0, 40.0), "seed": 1}),
        "ik31_verify": ("verify_ik31", {}), "ik31_train": ("ik31_grid", {}),
        "ik31_paper_domain": ("verify_ik31", {"name": "sr_ik31_paper_domain", "near_plane_share": 0.0,
                                              "M_range": (1.0, 101.0), "M_log": False}),
        "dk31_verify": ("verify_dk31", {}), "dk31_train": ("dk31_grid", {}),
    }
    out = {}
    for key, (name, overrides) in sets.items():
        ds = _dataset(root, name, **overrides)
        d = ds.spec.d if ds.robot.planar else None
        out[key] = {"dataset": ds.id, **_sr_figures(ds.frame, d), **_sr_roots(ds), "interior": _sr_interior(ds)}
    out["ik21_above_limit"] = {**ik21_above_limit(), "interior": ik21_above_limit(options=INTERIOR_NEWTON)}
    return out


# -- post-sweep analyses ---------------------------------------------------------------------
def _table(run_dir: Path):
    from .results import load

    table = load(run_dir)
    return table[table["status"] == "ok"].reset_index(drop=True)


def _verify(run_dir: Path, table):
    from .data import Dataset

    return Dataset.open(Path(run_dir).parent / "datasets" / str(table["verify"].iloc[0]))


def _run_config(run_dir: Path) -> dict[str, Any]:
    """config.json of the run's first finished job (dataset, verify, model, newton)."""
    from .jobs import JobStore

    store = JobStore(run_dir)
    key = sorted(store.done_keys())[0]
    return json.loads((store.job_dir(key) / "config.json").read_text())


COLUMNS = ("model_id", "formulation", "layers", "activations", "width", "epochs", "final_loss", "train_s",
           "newton_success", "mean_iter", "max_iter", "predict_us")


def best_models(run_dir: str | Path, sort: str = "-newton_success", extra: tuple[str, ...] = ()) -> list[dict]:
    """The run's models as records, sorted (``-col``: descending)."""
    table = _table(Path(run_dir))
    col = sort.lstrip("-")
    table = table.sort_values([col, "model_id"], ascending=[not sort.startswith("-"), True], kind="stable")
    cols = [c for c in COLUMNS + tuple(extra) if c in table.columns]
    return json.loads(table[cols].to_json(orient="records"))


def _single_row_us(fn, X: np.ndarray, rows: int) -> tuple[float, float, float]:
    """Mean, 99th percentile and max wall time (us) of ``fn(X[i:i+1])`` over the first ``rows`` rows."""
    times = []
    for i in range(min(rows, len(X))):
        t0 = time.perf_counter()
        fn(X[i:i + 1])
        times.append((time.perf_counter() - t0) * 1e6)
    return float(np.mean(times)), float(np.quantile(times, 0.99)), float(np.max(times))


def mass_limit_study(run_dir: str | Path, latency_rows: int = 200) -> dict[str, Any]:
    """The mass-limit models (paper V.A.2): % errors on M_l, Newton on S_M from each NN's M
    (scored by the sweep), the paper's two best architectures, the analytic S_M guess of
    :func:`solvers.mass_limit.mass_limit_guess` without any NN as a baseline, and the
    single-prediction latency of the best model."""
    from solvers.predictors import load_predictor

    run_dir = Path(run_dir)
    table = _table(run_dir)
    verify = _verify(run_dir, table)
    f = verify.frame
    extra = ("mape_M_l", "maxape_M_l", "mae_M_l", "max_M_l", "newton_exact", "newton_us")
    models = best_models(run_dir, sort="mape_M_l", extra=extra)
    width = int(table["width"].iloc[0])

    def pick(layers: int, act: str):
        name = "-".join([f"{layers}x{width}", *[act] * layers, "full", "s0"])
        return next((m for m in models if m["model_id"] == name), None)

    robot = load_robot("cdpr21")
    iters, exact = [], []
    for d, x, z, M_l in f[["d", "x", "z", "M_l"]].itertuples(index=False):
        r = robot.with_d(d)
        res = mass_at_pose(r, [[x, z]], PAPER_NEWTON)
        iters.append(int(res.iterations[0]))
        exact.append(bool(res.converged[0]) and abs(res.M[0] - M_l) <= 1e-6 * M_l)
    guess_err = []
    for d, x, z, M_l in f[["d", "x", "z", "M_l"]].itertuples(index=False):
        r = robot.with_d(d)
        k = np.array([1 if x <= 0.5 * d else 0])
        guess_err.append(100 * abs(mass_limit_guess(r, np.array([[x, z]]), k)[0, 6] / M_l - 1))
    best = models[0]
    pred = load_predictor(run_dir / table.loc[table["model_id"] == best["model_id"], "artifact"].iloc[0])
    mean_us, _, max_us = _single_row_us(pred.predict, f[["d", "x_min"]].to_numpy(dtype=float), latency_rows)
    at_corner = bool(np.allclose(f["x"], f["x_min"]) and np.allclose(f["z"], -0.5 * f["d"]))
    return {"verify": verify.id, "rows": len(f), "models": models, "best": best,
            "mape_range": [min(m["mape_M_l"] for m in models), max(m["mape_M_l"] for m in models)],
            "paper_2_softplus": pick(2, "softplus"), "paper_5_celu": pick(5, "celu"),
            "all_converge": all(m["newton_success"] == 1.0 for m in models),
            "analytic_guess": {"newton_success": float(np.mean(exact)), "mean_iter": float(np.mean(iters)),
                               "max_iter": int(np.max(iters)), "mape_M": float(np.mean(guess_err))},
            "predict_one_us": [mean_us, max_us], "attained_at_corner": at_corner}


def ik21_pose_error(run_dir: str | Path, top: int = 3) -> dict[str, Any]:
    """The 2-1 IK models (paper V.A): % and cm errors on L0, Newton from the NN alone, and the
    pose the raw NN lengths reach: the DK (S_r + Newton, robust fallback) of the predicted
    L0_1, L0_2 at the same M, against the target pose, for the ``top`` models by L0 error."""
    from solvers.predictors import load_predictor
    from solvers.solve import solve_dk

    run_dir = Path(run_dir)
    table = _table(run_dir)
    verify = _verify(run_dir, table)
    f = verify.frame
    robot = verify.robot
    X = f[["x", "z", "M"]].to_numpy(dtype=float)
    extra = tuple(f"{k}_{v}" for v in ("L0_1", "L0_2") for k in ("mape", "maxape", "mae", "max"))
    models = best_models(run_dir, extra=extra)
    for m in models:
        m["mape_L0"] = 0.5 * (m["mape_L0_1"] + m["mape_L0_2"])
    ranked = sorted(models, key=lambda m: m["mape_L0"])
    for m in ranked[:top]:
        row = table.loc[table["model_id"] == m["model_id"]].iloc[0]
        pred = load_predictor(run_dir / row["artifact"], row["sha256"]).predict(X)
        t0 = time.perf_counter()
        res = solve_dk(robot, pred[:, :2], X[:, 2], certify=False)
        ok = res.status == "ok"
        dist = np.hypot(res.x[ok, 0] - X[ok, 0], res.x[ok, 1] - X[ok, 1])
        m["pose_error"] = {"rows": int(len(X)), "solved": int(ok.sum()), "invalid": int(np.sum(res.status == "invalid")),
                           "failed": int(np.sum(res.status == "failed")), "max_m": float(dist.max()),
                           "mean_m": float(dist.mean()), "p95_m": float(np.quantile(dist, 0.95)),
                           "over_0.1m": int(np.sum(dist > 0.1)), "dk_s": time.perf_counter() - t0}
    return {"verify": verify.id, "rows": len(f), "models": models, "by_l0_error": [m["model_id"] for m in ranked]}


def dk21_iterations(run_dir: str | Path) -> dict[str, Any]:
    """The 2-1 DK models (paper V.B): per model, Newton iterations from its prediction (I_n)
    against those from S_r (I_r) on the verification set: counts of I_n <, =, > I_r."""
    run_dir = Path(run_dir)
    table = _table(run_dir)
    verify = _verify(run_dir, table)
    f = verify.frame
    sr_ok = f["sr_converged"].to_numpy(dtype=bool)
    sr_it = f["sr_iterations"].to_numpy()
    models = {m["model_id"]: m for m in best_models(run_dir)}
    for path in sorted((run_dir / "jobs").glob("*/outcomes.npz")):
        with np.load(path, allow_pickle=False) as data:
            for name, conv, it in zip(data["names"], data["converged"], data["iterations"]):
                if str(name) not in models:
                    continue
                both = conv & sr_ok
                m = models[str(name)]
                m.update({"nn_failures": int((~conv).sum()), "sr_failures": int((~sr_ok).sum()),
                          "both": int(both.sum()), "less": int(np.sum(both & (it < sr_it))),
                          "equal": int(np.sum(both & (it == sr_it))), "greater": int(np.sum(both & (it > sr_it))),
                          "rescued": int(np.sum(conv & ~sr_ok)), "both_fail": int(np.sum(~conv & ~sr_ok)),
                          "nn_iterations": [int(it[conv].min()), int(it[conv].max())] if conv.any() else None,
                          "nn_mean_iter": float(it[conv].mean()) if conv.any() else None,
                          "I_n": it.tolist(), "nn_converged": conv.tolist()})
    return {"verify": verify.id, "rows": len(f), "sr": _sr_figures(f, verify.spec.d), "sr_iterations_all": sr_it.tolist(),
            "sr_converged": sr_ok.tolist(),
            "models": list(models.values())}


def strategy_figures(run_dir: str | Path, latency_rows: int = 300) -> dict[str, Any] | None:
    """The synthesized strategy of a run (None if ``cdpr synth`` has not run): its order, the
    held-out figures stored with it, the verification set's S_r and best single-NN figures,
    and the single-problem latency (one ``Strategy.solve`` per row, no fallback) on the first
    ``latency_rows`` held-out rows."""
    from solvers.problem import input_names
    from solvers.strategy import Strategy

    from .data import Dataset

    run_dir = Path(run_dir)
    path = run_dir / "strategy.yaml"
    if not path.is_file():
        return None
    strategy = Strategy.load(path)
    h = dict(strategy.heldout)
    robot = strategy.make_robot()
    held = Dataset.open(run_dir.parent / "datasets" / h["heldout_dataset"])
    X = held.frame[input_names(robot, strategy.problem)].to_numpy(dtype=float)
    mean_us, p99_us, max_us = _single_row_us(
        lambda x: strategy.solve(x, robot=robot, fallback=False, certify=False), X, latency_rows)
    table = _table(run_dir)
    verify = _verify(run_dir, table)
    best = table.sort_values("newton_success", ascending=False).iloc[0]
    return {"order": [g.name for g in strategy.order], "heldout": h, "heldout_rows": len(X),
            "latency_us": [mean_us, max_us], "latency_p99_us": p99_us, "latency_rows": min(latency_rows, len(X)),
            "verify": verify.id, "verify_rows": len(verify), "verify_sr": _sr_figures(verify.frame),
            "best_single": {"model_id": str(best["model_id"]), "newton_success": float(best["newton_success"])}}


def strategy_check(run_dir: str | Path, dataset: str | None, newton_options: NewtonOptions | None = None,
                   **overrides) -> dict[str, Any] | None:
    """The run's strategy (no fallback) on another dataset: ``conf/dataset/<dataset>.yaml`` with
    ``overrides`` (e.g. a paper-like domain), generated under the run's results root (None:
    its held-out set), with its own Newton settings or ``newton_options``."""
    from solvers.problem import input_names
    from solvers.strategy import Strategy

    from .data import Dataset
    from .synthesize import heldout_check

    run_dir = Path(run_dir)
    if not (run_dir / "strategy.yaml").is_file():
        return None
    strategy = Strategy.load(run_dir / "strategy.yaml")
    if newton_options is not None:
        strategy.newton = newton_options
    if dataset is None:
        ds = Dataset.open(run_dir.parent / "datasets" / strategy.heldout["heldout_dataset"])
    else:
        ds = _dataset(run_dir.parent, dataset, **overrides)
    X = ds.frame[input_names(strategy.make_robot(), strategy.problem)].to_numpy(dtype=float)
    return {"dataset": ds.id, **heldout_check(strategy, X)}


# -- command line ------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sweep.studies", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run the sweep studies (scaled-down unless --full) and record their times")
    r.add_argument("--results", default="results")
    r.add_argument("--full", action="store_true", help="the paper-size experiments (hours)")
    r.add_argument("--only", nargs="+", default=None, choices=[s.key for s in PLAN])
    args = p.parse_args(argv)
    timings = run_sweeps(args.results, small=not args.full, only=args.only)
    print(json.dumps(timings, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
