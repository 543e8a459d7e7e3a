"""Write docs/paper.md: every study of the paper rerun by cdpr-sweep, next to the paper's figures.

    python benchmarks/paper_tables.py [--results results] [--out docs/paper.md] [--figures DIR]
                                      [--only fig2 table1 sr mass_limit ik21 dk21 ik31 ik31_lowfilter dk31]

Reads the sweep folders of the paper experiments under ``--results`` (the full-size
``paper_<study>`` run when it has finished jobs, else ``paper_<study>_small``), their
strategies and datasets, and ``paper_timings.json`` (written by ``python -m sweep.studies run``);
computes the studies that are not sweeps (Table I, Fig. 2, S_r statistics, the post-sweep
analyses of :mod:`sweep.studies`) and writes one table per study (paper | ours | note) and the
PNGs (``--figures``, default ``figures/`` next to ``--out``). Studies without results are
listed as not run. Every number says where it comes from: ``exact`` (no training involved),
``small`` (a scaled-down run: what was scaled is listed) or ``full`` (the paper-size config).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sweep import studies  # noqa: E402
from sweep.studies import PLAN, Study  # noqa: E402

#: a random 3-1 IK set over the paper's training ranges (no near-plane share, M uniform 1-101 kg)
PAPER_DOMAIN_IK31 = {"name": "paper_domain_ik31", "size": 20000, "seed": 2, "near_plane_share": 0.0,
                     "M_range": (1.0, 101.0), "M_log": False}
#: a fresh 3-1 DK set of the paper's size for the strategy targets (seed: neither synthesis nor held-out)
FRESH_DK31 = {"name": "fresh_dk31", "size": 20000, "seed": 2000}
STUDIES = ("fig2", "table1", "sr", "mass_limit", "ik21", "dk21", "ik31", "ik31_lowfilter", "dk31", "interior")
NOT_RUN = "not run"


# -- formatting -------------------------------------------------------------------------------
def f(v: Any, digits: int = 3) -> str:
    """A number with ``digits`` significant digits (ints as they are); None -> n/a."""
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "n/a"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return f"{int(v):,}"
    return f"{float(v):.{digits}g}"


def pct(v: Any, digits: int = 3) -> str:
    return "n/a" if v is None else f"{f(100.0 * v, digits)} %"


def iteration_range(x: dict) -> str:
    """``lo-hi (mean m)`` of a Newton outcome's iterations (``iterations``, ``mean_iter``)."""
    return "n/a" if not x["iterations"] else f"{x['iterations'][0]}-{x['iterations'][1]} (mean {f(x['mean_iter'])})"


def table(header: list[str], rows: list[list[Any]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c).replace("|", "\\|").replace("\n", " ") for c in r) + " |" for r in rows]
    return out + [""]


COMPARE = ["quantity", "paper", "ours", "source", "note"]


# -- run configs: what was scaled ---------------------------------------------------------------
def full_config(experiment: str):
    """The composed SweepConfig of the full-size experiment."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from solvers.robot import CONF_DIR
    from sweep.config import register

    register()
    with initialize_config_dir(config_dir=str(CONF_DIR)):
        cfg = compose("config", overrides=[f"experiment={experiment}"])
    return OmegaConf.to_object(cfg)


def _norm(d: dict) -> dict:
    return json.loads(json.dumps(d))


def scaling(run: Path, study: Study) -> dict[str, Any]:
    """How the run differs from the full-size experiment: ``{"size": "full"|"small", "what": [...]}``."""
    from sweep.app import bundle_count

    cfg = full_config(study.experiment)
    got = studies._run_config(run)
    what = []
    for group in ("model", "dataset", "verify"):
        want = _norm(dataclasses.asdict(getattr(cfg, group)))
        have = _norm(got[group])
        for k in sorted(want):
            if k != "name" and have.get(k) != want[k]:
                what.append(f"{group}.{k} {have.get(k)} (paper config: {want[k]})")
    n_models = len(studies._table(run))
    n_full = bundle_count(cfg)[0]
    if n_models != n_full:
        what.append(f"{n_models} of {n_full:,} NNs")
    return {"size": "small" if what else "full", "what": what, "models": n_models, "full_models": n_full}


# -- the document -------------------------------------------------------------------------------
class Doc:
    def __init__(self, results: Path, out: Path, figures: Path, only: set[str]):
        self.results, self.out, self.figures, self.only = results, out, figures, only
        self.lines: list[str] = []
        self.compute: list[list[Any]] = []  # study, run, size, scaled, wall time
        self.timings = self._timings()
        self.analysis_s: dict[str, float] = {}
        self.runs: dict[str, tuple[Path | None, dict | None]] = {}
        self.used: set[str] = set()  # dataset ids behind the numbers of this page
        for study in PLAN:
            run = studies.find_run(results, study)
            self.runs[study.key] = (run, scaling(run, study) if run else None)
            if run:
                tr = studies._table(run)
                self.used |= set(tr["dataset"].astype(str)) | set(tr["verify"].astype(str))

    def dataset_s(self, run: Path) -> float:
        """Generation time of the run's training and verification sets (s, from their meta.json)."""
        tr = studies._table(run)
        ids = set(tr["dataset"].astype(str)) | set(tr["verify"].astype(str))
        return sum(json.loads((run.parent / "datasets" / i / "meta.json").read_text())["elapsed_s"] for i in ids)

    def _timings(self) -> dict:
        path = self.results / studies.TIMINGS
        return json.loads(path.read_text()) if path.is_file() else {}

    def image(self, path: Path, alt: str) -> str:
        return f"![{alt}]({os.path.relpath(path, self.out.parent)})"

    def wanted(self, key: str) -> bool:
        return not self.only or key in self.only

    def source(self, key: str) -> str:
        run, scale = self.runs[key]
        return "n/a" if run is None else scale["size"]

    def timed(self, key: str, fn, *args, **kwargs):
        t0 = time.perf_counter()
        out = fn(*args, **kwargs)
        self.analysis_s[key] = self.analysis_s.get(key, 0.0) + time.perf_counter() - t0
        return out

    def sweep_time(self, key: str) -> str:
        run, _ = self.runs[key]
        if run is None:
            return NOT_RUN
        rec = self.timings.get(run.name)
        if not rec:
            return "not recorded (run without `python -m sweep.studies run`)"
        parts = [f"`{c.split()[1]}` {f(s)} s" for c, s in zip(rec["commands"], rec["seconds"])]
        return f"{f(rec['total_s'] / 60, 2)} min ({', '.join(parts)})"

    def open_section(self, key: str, title: str) -> Path | None:
        """Append the heading and run header of study ``key``; its run (None: not run)."""
        self.lines += [f"## {title}", ""] + self.run_header(key)
        return self.runs[key][0]

    def open_study(self, key: str, title: str, fn) -> tuple[Path, Any, str] | None:
        """:meth:`open_section`, then the study's analysis ``fn(run)`` (timed) and its source."""
        run = self.open_section(key, title)
        return None if run is None else (run, self.timed(key, fn, run), self.source(key))

    @staticmethod
    def train_meta(run: Path) -> dict:
        """meta.json of the run's training dataset."""
        dataset = studies._table(run)["dataset"].iloc[0]
        return json.loads((run.parent / "datasets" / dataset / "meta.json").read_text())

    def run_header(self, key: str) -> list[str]:
        run, scale = self.runs[key]
        if run is None:
            return [f"*Not run*: no finished jobs under `{self.results}/{dict((s.key, s) for s in PLAN)[key].experiment}[_small]`.", ""]
        lines = [f"Run: `{run}` ({scale['size']}-size; {scale['models']} NNs). Wall time here: {self.sweep_time(key)}; "
                 f"its training and verification sets took {f(self.dataset_s(run))} s to generate (once, then cached)."]
        if scale["what"]:
            lines.append("Scaled down: " + "; ".join(scale["what"]) + ".")
        return lines + [""]


