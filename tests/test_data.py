"""Dataset generation (sweep.data) on tiny scaled-down versions of the named specs."""

from __future__ import annotations

import dataclasses
import json
import logging
import time

import numpy as np
import pandas as pd
import pytest

from solvers.mass_limit import mass_at_pose
from solvers.problem import make_system, unknown_names
from sweep.data import Dataset, DatasetSpec, available_specs, generate, load_spec
from sweep.jobs import job_key

#: tiny versions of the named specs (field overrides)
TINY = {
    "ik31_grid": dict(xy_divisions=3, z_range=(-10.0, -6.0, 2.0), M_range=(1.0, 21.0, 10.0)),
    "ik31_grid_lowfilter": dict(xy_divisions=3, z_range=(-10.0, -6.0, 2.0), M_range=(1.0, 21.0, 10.0)),
    "dk31_grid": dict(L0_range=(11.0, 31.0, 10.0), M_range=(1.0, 101.0, 100.0)),
    "ik21": dict(n_x=5, n_z=3, n_masses=3),
    "dk21": dict(subsample=37),
    "mass_limit21": dict(n_d=2, n_ratio=2),
    "verify_ik31": dict(size=40),
    "verify_dk31": dict(size=20),
    "verify_ik21": dict(size=20),
    "verify_dk21": dict(size=20),
}
PAPER_SETS = ["ik31_grid", "ik31_grid_lowfilter", "dk31_grid", "ik21", "dk21", "mass_limit21",
              "verify_ik31", "verify_dk31", "verify_ik21", "verify_dk21"]


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return tmp_path_factory.mktemp("datasets")


@pytest.fixture(scope="module")
def tiny(root):
    """Every tiny set, generated once."""
    return {name: generate(load_spec(name, **over), root=root, progress=False) for name, over in TINY.items()}


def test_named_specs_load_and_resolve():
    assert set(PAPER_SETS) <= set(available_specs())
    for name in available_specs():
        spec = load_spec(name)
        assert spec.name == name
        resolved = spec.resolved()
        assert resolved.resolved() == resolved
        assert spec.key() == job_key(resolved.to_dict())[:12]
    assert load_spec("dk31_grid").resolved().max_tension == 12000.0  # conf/cable/dyneema4.yaml
    assert load_spec("dk21").resolved().max_tension == 2000.0  # nylon5
    assert load_spec("ik21").resolved().d == 10.0
    assert load_spec("ik31_grid").resolved().max_tension is None


def test_paper_grid_sizes():
    """Candidate counts of the full grids, without solving."""
    from sweep.data import _grid

    sizes = {name: len(_grid(spec, spec.make_robot())[0])
             for name in ("ik31_grid", "dk31_grid", "dk21", "mass_limit21")
             for spec in [load_spec(name)]}
    assert sizes == {"ik31_grid": 210 * 8 * 11, "dk31_grid": 16 ** 3 * 11, "dk21": 32 ** 2 * 5, "mass_limit21": 865}


def test_spec_validation():
    with pytest.raises(ValueError, match="kind must be one of"):
        load_spec("ik31_grid", kind="nope")
    with pytest.raises(ValueError, match="first 5.0 must be <= last"):
        load_spec("ik31_grid", M_range=(5, 1, 1))
    with pytest.raises(ValueError, match="needs \\(first, last, step\\)"):
        load_spec("ik31_grid", M_range=(1, 5))
    with pytest.raises(ValueError, match="expected a finite int"):
        load_spec("verify_ik31", size=2.5)
    with pytest.raises(ValueError, match="unknown DatasetSpec field"):
        load_spec("ik31_grid", sizes=3)
    with pytest.raises(ValueError, match="kind 'ik21' is the ik of a planar robot"):
        load_spec("ik21", robot="cdpr31", d=None)
    with pytest.raises(ValueError, match="d_range: values must be > 2.0"):
        load_spec("mass_limit21", d_range=(1.0, 20.0))
    with pytest.raises(ValueError, match="invalid Newton options"):
        load_spec("ik31_grid", tol=-1.0)
    # lists (YAML, Hydra) and ints are normalised: the same spec, the same key
    a = load_spec("ik31_grid", M_range=[1, 101, 10])
    assert a == load_spec("ik31_grid") and a.key() == load_spec("ik31_grid").key()


def test_structured_config_round_trip():
    """The YAML files merge into the structured config DatasetSpec, as Hydra composes them."""
    from omegaconf import OmegaConf

    from sweep.data import DATASET_DIR

    for name in ("verify_ik31", "dk31_grid"):
        cfg = OmegaConf.merge(OmegaConf.structured(DatasetSpec), OmegaConf.load(DATASET_DIR / f"{name}.yaml"),
                              OmegaConf.from_dotlist(["seed=3"]))
        assert DatasetSpec(**OmegaConf.to_container(cfg)) == load_spec(name, seed=3)


