"""Checks on the real local services: SLURM (sbatch, job arrays, submitit) and
PostgreSQL (Optuna RDB storage under concurrent workers).

Start them with ``scripts/slurm-local up`` and ``scripts/postgres-local up``;
without them these tests are skipped (or fail when CDPR_REQUIRE_SERVICES=1,
see conftest.py). The whole file takes about 30 s on 2 cores.
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import textwrap
import time
import uuid
from pathlib import Path

import pytest

# Same default as tests/conftest.py (which decides skip/fail for the postgres marker).
PG_URL = os.environ.get("CDPR_PG_URL") or "postgresql+psycopg2://cdpr:cdpr@127.0.0.1:5432/cdpr"

TERMINAL_STATES = {
    "COMPLETED",
    "FAILED",
    "CANCELLED",
    "TIMEOUT",
    "NODE_FAIL",
    "OUT_OF_MEMORY",
    "BOOT_FAIL",
    "DEADLINE",
    "PREEMPTED",
}


# --------------------------------------------------------------------------- SLURM helpers


def _run(cmd: list[str], timeout: float = 30) -> str:
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        raise AssertionError(f"{shlex.join(cmd)} failed ({proc.returncode}): {proc.stderr.strip() or proc.stdout.strip()}")
    return proc.stdout


def _sbatch(*args: str) -> str:
    out = _run(["sbatch", "--parsable", *args]).strip()
    job_id = out.split(";")[0]
    assert job_id.isdigit(), f"unexpected sbatch output {out!r}"
    return job_id


def _job_records(job_id: str) -> list[dict[str, str]]:
    """One dict per job (per array task once split) from `scontrol show job -o`.

    scontrol, not sacct: the local cluster has no accounting database.
    Completed jobs stay visible for MinJobAge (300 s in scripts/slurm-local).
    """
    out = _run(["scontrol", "show", "job", "-o", job_id])
    records = []
    for line in out.splitlines():
        if not line.strip():
            continue
        rec = {}
        for field in line.split():
            key, sep, value = field.partition("=")
            if sep:
                rec[key] = value
        records.append(rec)
    return records


def _wait_job(job_id: str, n_tasks: int = 1, timeout: float = 60) -> list[dict[str, str]]:
    """Wait until the job (all n_tasks array tasks) reached a terminal state."""
    deadline = time.monotonic() + timeout
    records: list[dict[str, str]] = []
    while time.monotonic() < deadline:
        records = _job_records(job_id)
        done = [r for r in records if r.get("JobState") in TERMINAL_STATES]
        if len(done) == n_tasks and len(records) == n_tasks:
            return records
        time.sleep(0.5)
    subprocess.run(["scancel", job_id], capture_output=True)
    states = [(r.get("JobId"), r.get("ArrayTaskId"), r.get("JobState"), r.get("Reason")) for r in records]
    pytest.fail(f"SLURM job {job_id} not finished after {timeout:.0f}s: {states}")


def _node_cpus() -> int:
    out = _run(["sinfo", "-h", "-N", "-o", "%c"])
    return max(int(x) for x in out.split())


# --------------------------------------------------------------------------- SLURM tests


@pytest.mark.slurm
@pytest.mark.timeout(90)
def test_sbatch_wrap_runs_and_completes(tmp_path: Path) -> None:
    job_id = _sbatch(
        "--job-name=cdpr-wrap",
        f"--chdir={tmp_path}",
        f"--output={tmp_path}/wrap-%j.out",
        "--time=00:02:00",
        "--wrap",
        'echo "hello from $SLURM_JOB_ID on $SLURM_JOB_PARTITION"; echo cwd=$(pwd)',
    )
    (rec,) = _wait_job(job_id, timeout=60)
    assert rec["JobState"] == "COMPLETED", rec
    assert rec["ExitCode"] == "0:0", rec
    out = (tmp_path / f"wrap-{job_id}.out").read_text()
    assert f"hello from {job_id} on debug" in out
    assert f"cwd={tmp_path}" in out


@pytest.mark.slurm
@pytest.mark.timeout(90)
def test_sbatch_array_respects_parallelism_cap(tmp_path: Path) -> None:
    others_queued = bool(_run(["squeue", "-h", "-o", "%i"]).strip())
    job_id = _sbatch(
        "--job-name=cdpr-array",
        "--array=0-2%2",
        "--ntasks=1",
        "--cpus-per-task=1",
        f"--chdir={tmp_path}",
        f"--output={tmp_path}/arr-%A_%a.out",
        "--time=00:02:00",
        "--wrap",
        'echo "task=$SLURM_ARRAY_TASK_ID of $SLURM_ARRAY_JOB_ID"; echo "start=$(date +%s.%N)"; '
        'sleep 3; echo "end=$(date +%s.%N)"',
    )
    records = _job_records(job_id)
    assert any(r.get("ArrayTaskThrottle") == "2" for r in records), records
    records = _wait_job(job_id, n_tasks=3, timeout=75)
    assert sorted(r["ArrayTaskId"] for r in records) == ["0", "1", "2"]
    assert all(r["JobState"] == "COMPLETED" and r["ExitCode"] == "0:0" for r in records), records

    intervals = []
    for task in range(3):
        text = (tmp_path / f"arr-{job_id}_{task}.out").read_text()
        fields = dict(line.split("=", 1) for line in text.split() if "=" in line)
        assert fields["task"] == str(task), text
        intervals.append((float(fields["start"]), float(fields["end"])))
    # Largest number of tasks running at the same instant.
    events = sorted([(s, 1) for s, _ in intervals] + [(e, -1) for _, e in intervals], key=lambda ev: (ev[0], ev[1]))
    running = peak = 0
    for _, delta in events:
        running += delta
        peak = max(peak, running)
    assert peak <= 2, f"%2 cap violated: {intervals}"
    if not others_queued:  # with the node to itself, two tasks must have run side by side
        assert peak == min(2, _node_cpus()), f"expected tasks to run in parallel: {intervals}"


@pytest.mark.slurm
@pytest.mark.timeout(120)
def test_submitit_runs_function_on_slurm(tmp_path: Path) -> None:
    submitit = pytest.importorskip("submitit")

    executor = submitit.AutoExecutor(
        folder=tmp_path / "submitit",
        cluster="slurm",
        # submitit defaults to sys.executable; say it explicitly: the job must use the venv.
        slurm_python=shlex.quote(sys.executable),
    )
    executor.update_parameters(
        name="cdpr-submitit",
        timeout_min=3,
        slurm_partition="debug",
        cpus_per_task=1,
        mem_gb=1,
        slurm_array_parallelism=2,
    )

    # Local function: cloudpickle ships it by value, so the job needs no import of this test module.
    def probe(x: int) -> dict:
        import os
        import sys as _sys

        return {
            "value": x * x,
            "job_id": os.environ.get("SLURM_JOB_ID"),
            "array_task": os.environ.get("SLURM_ARRAY_TASK_ID"),
            "python": _sys.executable,
            "prefix": _sys.prefix,
        }

    job = executor.submit(probe, 7)
    jobs = executor.map_array(probe, [1, 2, 3])

    deadline = time.monotonic() + 90
    for j in [job, *jobs]:
        while not j.done():
            if time.monotonic() > deadline:
                for k in [job, *jobs]:
                    k.cancel(check=False)
                pytest.fail(f"submitit job {j.job_id} not done after 90 s (state {j.state}); see {j.paths.stdout}")
            time.sleep(0.5)

    result = job.result()
    assert result["value"] == 49
    assert result["job_id"] == str(job.job_id)
    assert result["python"] == sys.executable
    assert result["prefix"] == sys.prefix

    results = [j.result() for j in jobs]
    assert [r["value"] for r in results] == [1, 4, 9]
    assert sorted(r["array_task"] for r in results) == ["0", "1", "2"]
    assert all(r["python"] == sys.executable for r in results)


# --------------------------------------------------------------------------- PostgreSQL / Optuna

_WORKER = textwrap.dedent(
    """
    import json, os, sys, time
    import optuna

    url, study_name, n_trials, worker, ready, go = sys.argv[1:7]
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = optuna.storages.RDBStorage(
        url, engine_kwargs={"pool_pre_ping": True, "connect_args": {"connect_timeout": 10}}
    )
    study = optuna.load_study(study_name=study_name, storage=storage)
    open(ready, "w").close()
    deadline = time.time() + 60
    while not os.path.exists(go):
        if time.time() > deadline:
            sys.exit("no go signal")
        time.sleep(0.02)

    def objective(trial):
        x = trial.suggest_float("x", -10.0, 10.0)
        trial.set_user_attr("worker", worker)
        time.sleep(0.005)
        return (x - 2.0) ** 2

    done = []
    study.optimize(objective, n_trials=int(n_trials), callbacks=[lambda s, t: done.append(t.number)])
    print(json.dumps({"worker": worker, "numbers": done}))
    """
)


@pytest.mark.postgres
@pytest.mark.timeout(120)
def test_optuna_concurrent_workers_on_postgres(tmp_path: Path) -> None:
    optuna = pytest.importorskip("optuna")
    url = PG_URL
    n_trials, n_workers = 25, 2
    study_name = f"cdpr-test-{uuid.uuid4().hex[:12]}"
    storage = optuna.storages.RDBStorage(url, engine_kwargs={"connect_args": {"connect_timeout": 10}})
    # Create the study (and the schema) before any worker starts.
    optuna.create_study(study_name=study_name, storage=storage, direction="minimize")
    try:
        go = tmp_path / "go"
        procs = []
        for w in range(n_workers):
            ready = tmp_path / f"ready-{w}"
            cmd = [sys.executable, "-c", _WORKER, url, study_name, str(n_trials), str(w), str(ready), str(go)]
            procs.append(subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
        deadline = time.monotonic() + 60
        while not all((tmp_path / f"ready-{w}").exists() for w in range(n_workers)):
            if time.monotonic() > deadline or any(p.poll() not in (None, 0) for p in procs):
                for p in procs:
                    p.kill()
                errs = [p.communicate()[1][-2000:] for p in procs]
                pytest.fail(f"optuna workers did not get ready: {errs}")
            time.sleep(0.05)
        go.touch()  # both workers start optimizing at the same moment

        reports = []
        for p in procs:
            try:
                out, err = p.communicate(timeout=90)
            except subprocess.TimeoutExpired:
                for q in procs:
                    q.kill()
                pytest.fail("optuna worker did not finish in 90 s")
            assert p.returncode == 0, err[-3000:]
            reports.append(json.loads(out.strip().splitlines()[-1]))

        study = optuna.load_study(study_name=study_name, storage=storage)
        trials = study.get_trials(deepcopy=False)
        total = n_trials * n_workers
        assert len(trials) == total, f"{len(trials)} trials stored, expected {total}"
        assert all(t.state == optuna.trial.TrialState.COMPLETE for t in trials)
        numbers = sorted(t.number for t in trials)
        assert numbers == list(range(total)), f"lost or duplicated trial numbers: {numbers}"
        assert len({t._trial_id for t in trials}) == total
        reported = sorted(n for r in reports for n in r["numbers"])
        assert reported == numbers, "numbers seen by the workers differ from the stored ones"
        by_worker = {str(w): [t for t in trials if t.user_attrs.get("worker") == str(w)] for w in range(n_workers)}
        assert all(len(ts) == n_trials for ts in by_worker.values()), {k: len(v) for k, v in by_worker.items()}
        # The workers really overlapped in time (each started before the other finished).
        starts = [min(t.datetime_start for t in ts) for ts in by_worker.values()]
        ends = [max(t.datetime_complete for t in ts) for ts in by_worker.values()]
        assert max(starts) < min(ends), "workers did not run concurrently"
        assert study.best_value >= 0.0
    finally:
        optuna.delete_study(study_name=study_name, storage=storage)
