"""Results tables and queries, the report's PNGs, workspace key indicators."""

import json
import subprocess
import sys

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pytest

from solvers import load_robot, solve_ik
from solvers.cable import tensions
from sweep.jobs import JobStore
from sweep.results import format_table, load, query
from sweep.workspace import grid_poses, solve_workspace


@pytest.fixture
def generated(tmp_path):
    """Two sweeps of generated rows (4 jobs x 3 models each) and one failed job."""
    rng = np.random.default_rng(0)
    for name in ("sweepA", "sweepB"):
        store = JobStore(tmp_path / name)
        for j in range(4):
            rows = [{"model_id": f"{name}-{j}-{m}", "formulation": ["Fx1_Fz1_Fz2", "Fx2_Fz1_Fz2"][m % 2],
                     "layers": 2 + (j % 3), "activation_1": ["relu", "celu", "tanh"][m],
                     "activations": ["relu", "celu", "tanh"][m], "newton_success": float(rng.random()),
                     "mean_iter": float(rng.uniform(4, 9)), "final_loss": float(rng.uniform(0, 1))}
                    for m in range(3)]
            store.run(f"{name}{j:02d}", {"j": j, "name": name}, lambda d, rows=rows: rows)
        store.run("broken", {"bad": True}, lambda d: 1 / 0, raise_errors=False)
    return tmp_path


def test_load_several_sweeps_with_failed_jobs(generated):
    t = load(generated / "sweepA", generated / "sweepB")
    assert len(t) == 2 * (12 + 1)
    assert set(t["sweep"]) == {"sweepA", "sweepB"}
    failed = t[t["status"] == "failed"]
    assert len(failed) == 2 and failed["error"].str.contains("ZeroDivisionError").all()
    assert str(t["layers"].dtype) == "Int64"
    assert len(load(generated / "sweep*")) == len(t)  # globs


def test_filter_sort_top_group(generated):
    t = load(generated / "sweepA")
    sel = query(t, where="layers >= 3 and activation_1 == 'celu'", sort=["-newton_success"], top=20)
    assert len(sel) > 0 and (sel["layers"] >= 3).all() and (sel["activation_1"] == "celu").all()
    assert list(sel["newton_success"]) == sorted(sel["newton_success"], reverse=True)
    assert len(query(t, sort=["mean_iter"], top=3)) == 3
    g = query(t[t["status"] == "ok"], group_by=["activations"], sort=["-newton_success"])
    assert set(g["activations"]) == {"relu", "celu", "tanh"} and g["n"].sum() == 12
    ok = t[t["status"] == "ok"]
    np.testing.assert_allclose(g.set_index("activations").loc["celu", "newton_success"],
                               ok[ok["activations"] == "celu"]["newton_success"].mean())
    with pytest.raises(ValueError):
        query(t, sort=["-nope"])


def test_formats(generated):
    t = query(load(generated / "sweepA"), where="status == 'ok'", sort=["-newton_success"], top=5)
    cols = ["model_id", "newton_success"]
    back = pd.read_csv(pd.io.common.StringIO(format_table(t, "csv", cols)))
    assert list(back.columns) == cols and len(back) == 5
    records = json.loads(format_table(t, "json", cols))
    assert [r["model_id"] for r in records] == list(t["model_id"])
    md = format_table(t, "markdown", cols).splitlines()
    assert md[0].startswith("|") and "model_id" in md[0] and set(md[1]) <= set("|:- ") and len(md) == 7
    assert "newton_success" in format_table(t, "table")


def test_results_cli(generated):
    cmd = [sys.executable, "-m", "sweep.cli", "results", str(generated / "sweepA"), "--where", "layers == 2",
           "--sort", "-newton_success", "--top", "2", "--format", "json", "--cols", "model_id", "layers"]
    out = json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout)
    assert len(out) == 2 and all(r["layers"] == 2 for r in out)
    bad = subprocess.run(cmd[:5] + ["--where", "layers >>> 2"], capture_output=True, text=True)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr


def test_report_writes_its_pngs(smoke_run):
    from sweep.report import write_report
    from sweep.synthesize import SynthOptions, synthesize

    root, _ = smoke_run
    run_dir = root / "smoke"
    synthesize(run_dir, SynthOptions(heldout_size=300), progress=False)
    md = write_report(run_dir)
    text = md.read_text()
    pngs = sorted(md.parent.glob("*.png"))
    names = {p.name for p in pngs}
    assert {"pareto.png", "coverage.png", "errors_Fx1_Fz1_Fz2.png", "errors_Fx2_Fz1_Fz2.png"} <= names
    for p in pngs:
        img = mpimg.imread(p)
        assert img.ndim == 3 and img.shape[0] >= 300 and img.shape[1] >= 500
        assert img[..., :3].std() > 0.01  # not a blank canvas
        assert p.name in text
    pareto = mpimg.imread(md.parent / "pareto.png")
    assert pareto.shape[:2] == (round(4.4 * 110), round(6.4 * 110))
    assert "Synthesized strategy" in text


def test_workspace_max_tension_matches_a_direct_solve():
    robot = load_robot("cdpr31")
    frame = solve_workspace(robot, grid_poses(robot, (-4.0, -12.0), 21), M=25.0)
    assert (frame["status"] == "ok").all()
    top = frame.loc[frame["T_max"].idxmax()]
    res = solve_ik(robot, [[top["x"], top["y"], top["z"]]], [25.0])
    N = robot.n_cables
    L0, Fx, Fz = res.x[:, :N], res.x[:, N:2 * N], res.x[:, 2 * N:]
    t_b, t_a = tensions(L0, Fx, Fz, robot.cable.w)
    assert np.max(np.maximum(t_b, t_a)) == pytest.approx(top["T_max"], rel=1e-10)
    assert int(np.argmax(np.maximum(t_b, t_a))) + 1 == top["T_max_cable"]
    assert (frame["clearance"] >= 0).all() and (frame["tension_ratio"] >= 1).all()


def test_workspace_cli_2_1_with_mass_limit(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "sweep.cli", "workspace", "--robot", "cdpr21", "--n", "15",
                           "--out", str(tmp_path)], capture_output=True, text=True, check=True)
    assert "max tension" in proc.stdout and "mass limit" in proc.stdout
    frame = pd.read_csv(tmp_path / "workspace_cdpr21_M10.csv")
    assert frame["z"].min() == pytest.approx(-5.0) and frame["z"].max() == pytest.approx(-1.0)
    assert (tmp_path / "workspace_cdpr21_M10_M_limit.png").stat().st_size > 10_000