def test_label_residuals(tiny):
    for name, ds in tiny.items():
        if ds.spec.problem == "mass_limit":
            continue
        robot, problem = ds.robot, ds.spec.problem
        X, _, _, _ = ds.arrays()
        u = ds.frame[unknown_names(robot, problem)].to_numpy()
        assert len(u) > 0, name
        assert np.all(make_system(robot, problem, X).scaled_residual(u) < 1e-9), name


def test_columns_and_derived_quantities(tiny):
    ds = tiny["ik31_grid"]
    f = ds.frame
    assert list(f.columns[:13]) == ["x", "y", "z", "M", "L0_1", "Fx_1", "Fz_1", "L0_2", "Fx_2", "Fz_2",
                                    "L0_3", "Fx_3", "Fz_3"]
    assert {f"{q}_{i}" for q in ("T_B", "T_A", "low") for i in (1, 2, 3)} <= set(f.columns)
    assert f["sr_converged"].dtype == bool and (f["sr_iterations"] >= 0).all()
    assert (f[["low_1", "low_2", "low_3"]] <= 0).all().all()
    assert np.allclose(f["T_B_1"], np.hypot(f["Fx_1"], f["Fz_1"]))
    assert len(ds) == 10 * 3 * 3 == ds.meta["rows"]  # (3+1)(3+2)/2 xy x 3 z x 3 M, nothing dropped
    assert ds.meta["columns"] == list(f.columns)


def test_lowest_point_filter(tiny):
    full, low = tiny["ik31_grid"], tiny["ik31_grid_lowfilter"]
    lows = low.frame[["low_1", "low_2", "low_3"]].to_numpy()
    assert np.all(lows >= -1.0)
    assert 0 < len(low) < len(full)
    dropped = low.meta["dropped"]["lowest cable point below z_B - lowest_point_margin"]
    assert len(low) + dropped == len(full)
    deep = full.frame[["low_1", "low_2", "low_3"]].min(axis=1) < -1.0
    assert int(deep.sum()) == dropped


def test_dk_drop_counts_add_up(tiny):
    for name in ("dk31_grid", "dk21", "verify_dk31", "verify_dk21"):
        ds = tiny[name]
        assert ds.meta["rows"] + sum(ds.meta["dropped"].values()) == ds.meta["candidates"], name
        f = ds.frame
        N = ds.robot.n_cables
        T = np.maximum(f[[f"T_B_{i + 1}" for i in range(N)]].to_numpy(), f[[f"T_A_{i + 1}" for i in range(N)]].to_numpy())
        assert np.all(T <= ds.spec.max_tension), name
        assert np.all(f[[f"Fx_{i + 1}" for i in range(N)]] > 0) and np.all(f["z"] < 0), name
    grid = tiny["dk31_grid"]
    assert grid.meta["candidates"] == 3 ** 3 * 2
    assert len(grid.meta["dropped"]) > 0
    assert len(tiny["verify_dk31"]) == 20


def test_too_short_prefilter_only_drops_rows_the_tension_filter_drops():
    """Rows dropped before solving (lengths too short) have no equilibrium below max_tension."""
    from solvers.cable import tensions
    from solvers.strategy import Strategy
    from sweep.data import _too_short

    spec = load_spec("dk31_grid").resolved()
    robot = spec.make_robot()
    # L0_1 + L0_2 just below |A1 A2| = 20 m: equilibria exist, with strains above the rated load's
    X = np.array([[a, a, c, m] for a in (9.8, 9.9) for c in (18.0, 22.0) for m in (1.0, 50.0)])
    assert np.all(_too_short(robot, X[:, :3], spec.max_tension))
    res = Strategy(problem="dk", robot=spec.robot, cable=spec.cable).solve(X, robot=robot, certify=False)
    ok = res.status == "ok"
    assert ok.sum() >= 4
    t_b, t_a = tensions(X[ok, :3], res.x[ok, 3:6], res.x[ok, 6:9], robot.cable.w)
    assert np.all(np.maximum(t_b, t_a).max(axis=1) > spec.max_tension)


def test_mass_limit_rows_match_mass_at_pose(tiny):
    ds = tiny["mass_limit21"]
    f = ds.frame
    assert list(f.columns) == ["d", "x_min", "M_l", "x", "z"] and len(f) == 4
    base = ds.robot
    for row in f.itertuples():
        assert row.x_min <= row.x <= row.d - row.x_min and -row.d / 2 <= row.z <= -1.0
        M = mass_at_pose(base.with_d(row.d), [[row.x, row.z]]).M[0]
        assert M == pytest.approx(row.M_l, rel=1e-9)
    X, Y, xn, yn = ds.arrays()
    assert X.shape == (4, 2) and Y.shape == (4, 1) and xn == ["d", "x_min"] and yn == ["M_l"]
    with pytest.raises(ValueError, match="only 'full'"):
        ds.arrays("Fx1_Fz1")


