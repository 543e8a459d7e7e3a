"""The paper's studies (docs/paper.md): experiment configs, Table I, Fig. 2, the mass-limit
scoring branch, a tiny end-to-end paper_ik21 run and the tables script on it."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from solvers import load_robot, mass_at_pose, workspace_mass_limit
from solvers.newton import NewtonOptions
from solvers.robot import CONF_DIR, load_cable
from sweep import studies
from sweep.config import register

ROOT = Path(__file__).resolve().parents[1]
PAPER_EXPERIMENTS = sorted(p.stem for p in (CONF_DIR / "experiment").glob("paper_*.yaml"))


def _compose(overrides: list[str]):
    register()
    with initialize_config_dir(config_dir=str(CONF_DIR)):
        return OmegaConf.to_object(compose("config", overrides=overrides))


@pytest.mark.parametrize("name", PAPER_EXPERIMENTS)
def test_paper_experiment_composes(name):
    from sweep.app import bundle_count

    cfg = _compose([f"experiment={name}"])
    assert cfg.name == name
    n_arch, n_jobs = bundle_count(cfg)
    assert n_arch >= 1 and n_jobs >= 1
    assert cfg.dataset.problem == cfg.verify.problem and cfg.dataset.robot == cfg.verify.robot
    if name.endswith("_small"):
        full = _compose([f"experiment={name[:-len('_small')]}"])
        assert cfg.model.epochs < full.model.epochs  # scaled down, same study
        assert (cfg.dataset.kind, cfg.verify.name) == (full.dataset.kind, full.verify.name)


def test_every_study_has_both_sizes():
    for study in studies.PLAN:
        assert study.experiment in PAPER_EXPERIMENTS and study.small in PAPER_EXPERIMENTS


def test_paper_settings_in_full_configs():
    ml = _compose(["experiment=paper_mass_limit"])
    assert (ml.model.width, ml.model.epochs, ml.model.batch_size) == (200, 3000, 90)
    assert ml.dataset.name == "mass_limit21" and ml.verify.size == 1000
    dk = _compose(["experiment=paper_dk21"])
    assert dk.model.width == 164 and sorted(dk.space.layers) == [4, 6] and dk.verify.size == 499
    assert dk.dataset.cable == "nylon5" and dk.dataset.d == 20.0
    assert _compose(["experiment=paper_ik31_lowfilter"]).dataset.lowest_point_margin == 1.0
    for name in PAPER_EXPERIMENTS:  # the paper's plain Newton; the project's default elsewhere
        assert _compose([f"experiment={name}"]).newton.interior is None
    assert _compose(["experiment=demo"]).newton.interior == 0.5


def test_table1_ranges_are_finite_and_ordered():
    r = studies.table1(per_decade=8, M_max=1e3)
    M = np.asarray(r["M"])
    assert M[0] == pytest.approx(1e-5) and M[-1] == pytest.approx(1e3) and np.all(np.diff(M) > 0)
    assert [row["y"] for row in r["rows"]] == [10.0, 9.0, 5.0, 3.0, 1.0]
    for row in r["rows"]:
        assert row["lo"] is not None and np.isfinite(row["lo"]) and np.isfinite(row["hi"])
        assert M[0] <= row["lo"] <= row["hi"] <= M[-1]
        runs = row["runs"]
        assert runs[0][0] == row["lo"] and runs[-1][1] == row["hi"]
        for (a, b), (c, _) in zip(runs, runs[1:]):
            assert a <= b < c  # disjoint, increasing intervals of converging grid masses
        assert 1 <= row["iterations"][0] <= row["iterations"][1] <= NewtonOptions().max_iter
    # the converging masses of every y_b cover a contiguous stretch of realistic loads (1..100 kg)
    for row in r["rows"]:
        ok = np.asarray(row["converged"])
        assert ok[(M >= 1) & (M <= 100)].all()


def test_fig2_crossing_is_the_mass_limit_at_the_pose():
    r = studies.fig2()
    robot = load_robot("cdpr21", d=10.0)
    assert r["M_cross"] == pytest.approx(mass_at_pose(robot, [[0.2, -5.0]]).M[0], rel=1e-12)
    assert r["sagging_cable"] == 2
    assert r["low_below"] < 0.0 and r["low_above"] >= -1e-9 and r["low_at_paper_mass"] < -0.5
    # the workspace limit M_l(10, 0.2) is attained at this very pose
    M_l, x, z = workspace_mass_limit(robot, 0.2)
    assert (M_l, x, z) == pytest.approx((r["M_cross"], 0.2, -5.0), rel=1e-6)
    # the density that would give the paper's 8.7 kg is lighter than Dyneema's 0.079 kg/m
    assert 0 < r["mu_for_paper_mass"] < 0.079
    light = robot.with_cable(load_cable("dyneema4", mu=r["mu_for_paper_mass"]))
    assert mass_at_pose(light, [[0.2, -5.0]]).M[0] == pytest.approx(8.7, rel=1e-4)


def test_fig2_plot(tmp_path):
    path = studies.fig2_plot(studies.fig2(), tmp_path / "fig2.png")
    assert path.is_file() and path.stat().st_size > 10_000


def test_mass_limit_scoring_matches_mass_at_pose():
    from sweep.score import score_mass_limit

    robot = load_robot("cdpr21")
    rows = []
    for d, x_min in ((3.0, 0.1), (10.0, 0.2), (17.5, 1.5)):
        M_l, x, z = workspace_mass_limit(robot.with_d(d), x_min, n_grid=11)
        rows.append({"d": d, "x_min": x_min, "M_l": M_l, "x": x, "z": z})
    frame = pd.DataFrame(rows)
    truth = frame[["M_l"]].to_numpy()
    for rel in (0.0, 0.05):  # exact and 5 % off predictions of M
        row, outcomes = score_mass_limit(robot, frame, truth * (1 + rel), 1e-3, NewtonOptions())
        assert row["mape_M_l"] == pytest.approx(100 * rel, abs=1e-9)
        assert row["newton_success"] == 1.0 and row["newton_exact"] == 1.0
        assert outcomes.converged.all() and (outcomes.iterations >= 1).all()
        assert row["predict_us"] == pytest.approx(1e3 / 3)


def test_tiny_mass_limit_job(tmp_path):
    from sweep.app import run_job

    cfg = _compose(["experiment=paper_mass_limit_small", f"results_root={tmp_path}", "bundle=0",
                    "dataset.n_d=4", "dataset.n_ratio=2", "dataset.mass_limit_grid=9",
                    "verify.size=6", "verify.mass_limit_grid=9", "model.epochs=2", "model.width=8",
                    "space.layers=[2]", "space.activations=[softplus]"])
    out = run_job(cfg)
    assert out["status"] == "ran" and len(out["rows"]) == 1
    row = out["rows"][0]
    assert row["problem"] == "mass_limit" and np.isfinite(row["mape_M_l"])
    assert 0.0 <= row["newton_success"] <= 1.0 and "newton_exact" in row


def _paper_tables():
    spec = importlib.util.spec_from_file_location("paper_tables", ROOT / "benchmarks" / "paper_tables.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_tiny_paper_ik21_run_and_tables(tmp_path):
    from sweep.app import run_job
    from sweep.synthesize import SynthOptions, synthesize

    cfg = _compose(["experiment=paper_ik21", f"results_root={tmp_path}", "bundle=0", "dataset.subsample=40",
                    "verify.size=40", "model.epochs=3", "model.width=8", "space.layers=[2]",
                    "space.activations=[relu,celu]"])
    out = run_job(cfg)
    assert out["status"] == "ran" and len(out["rows"]) == 2
    run = tmp_path / "paper_ik21"
    res = synthesize(run, SynthOptions(heldout_size=40), progress=False)
    assert res.heldout["rows"] == 40

    pose = studies.ik21_pose_error(run, top=1)
    first = next(m for m in pose["models"] if "pose_error" in m)
    assert first["pose_error"]["rows"] == 40 and first["pose_error"]["max_m"] >= first["pose_error"]["mean_m"] >= 0

    out_md = tmp_path / "docs" / "paper.md"
    tables = _paper_tables()
    assert tables.main(["--results", str(tmp_path), "--out", str(out_md), "--only", "fig2", "table1", "ik21",
                        "interior"]) == 0
    text = out_md.read_text()
    for heading in ("## Fig. 2", "## Table I", "## 2-1 IK (V.A)", "## Compute", "## Commands",
                    "## Interior Newton"):
        assert heading in text
    assert "| ik21 | held-out `verify_ik21-" in text  # its strategy, with plain and with interior Newton
    assert "small-size" in text and "model.epochs 3 (paper config: 1500)" in text  # scaled-down run detected
    assert "8.7 kg" in text and "not run" in text  # the other sweep studies are listed as not run
    for png in ("fig2_cables.png", "table1_convergence.png", "coverage_ik21.png"):
        assert (out_md.parent / "figures" / png).is_file()
    assert "](figures/fig2_cables.png)" in text
