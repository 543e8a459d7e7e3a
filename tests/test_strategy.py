"""Strategies emitted from the smoke sweep: YAML round trip, `cdpr solve --strategy`, hashes, MCAP."""

import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import yaml

from solvers import load_robot
from solvers.strategy import Strategy
from sweep.mcaplog import read, summary
from sweep.results import load, load_curves

from helpers import random_masses, random_poses


@pytest.fixture(scope="module")
def synthesized(smoke_run):
    from sweep.synthesize import SynthOptions, synthesize

    root, _ = smoke_run
    run_dir = root / "smoke"
    res = synthesize(run_dir, SynthOptions(heldout_size=300, top_k=3), progress=False)
    return run_dir, res


def test_strategy_yaml_reloads_and_matches_the_in_process_run(synthesized, tmp_path):
    run_dir, res = synthesized
    loaded = Strategy.load(res.path)
    assert [g.name for g in loaded.order] == [g.name for g in res.strategy.order]
    assert "S_r" in [g.name for g in loaded.order]  # always tried, last when greedy did not pick it
    assert loaded.heldout["rows"] > 0 and "coverage" in loaded.heldout
    assert loaded.newton == res.strategy.newton  # interior fraction included
    robot = load_robot("cdpr31")
    rng = np.random.default_rng(30)
    pose, M = random_poses(robot, 300, rng), random_masses(robot, 300, rng)
    X = np.column_stack([pose, M])
    inproc = res.strategy.solve(X, fallback=False, certify=False)
    df = pd.DataFrame(X, columns=["x", "y", "z", "M"])
    df.to_csv(tmp_path / "in.csv", index=False)
    subprocess.run([sys.executable, "-m", "sweep.cli", "solve", "ik", "--robot", "cdpr31", "--strategy", str(res.path),
                    "--in", str(tmp_path / "in.csv"), "--out", str(tmp_path / "out.csv"), "--fallback", "none",
                    "--no-certify"], check=True, capture_output=True)
    out = pd.read_csv(tmp_path / "out.csv", keep_default_na=False)
    np.testing.assert_array_equal(out["status"], inproc.status)
    np.testing.assert_array_equal(out["guess"], inproc.guess)
    np.testing.assert_array_equal(out["newton_calls"], inproc.newton_calls)
    ok = inproc.status == "ok"
    cols = [f"{q}_{i}" for q in ("L0", "Fx", "Fz") for i in (1, 2, 3)]
    np.testing.assert_allclose(out.loc[ok, cols].to_numpy(dtype=float), inproc.to_frame().loc[ok, cols], rtol=1e-12)


def test_tampered_artifact_is_refused(synthesized, tmp_path):
    run_dir, res = synthesized
    data = yaml.safe_load(res.path.read_text())
    nn = {k: v for k, v in data["sources"].items() if v["kind"] == "nn"}
    if not nn:  # S_r alone solved the smoke synthesis set: make the strategy use a model
        table = load(run_dir)
        row = table[table["status"] == "ok"].iloc[0]
        data["sources"]["m"] = {"kind": "nn", "artifact": row["artifact"], "sha256": row["sha256"],
                                "formulation": row["formulation"]}
        data["order"].append("m")
        nn = {"m": data["sources"]["m"]}
    copy = tmp_path / "run"
    shutil.copytree(run_dir / "jobs", copy / "jobs")
    (copy / "strategy.yaml").write_text(yaml.safe_dump(data))
    Strategy.load(copy / "strategy.yaml")  # intact: loads
    name, spec = next(iter(nn.items()))
    art = copy / spec["artifact"]
    blob = bytearray(art.read_bytes())
    blob[-40] ^= 0xFF
    art.write_bytes(bytes(blob))
    with pytest.raises(ValueError, match="sha256"):
        Strategy.load(copy / "strategy.yaml")
    data["sources"][name]["sha256"] = "0" * 64
    (copy / "strategy.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(ValueError):
        Strategy.load(copy / "strategy.yaml")


def test_synthesis_log_reads_back(synthesized):
    run_dir, res = synthesized
    info = summary(run_dir / "synth.mcap")
    steps = [m for _, m, _ in read(run_dir / "synth.mcap", topics=["/synth/step"])]
    assert info["topics"]["/synth/step"]["messages"] == len(res.steps) == len(steps)
    final = [m for _, m, _ in read(run_dir / "synth.mcap", topics=["/synth/strategy"])]
    assert len(final) == 1 and final[0]["guesses"] == [g.name for g in res.strategy.order]
    assert final[0]["heldout"]["failures"] == res.heldout["failures"]
    assert steps[-1]["cumulative_failures"] == res.heldout["synthesis_failures"]


def test_training_curves_read_back_from_mcap(smoke_run):
    root, _ = smoke_run
    curves = load_curves(root / "smoke")
    assert curves["model_id"].nunique() == 12
    assert set(curves.groupby("model_id")["epoch"].count()) == {5}
    assert {"loss", "lr", "loss_L0_1"} <= set(curves.columns)
    table = load(root / "smoke").set_index("model_id")
    last = curves.sort_values("epoch").groupby("model_id")["loss"].last()
    np.testing.assert_allclose(last.sort_index(), table.loc[last.index, "final_loss"].sort_index(), rtol=1e-9)


def test_synthesis_refuses_a_sweep_folder_mixing_settings(smoke_run, tmp_path):
    """Jobs of one sweep name run under different Newton settings (e.g. before and after a
    change of default) cannot be mixed in one synthesis: a clear error, nothing written."""
    import json

    from sweep.synthesize import SynthOptions, synthesize

    root, _ = smoke_run
    copy = tmp_path / "run"
    shutil.copytree(root / "smoke" / "jobs", copy / "jobs")
    config_path = sorted((copy / "jobs").glob("*/config.json"))[-1]
    config = json.loads(config_path.read_text())
    config["newton"]["interior"] = None
    config_path.write_text(json.dumps(config))
    with pytest.raises(ValueError, match="differ in newton"):
        synthesize(copy, SynthOptions(heldout_size=50), progress=False)
    assert not (copy / "strategy.yaml").exists()