def section_header(doc: Doc) -> None:
    n = studies.PAPER_NEWTON
    doc.lines += [
        "# The paper's studies rerun by cdpr-sweep",
        "",
        "Ben Yahia, Merlet, Papegay, *Mixing neural networks and the Newton method for the kinematics of "
        "simple cable-driven parallel robots with sagging cables*, ICAR 2021 (`../shared/paper.md`): every "
        "study, the paper's figure next to ours. Written by `python benchmarks/paper_tables.py` from the "
        "results folders; do not edit by hand.",
        "",
        "**Where every number comes from** (column *source*): `exact` = no training involved (solver "
        "studies: Table I, Fig. 2, Newton from S_r, dataset counts); `small` = a scaled-down sweep run "
        "(what was scaled is listed under each study: fewer epochs, narrower layers, subsampled training "
        "grids, fewer NNs); `full` = the paper-size config. The paper's NN figures (errors, Newton success "
        "from a prediction) are *not* expected to be matched by the small runs: they train for minutes "
        "instead of hours.",
        "",
        "**Our settings** (recorded with every result): Newton max_iter = "
        f"{n.max_iter} (a *failure* is no convergence within it, or a non-physical root: L0 <= 0, Fx <= 0, "
        f"or for the DK B above the winches or a strain over 5 %), scaled residual tol = {n.tol:g}, relative "
        f"step eps = {n.eps:g}. The paper gives no threshold. Every study uses the paper's plain Newton; "
        "cdpr-sweep's default, interior Newton, is compared in its own section (*Interior Newton*). Cables: Dyneema 4 mm, E = 100 GPa, mu = 0.079 kg/m "
        "(the paper's); nylon 5 mm, E = 2.7 GPa, mu = 0.02238 kg/m (the paper gives no linear density: "
        "polyamide 1140 kg/m^3 x the section). g = 9.81 m/s^2. Ground truth: S_r + Newton, then the "
        "continuation solver (paper section IV) where that fails. Sampling differs from the paper's where "
        "it is unstated or impossible as stated (see *Datasets* and the comments in `conf/dataset/*.yaml`).",
        "",
        f"Machine: {platform.machine()}, {os.cpu_count()} cores shared with other jobs, Python "
        f"{platform.python_version()}, CPU only (the paper: a cluster). Times below are wall times here.",
        "",
    ]


def section_commands(doc: Doc) -> None:
    rows = []
    for s in PLAN:
        full = " && ".join(" ".join(c) for c in s.commands(False))
        small = " && ".join(" ".join(c) for c in s.commands(True))
        rows.append([s.key, f"`{full}`", f"`{small}`"])
    doc.lines += ["## Commands", "",
                  "Each sweep study is one command at full size (hours on 2 cores: the paper's 1500-3000 epochs "
                  "and 200 neurons) and one scaled-down (`_small` experiment, minutes). "
                  "`python -m sweep.studies run [--full]` runs them all and records their wall times in "
                  "`results/paper_timings.json`; then `python benchmarks/paper_tables.py` writes this page.", ""]
    doc.lines += table(["study", "full size", "scaled down (run here)"], rows)


def section_fig2(doc: Doc) -> None:
    r = doc.timed("fig2", studies.fig2)
    png = doc.timed("fig2", studies.fig2_plot, r, doc.figures / "fig2_cables.png")
    from solvers import load_robot, workspace_mass_limit

    ml = workspace_mass_limit(load_robot("cdpr21", d=r["d"]), r["pose"][0])
    doc.lines += ["## Fig. 2: when does cable 2 stop dipping below B? (V.A.2)", ""]
    doc.lines += table(COMPARE, [
        ["mass above which no point of cable 2 is below B, B = (0.2, -5), d = 10 m", "8.7 kg",
         f"{f(r['M_cross'], 5)} kg", "exact",
         f"S_M solved by Newton ({r['iterations']} iterations from the analytic guess). We do not reproduce "
         f"8.7 kg: at 8.7 kg cable 2 still dips {f(-r['low_at_paper_mass'])} m below B. With everything else "
         f"unchanged, 8.7 kg would need mu = {f(r['mu_for_paper_mass'])} kg/m instead of {r['mu']} kg/m; the "
         "paper's Fig. 2 may have used another cable, which it does not say."],
        ["lowest point of cable 2 relative to z_B, 1 % below / above that mass", "below / not below",
         f"{f(r['low_below'])} m / {f(r['low_above'])} m", "exact", "the crossing is where Fz_2 = 0"],
        ["M_l(d = 10, x_min = 0.2) over the workspace and where", "n/a",
         f"{f(ml[0], 5)} kg at ({f(ml[1])}, {f(ml[2])})", "exact",
         "the workspace limit is attained at this very pose (the corner x_min, -d/2), so Fig. 2's mass "
         "is M_l(10, 0.2)"],
    ])
    doc.lines += [doc.image(png, "Fig. 2: the cables below and above the crossing mass"), ""]


