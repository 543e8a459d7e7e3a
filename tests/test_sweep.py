"""The smoke sweep end to end: launchers, results, MCAP curves, kill -9 and resume."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sweep.jobs import JobStore
from sweep.mcaplog import read, summary

SMOKE_JOBS = 12
EPOCHS = 5


def sweep_cmd(root: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "sweep.cli", "sweep", "-m", "experiment=smoke", f"results_root={root}", *extra]


def run_sweep(root: Path, *extra: str, timeout: float = 300) -> subprocess.CompletedProcess:
    proc = subprocess.run(sweep_cmd(root, *extra), capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


def table(root: Path) -> pd.DataFrame:
    return pd.read_parquet(root / "smoke" / "results.parquet")


@pytest.fixture
def basic_run(smoke_run):
    return smoke_run


def test_smoke_sweep_results_and_curves(basic_run):
    root, proc = basic_run
    assert f"in {SMOKE_JOBS} jobs" in proc.stdout  # the count is printed before anything launches
    t = table(root)
    assert len(t) == SMOKE_JOBS and t["model_id"].is_unique
    for col in ("problem", "robot", "formulation", "layers", "activations", "width", "epochs", "batch_size",
                "lr", "seed", "train_s", "final_loss", "mae_L0_1", "max_L0_1", "mape_L0_1", "maxape_L0_1",
                "newton_success", "mean_iter", "max_iter", "predict_us", "job_key", "artifact", "sha256"):
        assert col in t.columns, col
    assert set(t["formulation"]) == {"Fx1_Fz1_Fz2", "Fx2_Fz1_Fz2"}
    assert t["newton_success"].between(0, 1).all()
    store = JobStore(root / "smoke")
    assert len(store.done_keys()) == SMOKE_JOBS
    for key in store.done_keys():
        mcap = store.job_dir(key) / "train.mcap"
        msgs = list(read(mcap, topics=["/train/epoch"]))
        assert len(msgs) == EPOCHS and [m["epoch"] for _, m, _ in msgs] == list(range(1, EPOCHS + 1)) or \
            [m["epoch"] for _, m, _ in msgs] == list(range(EPOCHS))
        assert summary(mcap)["topics"]["/score/model"]["messages"] == 1
        losses = [m["loss"] for _, m, _ in msgs]
        assert all(np.isfinite(losses))
        assert (root / "smoke" / t.loc[t["job_key"] == key, "artifact"].iloc[0]).is_file()


def test_relaunch_reuses_every_job(basic_run):
    root, _ = basic_run
    store = JobStore(root / "smoke")
    stamps = {k: (store.job_dir(k) / "done.json").stat().st_mtime_ns for k in store.done_keys()}
    proc = run_sweep(root)
    assert proc.stdout.count(": cached,") == SMOKE_JOBS
    assert {k: (store.job_dir(k) / "done.json").stat().st_mtime_ns for k in store.done_keys()} == stamps
    assert len(table(root)) == SMOKE_JOBS


def test_kill_and_resume_loses_and_duplicates_nothing(tmp_path):
    proc = subprocess.Popen(sweep_cmd(tmp_path), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            start_new_session=True, text=True)
    store = JobStore(tmp_path / "smoke")
    deadline = time.time() + 240
    while time.time() < deadline and len(store.done_keys()) < 3 and proc.poll() is None:
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)  # the launcher and everything it started
    proc.wait()
    done_before = {k: (store.job_dir(k) / "done.json").stat().st_mtime_ns for k in store.done_keys()}
    assert 3 <= len(done_before) < SMOKE_JOBS
    run_sweep(tmp_path)
    after = store.done_keys()
    assert len(after) == SMOKE_JOBS
    assert all((store.job_dir(k) / "done.json").stat().st_mtime_ns == t for k, t in done_before.items())
    t = table(tmp_path)
    assert len(t) == SMOKE_JOBS and t["model_id"].is_unique and t["job_key"].nunique() == SMOKE_JOBS


@pytest.mark.parametrize("launcher", [["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"],
                                      ["hydra/launcher=submitit_local", "hydra.launcher.timeout_min=10"]])
def test_other_launchers_give_the_same_table(tmp_path, basic_run, launcher):
    run_sweep(tmp_path, *launcher)
    a = table(basic_run[0]).set_index("model_id").sort_index()
    b = table(tmp_path).set_index("model_id").sort_index()
    assert list(a.index) == list(b.index)
    np.testing.assert_allclose(a["final_loss"], b["final_loss"], rtol=1e-4)
    np.testing.assert_allclose(a["newton_success"], b["newton_success"], atol=0.02)


def test_bad_config_value_fails_loudly(tmp_path):
    proc = subprocess.run(sweep_cmd(tmp_path, "model.widht=3"), capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    assert "widht" in proc.stderr + proc.stdout
