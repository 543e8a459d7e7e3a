"""The ``cdpr`` command: solve, mass-limit, errors as one line and exit code 2."""

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from solvers import load_robot

from helpers import random_masses, random_poses


def cdpr(*args, check=True):
    proc = subprocess.run([sys.executable, "-m", "sweep.cli", *args], capture_output=True, text=True)
    if check and proc.returncode != 0:
        raise AssertionError(f"cdpr {' '.join(args)} failed ({proc.returncode}): {proc.stderr}")
    return proc


@pytest.mark.parametrize("ext", ["csv", "parquet"])
def test_solve_ik_file_round_trip(tmp_path, ext):
    robot = load_robot("cdpr31")
    rng = np.random.default_rng(20)
    pose, M = random_poses(robot, 400, rng), random_masses(robot, 400, rng)
    df = pd.DataFrame({"x": pose[:, 0], "y": pose[:, 1], "z": pose[:, 2], "M": M})
    df.loc[3, "M"] = -2.0  # a bad row must not stop the batch
    inp, out = tmp_path / f"in.{ext}", tmp_path / f"out.{ext}"
    df.to_csv(inp, index=False) if ext == "csv" else df.to_parquet(inp)
    cdpr("solve", "ik", "--robot", "cdpr31", "--in", str(inp), "--out", str(out))
    res = pd.read_csv(out) if ext == "csv" else pd.read_parquet(out)
    assert len(res) == len(df)
    np.testing.assert_array_equal(res[["x", "y", "z", "M"]].to_numpy(), df.to_numpy())
    assert res.loc[3, "status"] == "invalid" and "M must be > 0" in res.loc[3, "message"]
    ok = res.drop(index=3)
    assert (ok["status"] == "ok").all() and ok["certified"].all() and (ok["residual"] < 1e-9).all()
    expected = ["x", "y", "z", "M"] + [f"{q}_{i}" for i in (1, 2, 3) for q in ("L0", "Fx", "Fz")]
    assert list(res.columns[:13]) == expected
    for col in ("status", "message", "newton_calls", "iterations", "guess", "certified", "time_us"):
        assert col in res.columns


def test_solve_dk_from_ik_output(tmp_path):
    robot = load_robot("cdpr21")
    rng = np.random.default_rng(21)
    pose, M = random_poses(robot, 100, rng), random_masses(robot, 100, rng)
    pd.DataFrame({"x": pose[:, 0], "z": pose[:, 1], "M": M}).to_csv(tmp_path / "in.csv", index=False)
    cdpr("solve", "ik", "--robot", "cdpr21", "--in", str(tmp_path / "in.csv"), "--out", str(tmp_path / "ik.csv"))
    ik = pd.read_csv(tmp_path / "ik.csv")
    ik[["L0_1", "L0_2", "M"]].to_csv(tmp_path / "dk_in.csv", index=False)
    cdpr("solve", "dk", "--robot", "cdpr21", "--in", str(tmp_path / "dk_in.csv"), "--out", str(tmp_path / "dk.csv"),
         "--set", "newton.max_iter=40")
    dk = pd.read_csv(tmp_path / "dk.csv")
    assert (dk["status"] == "ok").all()
    np.testing.assert_allclose(dk[["x", "z"]].to_numpy(), pose, rtol=1e-8, atol=1e-8)