def section_table1(doc: Doc) -> None:
    r = doc.timed("table1", studies.table1)
    png = doc.timed("table1", studies.table1_plot, r, doc.figures / "table1_convergence.png")
    paper = {10.0: "[1, 203]", 9.0: "[1e-5, 647]", 5.0: "[1e-5, 99]", 3.0: "[1e-5, 1.2]", 1.0: "[1e-5, 0.4]"}
    M = r["M"]
    rows = []
    for row in r["rows"]:
        runs = row["runs"]
        main = max(runs, key=lambda ab: np.log(ab[1] / ab[0])) if runs else None
        gaps = len(runs) - 1
        note = f"converges on every grid mass from {f(main[0])} to the grid's top {f(M[-1])} kg" if main and \
            main[1] == M[-1] else "see the plot"
        if gaps > 0:
            note += f"; below that, {gaps} isolated converging run(s) between {f(runs[0][0])} and {f(runs[-2][1])} kg"
        rows.append([f"y_b = {row['y']:g} m", paper[row["y"]],
                     f"[{f(main[0])}, {f(main[1])}]" if main else "none", "exact",
                     note + f"; {row['iterations'][0]}-{row['iterations'][1]} iterations"])
    doc.lines += ["## Table I: masses for which Newton from S_r converges, 3-1 IK at x_b = 10, z_b = -20 (VI.A)", "",
                  f"A log grid of {len(M)} masses from {f(M[0])} to {f(M[-1])} kg ({f(len(M) / np.log10(M[-1] / M[0]), 2)} per "
                  f"decade) for each y_b, all {r['problems']:,} problems in one batched Newton ({f(r['solve_s'] * 1e3)} ms). "
                  "Ours = the longest interval of consecutive converging grid masses.", ""]
    doc.lines += table(["y_b", "paper M range (kg)", "ours (kg)", "source", "note"], rows)
    mains = {row["y"]: max(row["runs"], key=lambda ab: np.log(ab[1] / ab[0])) for row in r["rows"] if row["runs"]}
    top = all(b == M[-1] for _, b in mains.values())
    ext = doc.timed("table1", studies.table1, M_min=M[-1], M_max=1e8, per_decade=5)
    ext_ok = all(all(row["converged"]) for row in ext["rows"])
    low = ", ".join(f"{f(a)} kg (y_b = {y:g} m)" for y, (a, _) in mains.items())
    doc.lines += [("We do not reproduce the paper's upper limits: our Newton from S_r keeps converging up to the top of "
                   f"the grid ({f(M[-1])} kg{'; and on every mass up to 1e8 kg of a coarser extension' if ext_ok else ''}), where the paper's stops at "
                   "0.4-647 kg. " if top else "") +
                  "Our Newton is scaled (relative residuals and steps), uses cancellation-free catenary formulas and "
                  "the analytic Jacobian; the paper does not describe its Newton (threshold, scaling, formulas), so "
                  "the ranges measure the two implementations as much as S_r. Masses above a few hundred kg are far "
                  "beyond the 4 mm cable's rated load (12 kN at 1 % strain): the scan is mathematical. At the low end "
                  f"the paper converges from 1e-5 kg except for y_b = 10 m (from 1 kg); ours from {low}, with failures "
                  "below (the S_r forces of a near-weightless load are tiny against the cables' own weight).", "",
                  doc.image(png, "Table I: convergence of Newton from S_r over M"), ""]


def section_sr(doc: Doc) -> dict:
    r = doc.timed("sr", studies.sr_statistics, doc.results)
    doc.sr = r
    doc.used |= {x["dataset"] for x in r.values() if "dataset" in x}

    def fig(key):
        x = r[key]
        return f"{x['failures']:,} / {x['rows']:,} ({pct(x['failure_share'])})"

    def it(key, interior=False):
        return iteration_range(r[key]["interior"] if interior else r[key])

    def why(key):
        x = r[key]
        parts = []
        if "no_sag" in x:
            parts.append(f"{x['failures'] - x['no_sag']['failures']:,} of the failures have a cable dipping below B "
                         f"({x['no_sag']['failures']:,} failures among the {x['no_sag']['rows']:,} rows without)")
        if "near_winch" in x:
            parts.append(f"{x['near_winch']['failures']:,} have B within 1 m of a winch's vertical "
                         f"({x['near_winch']['rows']:,} rows are there)")
        if "any_root" in x:
            parts.append(f"without the admissibility check Newton converges on {x['any_root']:,} rows, "
                         f"{x['nonphysical']:,} of them to a non-physical root")
        return "; ".join(parts)

    doc.lines += ["## Newton from S_r alone (V.A.2, V.B, VI.A, VI.B)", "",
                  "From the datasets' `sr_converged` / `sr_iterations` columns (S_r + Newton with our settings).", ""]
    doc.lines += table(COMPARE, [
        ["2-1 IK, M >= M_l(pose) (1 to 10 x the limit): failures", "always converges", fig("ik21_above_limit"), "exact",
         f"iterations {it('ik21_above_limit')}; random poses over the ik21 workspace (d = 10 m)"],
        ["2-1 IK, M < M_l(pose) (verify_ik21, 2000 rows): failures", "not always (implied: why NNs are used)",
         fig("ik21_verify"), "exact",
         f"iterations {it('ik21_verify')}; masses log-uniform from 0.01 kg to the limit, down to 0.01 kg. "
         + ("With our Newton S_r alone solves the whole 2-1 IK: the NNs are not needed there"
            if r["ik21_verify"]["failures"] == 0 else "")],
        ["2-1 DK, nylon, d = 20, L0 <= 2d: failures", "always converges (4-13 iterations)", fig("dk21_L0_2d"), "exact",
         f"iterations {it('dk21_L0_2d')}; L0 uniform in [1, 40] m, M in [1, 50] kg, rows with an admissible "
         f"equilibrium and tensions <= 2 kN. {why('dk21_L0_2d')}. We do not reproduce the claim on uniformly drawn "
         "lengths: when |L0_1 - L0_2| is large B hangs close to the vertical of a winch with the other cable sagging "
         "below it, and S_r (the circles' intersection, or none) is far; mostly Newton then converges to a mirrored "
         "or over-stretched root. The paper does not say how its lengths were drawn. With interior Newton, which "
         f"starts B between the winches, S_r fails on {r['dk21_L0_2d']['interior']['failures']:,} of these rows "
         f"(iterations {it('dk21_L0_2d', interior=True)})"],
        ["2-1 DK, L0 <= 1.6 d (verify_dk21, 499 rows)", "n/a", fig("dk21_verify"), "exact",
         f"iterations {it('dk21_verify')}. {why('dk21_verify')}"],
        ["2-1 DK training grid (dk21)", "n/a", fig("dk21_train"), "exact", why("dk21_train")],
        ["3-1 IK verification set: failures", "25 / 1000", fig("ik31_verify"), "exact",
         "our verify_ik31 is harder than the paper's: 25 % of the poses 0.05-0.5 m from a vertical plane of the prism, "
         "M log-uniform in [0.01, 500] kg"],
        ["3-1 IK, paper-like domain (uniform in the 0.1 m inner triangle, M uniform 1-101 kg)", "25 / 1000",
         fig("ik31_paper_domain"), "exact", f"iterations {it('ik31_paper_domain')}"],
        ["3-1 IK training grid", "n/a", fig("ik31_train"), "exact", "18,480 grid rows"],
        ["3-1 DK verification set: failures", "86.5 %", fig("dk31_verify"), "exact",
         "L0 uniform in [1, 31] m, M in [1, 101] kg, rows with an admissible equilibrium, tensions <= 12 kN; "
         + why("dk31_verify")],
        ["3-1 DK training grid", "n/a", fig("dk31_train"), "exact", why("dk31_train")],
    ])
    return r