def test_ik21_masses_below_the_pose_limit(tiny):
    ds = tiny["ik21"]
    f = ds.frame
    limit = mass_at_pose(ds.robot, f[["x", "z"]].to_numpy()).M
    assert np.all((f["M"] >= ds.spec.mass_min) & (f["M"] < limit))
    assert ds.meta["rows"] + sum(ds.meta["dropped"].values()) == 5 * 3 * 3


def test_arrays_formulations(tiny):
    ds = tiny["ik31_grid"]
    for form, kept in (("Fx1_Fz1_Fz2", ["Fx_1"]), ("Fx2_Fz1_Fz2", ["Fx_2"])):
        X, Y, xn, yn = ds.arrays(form)
        assert xn == ["x", "y", "z", "M"]
        assert yn == ["L0_1", "L0_2", "L0_3", *kept, "Fz_1", "Fz_2"]
        assert X.shape == (len(ds), 4) and Y.shape == (len(ds), 6) and X.dtype == Y.dtype == np.float64
        assert np.array_equal(Y, ds.frame[yn].to_numpy())
    X, Y, xn, yn = tiny["verify_dk31"].arrays("Fx2_Fz1_Fz2")
    assert xn == ["L0_1", "L0_2", "L0_3", "M"] and yn == ["x", "y", "z", "Fx_2", "Fz_1", "Fz_2"]
    X, Y, _, yn = ds.arrays()
    assert Y.shape == (len(ds), 9) and yn == unknown_names(ds.robot, "ik")


def test_random_sets_deterministic(tmp_path):
    spec = load_spec("verify_ik31", size=40)
    a = generate(spec, root=tmp_path / "a", progress=False)
    b = generate(spec, root=tmp_path / "b", progress=False, batch_size=7)  # batching does not matter
    assert a.meta["sha256"] == b.meta["sha256"]
    assert (a.path / "data.parquet").read_bytes() == (b.path / "data.parquet").read_bytes()
    pd.testing.assert_frame_equal(a.frame, b.frame)
    c = generate(dataclasses.replace(spec, seed=1), root=tmp_path / "a", progress=False)
    assert c.path != a.path and c.meta["sha256"] != a.meta["sha256"]
    assert not np.allclose(a.frame[["x", "y"]].to_numpy(), c.frame[["x", "y"]].to_numpy())


def test_random_ik31_covers_hard_regions(tiny):
    from solvers.validate import barycentric

    ds = tiny["verify_ik31"]
    f = ds.frame
    robot = ds.robot
    A = robot.horizontal_anchors
    heights = 2 * 200.0 / np.linalg.norm(A[[1, 2, 0]] - A[[2, 0, 1]], axis=1)  # triangle altitudes
    dist = (barycentric(robot, f[["x", "y"]].to_numpy()) * heights).min(axis=1)
    assert dist.min() >= 0.05 - 1e-9 and (dist < 0.5).any()
    assert f["M"].min() >= 0.01 and f["M"].max() <= 500.0 and f["M"].min() < 1.0


def test_cache_hit_and_partial_folder(tmp_path, caplog):
    spec = load_spec("ik31_grid", **TINY["ik31_grid"])
    first = generate(spec, root=tmp_path, progress=False)
    parquet = first.path / "data.parquet"
    mtime = parquet.stat().st_mtime_ns
    assert DatasetSpec(**json.loads((first.path / "spec.json").read_text())) == spec.resolved()
    assert first.id == first.path.name == f"ik31_grid-{job_key(spec.resolved().to_dict())[:12]}"
    with caplog.at_level(logging.INFO, logger="sweep.data"):
        t0 = time.perf_counter()
        again = generate(spec, root=tmp_path, progress=False)
        assert time.perf_counter() - t0 < 1.0
    assert "cache hit" in caplog.text
    assert parquet.stat().st_mtime_ns == mtime and again.meta == first.meta
    pd.testing.assert_frame_equal(again.frame, first.frame)
    assert Dataset.open(first.path).spec == spec.resolved()
    (first.path / "meta.json").unlink()  # a partially written folder is regenerated
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="sweep.data"):
        redone = generate(spec, root=tmp_path, progress=False)
    assert "cache hit" not in caplog.text and (first.path / "meta.json").exists()
    assert redone.meta["sha256"] == first.meta["sha256"]