@pytest.mark.parametrize("case,setup,expect", [
    ("missing file", lambda p: None, "no such file"),
    ("malformed", lambda p: (p / "in.csv").write_bytes(b"\x00\x01\x02,,\n\"unterminated"), "cannot read"),
    ("missing column", lambda p: (p / "in.csv").write_text("x,y,M\n1,2,3\n"), "missing column"),
    ("unknown column", lambda p: (p / "in.csv").write_text("x,y,z,M,wat\n10,5,-3,1,0\n"), "unknown column"),
    ("non-numeric", lambda p: (p / "in.csv").write_text("x,y,z,M\n10,5,-3,heavy\n"), "non-numeric"),
])
def test_bad_files_give_one_line_errors(tmp_path, case, setup, expect):
    setup(tmp_path)
    proc = cdpr("solve", "ik", "--robot", "cdpr31", "--in", str(tmp_path / "in.csv"), "--out",
                str(tmp_path / "out.csv"), check=False)
    assert proc.returncode == 2, proc.stderr
    assert expect in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_wrong_robot_and_bad_set(tmp_path):
    (tmp_path / "in.csv").write_text("x,y,z,M\n10,5,-3,1\n")
    for extra, expect in ((["--robot", "cdpr99"], "unknown robot"),
                          (["--robot", "cdpr31", "--set", "newton.max_iterz=3"], "unknown key"),
                          (["--robot", "cdpr31", "--set", "newton.max_iter=0"], "invalid Newton options"),
                          (["--robot", "cdpr31", "--set", "newton.interior=1.5"], "must be in (0, 1)"),
                          (["--robot", "cdpr31", "--set", "newton.interior=wide"], "not a float")):
        proc = cdpr("solve", "ik", *extra, "--in", str(tmp_path / "in.csv"), "--out", str(tmp_path / "o.csv"),
                    check=False)
        assert proc.returncode == 2 and expect in proc.stderr and "Traceback" not in proc.stderr


def test_plain_newton_from_the_command_line(tmp_path):
    """``--set newton.interior=null`` runs the paper's plain Newton: from S_r alone it fails on
    more 3-1 DK rows than the default interior Newton, and both find the same roots."""
    robot = load_robot("cdpr31")
    rng = np.random.default_rng(23)
    pose, M = random_poses(robot, 300, rng), random_masses(robot, 300, rng)
    pd.DataFrame({"x": pose[:, 0], "y": pose[:, 1], "z": pose[:, 2], "M": M}).to_csv(tmp_path / "in.csv", index=False)
    cdpr("solve", "ik", "--robot", "cdpr31", "--in", str(tmp_path / "in.csv"), "--out", str(tmp_path / "ik.csv"))
    pd.read_csv(tmp_path / "ik.csv")[["L0_1", "L0_2", "L0_3", "M"]].to_csv(tmp_path / "dk_in.csv", index=False)
    out = {}
    for name, extra in (("interior", []), ("plain", ["--set", "newton.interior=null"])):
        cdpr("solve", "dk", "--robot", "cdpr31", "--in", str(tmp_path / "dk_in.csv"), "--out",
             str(tmp_path / f"{name}.csv"), "--fallback", "none", *extra)
        out[name] = pd.read_csv(tmp_path / f"{name}.csv")
    ok = {k: (v["status"] == "ok").to_numpy() for k, v in out.items()}
    assert ok["interior"].sum() > ok["plain"].sum() + 30
    both = ok["interior"] & ok["plain"]
    np.testing.assert_allclose(out["interior"].loc[both, ["x", "y", "z"]], pose[both], rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(out["plain"].loc[both, ["x", "y", "z"]], pose[both], rtol=1e-8, atol=1e-8)


def test_mass_limit_json():
    at_pose = json.loads(cdpr("mass-limit", "--d", "10", "--x", "0.5", "--z", "-3", "--json").stdout)
    assert at_pose["M"] == pytest.approx(7.23567797598778, rel=1e-9)  # shared/vectors/mass_limit21.csv
    assert at_pose["sagging_cable"] == 2
    limit = json.loads(cdpr("mass-limit", "--d", "10", "--xmin", "0.5", "--json").stdout)
    assert limit["M_l"] >= at_pose["M"] and set(limit) >= {"M_l", "x", "z"}


def test_sweep_shows_its_config():
    """``cdpr sweep --cfg job`` prints the composed config (Hydra's flags are not overrides);
    with ``-m`` it is refused in one line."""
    shown = cdpr("sweep", "experiment=paper_ik21_small", "--cfg", "job").stdout
    assert "name: paper_ik21_small" in shown and "interior: null" in shown
    proc = cdpr("sweep", "-m", "experiment=smoke", "--cfg", "job", check=False)
    assert proc.returncode == 2 and "drop -m" in proc.stderr and "Traceback" not in proc.stderr