def section_mass_limit(doc: Doc) -> None:
    opened = doc.open_study("mass_limit", "2-1 mass limit M_l(d, x_min) (V.A.2)", studies.mass_limit_study)
    if opened is None:
        return
    run, r, src = opened
    best, sp, ce = r["best"], r["paper_2_softplus"], r["paper_5_celu"]
    train = studies._run_config(run)["dataset"]
    meta = doc.train_meta(run)
    ms = [m["newton_success"] for m in r["models"]]
    tr = studies._table(run)
    per_nn = float((tr.groupby("job_key")["train_s"].first().sum()) / len(tr))
    doc.lines += table(COMPARE, [
        ["training samples", "865 (d in [0.2, 20], 'various x_min')", f(meta["rows"]), "exact",
         f"d in [{train['d_range'][0]}, {train['d_range'][1]}] m x {train['n_ratio']} values of x_min/d; d <= 2 m "
         "leaves the workspace z in [-d/2, -1] empty"],
        ["verification samples", "1000", f(r["rows"]), "exact", "d uniform, x_min/d log-uniform in [0.01, 0.2]"],
        ["mean % error on M_l over the NNs", "0.32-1.19 %", f"{f(r['mape_range'][0])}-{f(r['mape_range'][1])} %", src,
         f"best: {best['model_id']}"],
        ["2 layers Softplus", "0.32 %", f"{f(sp['mape_M_l'])} % (max {f(sp['maxape_M_l'])} %)" if sp else "not in the run", src, ""],
        ["5 layers CELU", "0.37 %", f"{f(ce['mape_M_l'])} % (max {f(ce['maxape_M_l'])} %)" if ce else "not in the run", src, ""],
        ["Newton on S_M from the NN's M: converges", "always", f"{f(min(ms) * 100)}-{f(max(ms) * 100)} % of the rows "
         f"(to M_l within 1e-6: {f(min(m['newton_exact'] for m in r['models']) * 100)} % at worst)", src,
         "started at the pose where M_l is attained, the NN's M, the other unknowns from S_r at that mass"],
        ["mean Newton iterations (2 x Softplus / 5 x CELU)", "6.55 / 8.59",
         f"{f(sp['mean_iter']) if sp else 'n/a'} / {f(ce['mean_iter']) if ce else 'n/a'}", src,
         f"without any NN, the analytic S_M guess (catenary vertex at B) converges on "
         f"{pct(r['analytic_guess']['newton_success'])} in {f(r['analytic_guess']['mean_iter'])} iterations "
         f"(its M is {f(r['analytic_guess']['mape_M'])} % off on average): S_M is easy for our Newton"],
        ["prediction time", "~0.3 ms", f"{f(r['predict_one_us'][0])} us one at a time (max {f(r['predict_one_us'][1])}); "
         f"{f(best['predict_us'])} us per row batched", src, "numpy forward pass, no torch"],
        ["training time per NN", "~4 min", f"{f(per_nn)} s", src, "a bundle's wall time / its NNs (batched training)"],
    ])
    if r["attained_at_corner"]:
        doc.lines += ["In every verification row M_l is attained at the workspace corner (x_min, -d/2): the sagging "
                      "cable is then the longest and the most horizontal.", ""]


