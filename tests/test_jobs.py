"""Job keys, atomic writes, idempotent and resumable jobs, consolidation."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sweep.jobs import (
    KEY_COLUMN,
    JobStore,
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
    consolidate,
    job_key,
)

ROOT = Path(__file__).resolve().parents[1]
CONFIG = {
    "robot": {"name": "cdpr21", "d": 10.0},
    "model": {"layers": (3, 2), "activations": ["relu", "celu"], "lr": 1e-3},
    "seed": 0,
}

# Child process: run job KEY whose fn appends to `calls`, touches `started`, sleeps SLEEP s.
RUN_JOB = """
import sys, time
from sweep.jobs import JobStore
root, key, sleep = sys.argv[1], sys.argv[2], float(sys.argv[3])
def fn(job_dir):
    with open(job_dir / "calls", "a") as f:
        f.write("x")
    (job_dir / "started").touch()
    time.sleep(sleep)
    return {"value": 1.0}
print(JobStore(root).run(key, {"key": key}, fn).status)
"""

# Child process: run N two-row jobs named PREFIX000.., consolidating after each.
RUN_AND_CONSOLIDATE = """
import sys
from sweep.jobs import JobStore, consolidate
root, n, prefix = sys.argv[1], int(sys.argv[2]), sys.argv[3]
for i in range(n):
    key, rows = f"{prefix}{i:03d}", [{"model": m, "i": i} for m in range(2)]
    JobStore(root).run(key, {"i": i, "prefix": prefix}, lambda d: rows)
    assert key in set(consolidate(root)["job_key"])