def section_ik21(doc: Doc) -> None:
    run = doc.open_section("ik21", "2-1 IK (V.A)")
    if run is None:
        return
    r = doc.timed("ik21", studies.ik21_pose_error, run)
    s = doc.timed("ik21", studies.strategy_figures, run)
    if s:
        doc.used.add(s["heldout"]["heldout_dataset"])
    src = doc.source("ik21")
    best = next(m for m in r["models"] if m["model_id"] == r["by_l0_error"][0])
    meta = doc.train_meta(run)
    succ = [m["newton_success"] for m in r["models"]]
    pe = best.get("pose_error", {})
    rows = [
        ["training pairs (M, pose)", "8,558", f(meta["rows"]), "exact" if src == "full" else src,
         "48 x 17 poses x 12 masses log-spaced below the pose's mass limit (ik21, 8,568 rows; the paper does not "
         "give its sampling)"],
        ["verification samples", "2,000", f(r["rows"]), "exact", "random poses, M log-uniform from 0.01 kg to the limit"],
        ["max % error L0_1 / L0_2", "7.5 % / 15.32 %", f"{f(best['maxape_L0_1'])} % / {f(best['maxape_L0_2'])} %", src,
         f"the model with the lowest mean L0 error: {best['model_id']}"],
        ["mean % error L0_1 / L0_2", "0.695 % / 2.75 %", f"{f(best['mape_L0_1'])} % / {f(best['mape_L0_2'])} %", src, ""],
        ["mean error L0_1 / L0_2", "5.5 / 32.58 cm", f"{f(best['mae_L0_1'] * 100)} / {f(best['mae_L0_2'] * 100)} cm", src, ""],
        ["pose reached with the NN's lengths (DK of predicted L0): distance to the target", "up to ~1 m",
         f"max {f(pe.get('max_m'))} m, mean {f(pe.get('mean_m'))} m" if pe else "n/a", src,
         f"{pe.get('invalid', 0)} of {pe.get('rows', 0)} predicted length pairs have no admissible equilibrium "
         f"(too short: a stiff cable would need > 5 % strain), {pe.get('failed', 0)} DK failures; "
         f"{pe.get('over_0.1m', 0)} poses more than 10 cm off" if pe else ""],
        ["Newton from the NN alone solves", "~60 %", f"{f(max(succ) * 100)} % (best; {f(min(succ) * 100)} % worst NN)", src, ""],
    ]
    if s:
        h = s["heldout"]
        rows += [
            ["strategy", "S_r / NN for each L0 (4 combinations)", " -> ".join(f"`{g}`" for g in s["order"]), src,
             "synthesized (greedy min-sum set cover over S_r, the NNs and block mixtures), not picked by hand"],
            ["strategy failures", "0 (verification set)",
             f"{h['synthesis_failures']} / {h['synthesis_rows']} (synthesis set), {h['failures']} / {h['rows']:,} (held-out)",
             src, "held-out = a fresh random set, no fallback" +
             (f"; the robust fallback solves {h.get('fallback_solved', 0)} of the held-out failures" if h["failures"] else "")],
            ["Newton calls (mean / max)", "<= 4", f"{f(h['mean_newton_calls'])} / {h['max_newton_calls']}", src, ""],
            ["time per IK", "< 3 ms", f"{f(s['latency_us'][0] / 1e3)} ms mean, {f(s['latency_p99_us'] / 1e3)} ms p99, "
             f"{f(s['latency_us'][1] / 1e3)} ms max (one row at a time, {s['latency_rows']} rows); "
             f"{f(h['time_us_per_solve'])} us per row batched", src,
             "Python + numpy; the paper does not say what it timed"],
        ]
    doc.lines += table(COMPARE, rows)
    doc.lines += table(["NN", "mean % L0_1", "mean % L0_2", "max % L0_2", "Newton from NN", "DK pose error max / mean (m)"],
                       [[m["model_id"], f(m["mape_L0_1"]), f(m["mape_L0_2"]), f(m["maxape_L0_2"]), pct(m["newton_success"]),
                         f"{f(m['pose_error']['max_m'])} / {f(m['pose_error']['mean_m'])}" if "pose_error" in m else ""]
                        for m in r["models"]])
    if s:
        doc.lines += [doc.image(_coverage(doc, s, "ik21"), "2-1 IK strategy coverage"), ""]


def _coverage(doc: Doc, s: dict, key: str) -> Path:
    from sweep.plots import coverage_curve

    h = s["heldout"]
    return coverage_curve(s["order"], h["coverage"], h["rows"], doc.figures / f"coverage_{key}.png",
                          f"{key}: strategy coverage on the held-out set ({h['rows']:,} rows, no fallback)")


def section_dk21(doc: Doc) -> None:
    opened = doc.open_study("dk21", "2-1 DK (V.B)", studies.dk21_iterations)
    if opened is None:
        return
    run, r, src = opened
    meta = doc.train_meta(run)
    models = [m for m in r["models"] if "less" in m]
    best = min(models, key=lambda m: (m["nn_failures"], m["nn_mean_iter"] or 99))
    sr = r["sr"]
    doc.lines += table(COMPARE, [
        ["training samples (L0 <= 1.6 d, M in [1, 50] kg)", "4,400", f(meta["rows"]), "exact",
         "L0_i on 1..32 m step 1 x 5 masses, kept when an admissible equilibrium exists with tensions <= 2 kN "
         f"({meta['candidates']:,} candidates)"],
        ["verification samples", "499", f(r["rows"]), "exact", "L0_i, M uniform on the same ranges"],
        ["Newton from S_r on them", "n/a", f"{sr['failures']} failures, {sr['iterations'][0]}-{sr['iterations'][1]} "
         f"iterations (mean {f(sr['mean_iter'])})", "exact", ""],
        ["Newton from the NN: iterations", "mean 4.048, 3-12",
         f"mean {f(best['nn_mean_iter'])}, {best['nn_iterations'][0]}-{best['nn_iterations'][1]}; "
         f"{best['nn_failures']} failures" if best["nn_iterations"] else "no convergence", src,
         f"best NN {best['model_id']}"],
        ["I_n < I_r / = / > (rows where both converge)", "29 / 323 / 147 (of 499)",
         f"{best['less']} / {best['equal']} / {best['greater']} (of {best['both']})", src, ""],
        ["conclusion", "a NN is of no interest for this DK",
         ("same: where both converge the NN rarely saves iterations" if best["less"] <= best["greater"]
          else "where both converge the NN saves iterations more often than it costs some"), src,
         f"but S_r fails on {sr['failures']} of {sr['rows']} rows here (see *Newton from S_r alone*): the NN's guess "
         f"solves {best['rescued']} of those, {best['both_fail']} fail from both"],
    ])
    doc.lines += table(["NN", "failures", "S_r failures it solves", "mean I_n", "I_n < I_r", "=", ">"],
                       [[m["model_id"], m["nn_failures"], m["rescued"], f(m["nn_mean_iter"]), m["less"], m["equal"],
                         m["greater"]] for m in models])
    png = _dk21_plot(doc, r, best)
    doc.lines += [doc.image(png, "2-1 DK: Newton iterations from the NN and from S_r"), ""]


def _dk21_plot(doc: Doc, r: dict, best: dict) -> Path:
    from sweep.plots import plt

    path = doc.figures / "dk21_iterations.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    both = np.asarray(best["nn_converged"]) & np.asarray(r["sr_converged"])
    diff = (np.asarray(best["I_n"]) - np.asarray(r["sr_iterations_all"]))[both]
    fig, ax = plt.subplots(figsize=(6.0, 3.4))
    lo, hi = int(diff.min()), int(diff.max())
    ax.hist(diff, bins=np.arange(lo - 0.5, hi + 1.5), color="tab:blue")
    ax.set(xlabel="I_n - I_r (Newton iterations from the NN minus from S_r)", ylabel="rows",
           title=f"2-1 DK, {best['model_id']}: the {both.sum()} of {r['rows']} rows where both converge")
    ax.title.set_fontsize(9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def section_ik31(doc: Doc) -> None:
    doc.lines += ["## 3-1 IK (VI.A)", ""]
    rows, shown = [], []
    sr = getattr(doc, "sr", None)
    if sr:
        rows.append(["S_r failures on the verification set", "25 / 1000",
                     f"{sr['ik31_verify']['failures']} / {sr['ik31_verify']['rows']} (ours, with near-plane poses); "
                     f"{sr['ik31_paper_domain']['failures']} / {sr['ik31_paper_domain']['rows']} (paper-like domain)",
                     "exact", "see *Newton from S_r alone*"])
    for key, label, paper_train, paper_nn, paper_l0 in (
            ("ik31", "no filter", "17,776", "14 (best 4 NNs)", "~200 m on L0_1"),
            ("ik31_lowfilter", "lowest point >= z_B - 1 m", "13,155", "10", "3-5 m")):
        run, scale = doc.runs[key]
        if run is None:
            rows.append([f"{label}: models", "", NOT_RUN, "", ""])
            continue
        shown.append(key)
        src = scale["size"]
        tr = studies._table(run)
        meta = doc.train_meta(run)
        best = tr.sort_values("newton_success", ascending=False).iloc[0]
        n_verify = int(studies._verify(run, tr).meta["rows"])
        fails = int(round((1 - best["newton_success"]) * n_verify))
        rows += [
            [f"{label}: training samples", paper_train, f"{meta['rows']:,}", src,
             "18,480-row grid (210 xy x 8 z x 11 M; the paper: 1616 xy) and its lowest-point subset (72.6 %; the "
             "paper: 74.0 %)" + (", subsampled" if src == "small" else "")],
            [f"{label}: best single-NN failures on the verification set", paper_nn, f"{fails} / {n_verify}", src,
             f"{best['model_id']}"],
            [f"{label}: max L0 errors of that NN (L0_1, L0_2, L0_3)", paper_l0,
             ", ".join(f"{f(best[f'max_L0_{i}'])} m" for i in (1, 2, 3)), src, ""],
        ]
        s = doc.timed(key, studies.strategy_figures, run)
        if s:
            h = s["heldout"]
            doc.used.add(h["heldout_dataset"])
            rows += [
                [f"{label}: strategy", "S_r, N_1, N_1 with N_2's Fz_2, N_2", " -> ".join(f"`{g}`" for g in s["order"]), src,
                 "synthesized"],
                [f"{label}: strategy failures, verification / random poses", "0 / 0 of 20,000",
                 f"{h['synthesis_failures']} / {h['synthesis_rows']}, {h['failures']} / {h['rows']:,}", src,
                 f"held-out: a fresh verify_ik31-like set, no fallback (S_r alone solves {pct(h['sr_success'])} of it); "
                 f"synthesized on the {h['synthesis_rows']:,} verification rows" +
                 (f"; the robust fallback solves {h.get('fallback_solved', 0)} of its failures" if h["failures"] else "")],
                [f"{label}: Newton calls (mean / max)", "at most 3", f"{f(h['mean_newton_calls'])} / {h['max_newton_calls']}",
                 src, ""],
            ]
            c = doc.timed(key, studies.strategy_check, run, "verify_ik31", **PAPER_DOMAIN_IK31)
            doc.used.add(c["dataset"])
            rows += [
                [f"{label}: strategy on 20,000 paper-like random poses", "0 failures, at most 3 calls",
                 f"{c['failures']} failures / {c['rows']:,}, calls mean {f(c['mean_newton_calls'])}, max "
                 f"{c['max_newton_calls']}", src,
                 "poses uniform in the triangle 0.1 m inside the prism, z in [-20, -6] m, M uniform in [1, 101] kg "
                 f"(the training grid's ranges); S_r alone solves {pct(c['sr_success'])} of them"],
                [f"{label}: time per IK", "n/a", f"{f(s['latency_us'][0] / 1e3)} ms mean, "
                 f"{f(s['latency_p99_us'] / 1e3)} ms p99, {f(s['latency_us'][1] / 1e3)} ms max (one row at a time)",
                 src, f"batched: {f(h['time_us_per_solve'])} us per row"],
            ]
            doc.strategies = getattr(doc, "strategies", {})
            doc.strategies[key] = s
    for key in shown:
        doc.lines += [f"**{key}**: " + " ".join(doc.run_header(key)).strip(), ""]
    doc.lines += table(COMPARE, rows)
    for key in shown:
        s = getattr(doc, "strategies", {}).get(key)
        if s:
            doc.lines += [doc.image(_coverage(doc, s, key), f"{key} strategy coverage"), ""]


def section_dk31(doc: Doc) -> None:
    run = doc.open_section("dk31", "3-1 DK (VI.B)")
    if run is None:
        return
    scale = doc.runs["dk31"][1]
    src = scale["size"]
    tr = studies._table(run)
    meta = doc.train_meta(run)
    verify = studies._verify(run, tr)
    sr = studies._sr_figures(verify.frame)
    best = tr.sort_values("newton_success", ascending=False).iloc[0]
    s = doc.timed("dk31", studies.strategy_figures, run)
    rows = [
        ["training set T1 (L0_i on 1..31 m step 2, M on 1..101 step 10)", "15,131", f"{meta['rows']:,}",
         "exact" if src == "full" else src,
         "we keep every grid row with an admissible equilibrium and tensions <= 12 kN: 24,200 of 45,056 for the full "
         "grid; the paper's filter is not stated, so its 15,131 is not reproduced" + (" (subsampled here)" if src == "small" else "")],
        ["S_r failures on the verification set", "86.5 %", pct(sr["failure_share"]), "exact", f"{verify.meta['rows']} rows"],
        ["best single-NN failures", "69.4 % (2 layers LeakyReLU)", pct(1 - best["newton_success"]), src, str(best["model_id"])],
    ]
    if s:
        h = s["heldout"]
        doc.used.add(h["heldout_dataset"])
        rows += [
            ["strategy", "81 combinations of 9 + 9 NNs tried in order", " -> ".join(f"`{g}`" for g in s["order"]), src,
             "synthesized"],
            ["strategy failures on 10,000 fresh samples", "0 %", f"{pct(h['failures'] / h['rows'])} ({h['failures']} / {h['rows']:,})",
             src, f"no fallback; synthesized on the {h['synthesis_rows']:,} verification rows, where "
                  f"{h['synthesis_failures']} stay unsolved by every candidate; S_r alone solves {pct(h['sr_success'])} "
                  "of the held-out set" +
                  (f"; the robust fallback solves {h.get('fallback_solved', 0)} of the failures" if h["failures"] else "")],
            ["mean Newton calls", "3.07", f(h["mean_newton_calls"]), src, f"max {h['max_newton_calls']}"],
            ["mean Newton iterations", "17.6", f(h["mean_iterations"]), src, "total over the calls"],
            ["time per DK (mean / worst)", "2-3 ms / ~8 ms",
             f"{f(s['latency_us'][0] / 1e3)} / {f(s['latency_us'][1] / 1e3)} ms (p99 {f(s['latency_p99_us'] / 1e3)} ms)",
             src, f"one row at a time in Python/numpy on a shared machine, {s['latency_rows']} rows: "
                  f"{f(s['latency_us'][0] / 1e3 / h['mean_iterations'], 2)} ms per Newton iteration on average (the "
                  "failed calls run to max_iter); "
                  f"batched: {f(h['time_us_per_solve'])} us per row"],
        ]
    doc.lines += table(COMPARE, rows)
    if s:
        doc.lines += [doc.image(_coverage(doc, s, "dk31"), "3-1 DK strategy coverage"), ""]


def section_datasets(doc: Doc) -> None:
    from sweep.data import Dataset

    rows = []
    for path in sorted((doc.results / "datasets").glob("*/meta.json")):
        if path.parent.name not in doc.used:
            continue
        ds = Dataset.open(path.parent)
        m = ds.meta
        drops = "; ".join(f"{v:,} {k}" for k, v in m["dropped"].items()) or "none"
        rows.append([f"`{ds.id}`", f"{m['rows']:,}", f"{m['candidates']:,}", f"{m['elapsed_s']:.1f}", drops])
    doc.lines += ["## Datasets", "",
                  "The datasets behind the numbers of this page (exact labels; `sr_*` columns: Newton from S_r). The "
                  "sampling of each is documented in `conf/dataset/<name>.yaml`; where the paper's is unstated "
                  "we chose a documented one (2-1 IK masses below the pose's limit; mass-limit d from 2.2 m; "
                  "the 3-1 lattice 0.1 m inside the prism).", ""]
    doc.lines += table(["dataset", "rows", "candidates", "time (s)", "dropped"], rows)


def section_compute(doc: Doc) -> None:
    rows = []
    for s in PLAN:
        run, scale = doc.runs[s.key]
        rows.append([s.key, f"`{run.name}`" if run else NOT_RUN, scale["size"] if scale else "",
                     "; ".join(scale["what"]) if scale and scale["what"] else ("" if run else ""),
                     doc.sweep_time(s.key), f"{f(doc.analysis_s.get(s.key, 0.0))} s"])
    for key in ("fig2", "table1", "sr", "interior"):
        if key in doc.analysis_s:
            size = "" if key == "interior" else "exact"  # interior: S_r sets and the runs' strategies
            rows.append([key, "", size, "", "", f"{f(doc.analysis_s[key])} s"])
    total = sum(rec.get("total_s", 0) for rec in doc.timings.values())
    doc.lines += ["## Compute", "",
                  f"Sweep + synthesis wall time recorded here: {f(total / 60, 3)} min in all; the analyses of this "
                  "page (DK of predicted lengths, latencies, Table I, Fig. 2, S_r sets, interior Newton) "
                  f"{f(sum(doc.analysis_s.values()))} s.", ""]
    doc.lines += table(["study", "run", "size", "what was scaled down", "sweep + synth wall time", "analysis time"], rows)


def _calls(x: dict) -> str:
    return (f"{x['failures']:,} / {x['rows']:,} failures, {f(x['mean_newton_calls'])} calls "
            f"(max {x['max_newton_calls']}), {f(x['mean_iterations'])} iterations, {f(x['time_us_per_solve'])} us/row")


def section_interior(doc: Doc) -> None:
    """Interior Newton (ours) against the paper's plain Newton: S_r alone, and every strategy."""
    tau = studies.INTERIOR_NEWTON.interior
    doc.lines += [
        "## Interior Newton (ours, not in the paper)", "",
        "Plain Newton, the paper's, crosses freely to Fx < 0, where the catenary's sag term (it depends on |Fx| "
        "only) has mirrored, non-physical roots; that is where most of its failures end (the *non-physical root* "
        "counts above). cdpr-sweep's default Newton keeps its iterates in the admissible region: the guess is moved "
        "inside (Fx_i > 0, L0_i > 0, B below the winches, at least 1 % of each unknown's scale; for the DK also B "
        "between the winches' verticals, with the straight-leg forces there: about half the rigid DK poses lie "
        f"outside) and each step is cut to at most tau = {tau} of the way to the sign bounds (the fraction-to-the-"
        "boundary rule of interior-point methods; `solvers.newton.NewtonOptions.interior`). Near a root inside "
        "the region the full step is taken, so convergence stays quadratic, and the roots are the same (the tests "
        "compare them). The paper's "
        "studies above use plain Newton (`newton.interior: null` in `conf/experiment/paper_*.yaml`); here the same "
        "sets and strategies with interior Newton.", ""]
    sr = getattr(doc, "sr", None)
    if sr:
        rows = []
        for key, x in sr.items():
            i = x["interior"]
            rows.append([f"`{key}`", f"{x['rows']:,}", f"{x['failures']:,} ({pct(x['failure_share'])})",
                         f"{i['failures']:,} ({pct(i['failure_share'])})",
                         iteration_range(i)])
        doc.lines += ["Newton from S_r alone (the sets of *Newton from S_r alone*):", ""]
        doc.lines += table(["set", "rows", "plain Newton: failures", "interior Newton: failures", "interior: iterations"], rows)
    rows = []
    for key in ("ik21", "ik31", "ik31_lowfilter", "dk31"):
        run, scale = doc.runs[key]
        if run is None or not (run / "strategy.yaml").is_file():
            continue
        checks = [("held-out", None, {})] + ([("fresh", "verify_dk31", FRESH_DK31)] if key == "dk31" else [])
        for label, dataset, overrides in checks:
            plain, inside = (doc.timed("interior", studies.strategy_check, run, dataset, newton, **overrides)
                             for newton in (studies.PAPER_NEWTON, studies.INTERIOR_NEWTON))
            doc.used.add(inside["dataset"])
            rows.append([key, f"{label} `{inside['dataset']}`", _calls(plain), _calls(inside), scale["size"]])
    if rows:
        doc.lines += ["Each study's strategy (synthesized with plain Newton, order unchanged), without the fallback; "
                      "times batched, one run each here:", ""]
        doc.lines += table(["study", "set", "plain Newton (the paper's)", "interior Newton (ours)", "source"], rows)


def section_open(doc: Doc) -> None:
    doc.lines += ["## Open points", "",
                  "- The NN accuracy figures of the small runs are far from the paper's (minutes of training instead "
                  "of hours): rerun the full-size commands above to compare them; the strategy figures (failures, "
                  "calls) are what the method is about and are less sensitive to NN accuracy.",
                  "- Fig. 2: 20.23 kg against the paper's 8.7 kg; it would take mu = 0.034 kg/m. Unresolved.",
                  "- Table I: no upper mass limit of S_r convergence with our Newton; the paper's Newton is not described.",
                  "- 2-1 DK from S_r: the paper's 'always converges for L0 <= 2d' does not hold on uniformly drawn "
                  "lengths here with plain Newton (about half fail, nearly all with B near a winch's vertical and a cable "
                  "sagging below B, mostly by converging to a non-physical root). Either the paper's lengths avoid that "
                  "region or its S_r differs from the circles' intersection (`solvers.guesses.rigid_dk`): for about half "
                  "of these lengths the circles meet outside the winches' span, and the rigid tensions push. Interior "
                  "Newton, which starts B between the winches, "
                  + (f"fails on {doc.sr['dk21_L0_2d']['interior']['failures']:,} of those "
                     f"{doc.sr['dk21_L0_2d']['rows']:,} rows (*Interior Newton*)." if getattr(doc, "sr", None)
                     else "is compared in *Interior Newton*."),
                  "- 2-1 IK: S_r alone never fails on our sets, so the NN strategy has nothing to rescue; the paper's ~60 % "
                  "(NN alone) and its need for 4 L0 combinations are not reproduced with our Newton.",
                  "- Strategies are synthesized on the 1000-row verification set; rows of the larger held-out sets that "
                  "no candidate solved on the synthesis set can remain (see the failure rows; all were solved by the "
                  "robust fallback). A larger synthesis set (`verify.size`) is the obvious next step for ik31/dk31.",
                  "- Dropped labels: rows where the robust ground-truth solver gave up are left out of the datasets "
                  "(e.g. 52 of the dk21 grid, see *Datasets*); they are hard rows that no figure here counts.",
                  "- 3-1 DK training set: 24,200 rows against the paper's 15,131 (its tension/length filter is unstated); "
                  "3-1 IK lattice 210 xy points against 1616 base (x, y) points in the paper (its 17,776 = 1616 x 11 "
                  "masses suggests one z per xy point, which the paper does not explain).",
                  "- 2-1 IK and DK: the paper does not give the architectures (IK) or the epochs (both); ours are in "
                  "`conf/space/paper_ik21.yaml`, `conf/model/paper_dk21.yaml`.",
                  "- Times: Python/numpy here, batched where the paper solves one problem at a time; we give both the "
                  "one-at-a-time latency and the batched cost per row.", ""]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--results", default="results", help="results root (sweep folders, datasets/)")
    p.add_argument("--out", default="docs/paper.md")
    p.add_argument("--figures", default=None, help="PNG folder (default: figures/ next to --out)")
    p.add_argument("--only", nargs="+", choices=STUDIES, default=None, help="compute only these studies")
    args = p.parse_args(argv)
    out = Path(args.out)
    figures = Path(args.figures) if args.figures else out.parent / "figures"
    doc = Doc(Path(args.results), out, figures, set(args.only or ()))
    section_header(doc)
    section_commands(doc)
    for key, fn in (("fig2", section_fig2), ("mass_limit", section_mass_limit), ("ik21", section_ik21),
                    ("dk21", section_dk21), ("sr", section_sr), ("table1", section_table1)):
        if doc.wanted(key):
            fn(doc)
    if doc.wanted("ik31") or doc.wanted("ik31_lowfilter"):
        section_ik31(doc)
    if doc.wanted("dk31"):
        section_dk31(doc)
    if doc.wanted("interior"):
        section_interior(doc)
    section_datasets(doc)
    section_compute(doc)
    section_open(doc)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(doc.lines) + "\n")
    print(f"wrote {out} ({len(doc.lines)} lines) and {len(list(figures.glob('*.png')))} PNGs in {figures}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