"""


def child(script: str, *args: object) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-c", script, *map(str, args)]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, text=True)


def test_job_key_stable_and_sensitive():
    key = job_key(CONFIG)
    assert len(key) == 16 and int(key, 16) >= 0
    model = dict(reversed(CONFIG["model"].items()))
    reordered = {"seed": 0, "model": model, "robot": CONFIG["robot"]}
    assert job_key(reordered) == key
    listed = {**CONFIG, "model": {**CONFIG["model"], "layers": [3, 2]}}
    assert job_key(listed) == key
    numpy = {**CONFIG, "seed": np.int64(0), "robot": {"name": "cdpr21", "d": np.float64(10.0)}}
    assert job_key(numpy) == key
    changes = [
        {**CONFIG, "seed": 1},
        {**CONFIG, "robot": {"name": "cdpr21", "d": 10.000000001}},
        {**CONFIG, "robot": {"name": "cdpr31", "d": 10.0}},
        {**CONFIG, "model": {**CONFIG["model"], "layers": (2, 3)}},
        {**CONFIG, "model": {**CONFIG["model"], "lr": 1e-4}},
        {**CONFIG, "extra": None},
        {**CONFIG, "seed": 0.0},
        {**CONFIG, "seed": False},
    ]
    keys = {job_key(c) for c in changes}
    assert len(keys) == len(changes) and key not in keys
    assert job_key({"a": 0.1 + 0.2}) == job_key({"a": 0.30000000000000004})
    with pytest.raises(TypeError, match="strings"):
        job_key({1: "a"})
    with pytest.raises(TypeError, match="cannot convert"):
        job_key({"a": object()})


def test_atomic_writes(tmp_path: Path):
    atomic_write_bytes(tmp_path / "a" / "b.bin", b"\x00\x01")
    atomic_write_text(tmp_path / "t.txt", "héllo")
    atomic_write_json(tmp_path / "j.json", {"x": np.arange(3), "y": (1.5, float("inf"))})
    assert (tmp_path / "a" / "b.bin").read_bytes() == b"\x00\x01"
    assert (tmp_path / "t.txt").read_text(encoding="utf-8") == "héllo"
    assert json.loads((tmp_path / "j.json").read_text()) == {"x": [0, 1, 2], "y": [1.5, None]}
    with pytest.raises(TypeError):
        atomic_write_json(tmp_path / "j.json", {"x": object()})
    assert json.loads((tmp_path / "j.json").read_text())["x"] == [0, 1, 2]  # old file intact
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "j.json", "t.txt"]


def test_run_twice_calls_fn_once(tmp_path: Path):
    store = JobStore(tmp_path)
    key = job_key(CONFIG)
    calls = []

    def fn(job_dir: Path) -> dict:
        calls.append(job_dir)
        (job_dir / "weights.bin").write_bytes(b"w")
        return {"loss": np.float32(0.5), "model": "m"}

    first = store.run(key, CONFIG, fn)
    second = store.run(key, CONFIG, fn)
    assert len(calls) == 1 and calls[0] == store.job_dir(key)
    assert first.status == "ran" and second.status == "cached" and second.done
    assert first.metrics == second.metrics == {"loss": 0.5, "model": "m"}
    job_dir = store.job_dir(key)
    assert json.loads((job_dir / "config.json").read_text())["model"]["layers"] == [3, 2]
    assert json.loads((job_dir / "done.json").read_text())["key"] == key
    assert not (job_dir / "claim").exists()
    assert store.is_done(key) and store.done_keys() == [key] and store.failed_keys() == []
    with pytest.raises(ValueError, match="different config"):
        JobStore(tmp_path).run(key, {**CONFIG, "seed": 1}, fn)


def test_failure_records_error_and_is_not_done(tmp_path: Path):
    store = JobStore(tmp_path)

    def boom(job_dir: Path) -> dict:
        raise RuntimeError("diverged")

    with pytest.raises(RuntimeError, match="diverged"):
        store.run("k1", {"a": 1}, boom)
    error = json.loads((store.job_dir("k1") / "error.json").read_text())
    assert error["type"] == "builtins.RuntimeError" and error["message"] == "diverged"
    assert "RuntimeError: diverged" in error["traceback"]
    assert not store.is_done("k1") and store.failed_keys() == ["k1"]
    assert not (store.job_dir("k1") / "claim").exists()

    result = store.run("k1", {"a": 1}, boom, raise_errors=False)
    assert result.status == "failed" and not result.done and result.error["message"] == "diverged"
    bad = store.run("k2", {"a": 2}, lambda d: 3.0, raise_errors=False)
    assert bad.status == "failed" and "dict" in bad.error["message"]
    reserved = store.run("k3", {"a": 3}, lambda d: {KEY_COLUMN: "x"}, raise_errors=False)
    assert reserved.status == "failed"

    assert store.run("k1", {"a": 1}, lambda d: [{"x": 1}, {"x": 2}]).status == "ran"
    assert store.failed_keys() == ["k2", "k3"] and store.done_keys() == ["k1"]
    assert not (store.job_dir("k1") / "error.json").exists()


def test_claims(tmp_path: Path):
    store = JobStore(tmp_path)
    assert store.claim("k") and not store.claim("k")
    assert store.run("k", {}, lambda d: {}).status == "busy"
    store.release("k")
    assert store.claim("k")
    claim = store.job_dir("k") / "claim"
    # a live claim of another host is respected until it is older than stale_after_s
    info = {"host": "elsewhere", "pid": 1, "time": time.time() - 100}
    claim.write_text(json.dumps(info))
    assert not JobStore(tmp_path, stale_after_s=None).claim("k")
    assert not JobStore(tmp_path, stale_after_s=1000).claim("k")
    store.release("k")  # not ours: left alone
    assert claim.exists()
    assert JobStore(tmp_path, stale_after_s=10).claim("k")
    assert json.loads(claim.read_text())["pid"] == os.getpid()
    claim.write_text("")  # torn claim of a process that died while writing it
    assert store.claim("k")
    with pytest.raises(ValueError, match="bad job key"):
        store.claim("../k")


def test_sigkill_mid_job_then_rerun_completes_once(tmp_path: Path):
    key = "killed"
    store = JobStore(tmp_path)
    job_dir = store.job_dir(key)
    proc = child(RUN_JOB, tmp_path, key, 60)
    try:
        deadline = time.monotonic() + 20
        while not (job_dir / "started").exists():
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.02)
        assert store.run(key, {"key": key}, lambda d: {}).status == "busy"  # live claim
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()  # reaped: its pid is no longer alive
    assert not store.is_done(key) and (job_dir / "claim").exists()
    assert not (job_dir / "metrics.json").exists()

    rerun = child(RUN_JOB, tmp_path, key, 0)
    assert rerun.communicate(timeout=20)[0].strip() == "ran"
    again = child(RUN_JOB, tmp_path, key, 0)
    assert again.communicate(timeout=20)[0].strip() == "cached"
    assert (job_dir / "calls").read_text() == "xx"  # killed attempt + the one completion
    assert store.is_done(key) and store.metrics(key) == {"value": 1.0}


def test_concurrent_consolidate(tmp_path: Path):
    procs = [child(RUN_AND_CONSOLIDATE, tmp_path, 15, who) for who in ("a", "b")]
    for proc in procs:
        proc.communicate(timeout=30)
        assert proc.returncode == 0
    # the last update saw every job (no lost update), before any further call
    on_disk = pd.read_parquet(tmp_path / "results.parquet")
    table = consolidate(tmp_path)
    pd.testing.assert_frame_equal(on_disk, table)
    keys = [f"{who}{i:03d}" for who in "ab" for i in range(15)]
    assert sorted(table[KEY_COLUMN].unique()) == keys
    assert len(table) == 2 * len(keys)
    assert table.groupby(KEY_COLUMN)["model"].apply(sorted).tolist() == [[0, 1]] * len(keys)
    assert not [p for p in tmp_path.iterdir() if p.suffix == ".tmp"]


def test_consolidate_is_incremental_and_flattens(tmp_path: Path):
    store = JobStore(tmp_path)
    assert consolidate(tmp_path).empty
    store.run("a", {"a": 1}, lambda d: {"score": {"L0_1": {"mae": 0.1}}, "n": 1})
    first = consolidate(tmp_path)
    assert first.columns[0] == KEY_COLUMN
    assert set(first.columns) == {KEY_COLUMN, "score.L0_1.mae", "n"}
    # metrics of jobs already in the table are not read again
    (store.job_dir("a") / "metrics.json").write_text("corrupt")
    store.run("b", {"b": 1}, lambda d: [{"n": 2}, {"n": 3}])
    table = consolidate(tmp_path)
    assert table[KEY_COLUMN].tolist() == ["a", "b", "b"]
    assert table["n"].tolist() == [1, 2, 3]
    assert consolidate(tmp_path).equals(table)
