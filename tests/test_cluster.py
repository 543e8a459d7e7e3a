"""Sweeps on a real scheduler: the local SLURM cluster (and PostgreSQL for Optuna).

Start the services first (``scripts/slurm-local up``, ``scripts/postgres-local up``, export
``CDPR_PG_URL``); without them these tests skip (or fail with CDPR_REQUIRE_SERVICES=1).

* the smoke sweep through ``hydra/launcher=local_slurm``: one job array with a parallelism
  cap that is respected, and the same results as the basic launcher;
* Optuna (``experiment=smoke_optuna``) with trials in concurrent SLURM jobs, on one
  PostgreSQL study and on the default journal file: no trial lost or duplicated, the study's
  best value is the best newton_success of the results table;
* failure injection (scancel part of the array, kill -9 of a worker, slurmd restart), each
  followed by a relaunch of the same command: 12 done jobs, 12 unique rows, done jobs never rerun;
* failing jobs (bad lr, missing bundle) are reported by ``sweep.results.load`` and do not
  stop the others;
* the documented cluster example config renders to an sbatch script that sbatch accepts.

Every sweep runs as a subprocess in its own process group (submitit waits forever for the
result of a task SLURM killed, so a stuck launcher is killed, never waited on), with a unique
SLURM job name that teardown cancels. About 6 minutes on 2 cores.
"""

from __future__ import annotations

import datetime as dt
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from omegaconf import OmegaConf

from sweep.jobs import JobStore
from sweep.results import load, load_optuna

REPO = Path(__file__).resolve().parents[1]
PG_URL = os.environ.get("CDPR_PG_URL") or "postgresql+psycopg2://cdpr:cdpr@127.0.0.1:5432/cdpr"
SMOKE_JOBS = 12
CAP = int(OmegaConf.load(REPO / "conf/hydra/launcher/local_slurm.yaml").array_parallelism)
_OPTUNA = OmegaConf.load(REPO / "conf/experiment/smoke_optuna.yaml").hydra.sweeper
OPTUNA_TRIALS, OPTUNA_BATCH = int(_OPTUNA.n_trials), int(_OPTUNA.n_jobs)
_TASK_DIR = re.compile(r"^(\d+)_(\d+)$")
_JOB_LINE = re.compile(r"^job ([0-9a-f]{16}): (ran|cached|failed)", re.M)
_LOG_TIME = re.compile(r"^submitit INFO \((\d{4}-\d\d-\d\d [\d:]{8},\d{3})\) - (Starting with|Exiting after)", re.M)


# --------------------------------------------------------------------------- helpers


def _run(cmd: list[str], timeout: float = 30, check: bool = True) -> str:
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    if check and proc.returncode != 0:
        raise AssertionError(f"{' '.join(map(str, cmd))} failed ({proc.returncode}): {proc.stderr or proc.stdout}")
    return proc.stdout


def _squeue(name: str, state: str | None = None) -> list[tuple[str, str]]:
    """``(job id as squeue prints it, state)`` of our jobs: ``58_3 RUNNING``, ``58_[4-11%2] PENDING``."""
    cmd = ["squeue", "-h", "-n", name, "-o", "%i %T"] + (["-t", state] if state else [])
    out = _run(cmd, timeout=15, check=False)
    return [tuple(line.split()[:2]) for line in out.splitlines() if line.strip()]


def _scontrol_job(job_id: str) -> list[dict[str, str]]:
    """One dict per array task from ``scontrol show job -o`` (no accounting database here)."""
    out = _run(["scontrol", "show", "job", "-o", job_id], timeout=15)
    return [dict(f.split("=", 1) for f in line.split() if "=" in f) for line in out.splitlines() if line.strip()]


_TERMINAL = {"COMPLETED", "FAILED", "CANCELLED", "TIMEOUT", "NODE_FAIL", "OUT_OF_MEMORY", "PREEMPTED"}


def _finished_tasks(array_id: str, n_tasks: int, timeout: float = 60) -> list[dict[str, str]]:
    """The array's task records once all n_tasks reached a terminal state (a task that wrote
    its result may still be exiting when the sweeping process returns)."""
    def done():
        recs = _scontrol_job(array_id)
        ok = len(recs) == n_tasks and all(r.get("JobState") in _TERMINAL for r in recs)
        return recs if ok else None
    return _wait_for(done, timeout, f"the {n_tasks} tasks of array {array_id} to end")


def _task_states(array_id: str) -> dict[int, str]:
    """Array task id -> state; the tasks of a pending range such as ``6-11%2`` are PENDING."""
    states: dict[int, str] = {}
    for rec in _scontrol_job(array_id):
        ids = rec.get("ArrayTaskId", "").split("%")[0]
        for part in filter(None, ids.split(",")):
            lo, _, hi = part.partition("-")
            for t in range(int(lo), int(hi or lo) + 1):
                states[t] = rec.get("JobState", "?")
    return states


def _wait_for(cond, timeout: float, what: str, proc: subprocess.Popen | None = None, poll: float = 0.25):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = cond()
        if value:
            return value
        if proc is not None and proc.poll() is not None:
            pytest.fail(f"the sweep exited ({proc.returncode}) while waiting for {what}")
        time.sleep(poll)
    pytest.fail(f"timed out after {timeout:.0f} s waiting for {what}")


class Cluster:
    """Sweeps of one test: unique SLURM job name, launcher process groups, teardown."""

    def __init__(self, tmp_path: Path) -> None:
        self.tmp = tmp_path
        self.name = f"cdpr-t-{uuid.uuid4().hex[:8]}"
        self.procs: list[subprocess.Popen] = []

    def cmd(self, root: Path, *extra: str, experiment: str = "smoke", slurm: bool = True) -> list[str]:
        cmd = [sys.executable, "-m", "sweep.cli", "sweep", "-m", f"experiment={experiment}", f"results_root={root}"]
        if slurm:
            cmd += ["hydra/launcher=local_slurm", f"hydra.launcher.name={self.name}"]
        return cmd + list(extra)

    def start(self, cmd: list[str], log: Path) -> subprocess.Popen:
        """The sweeping process, in its own session (process group) so it can be killed whole."""
        with open(log, "ab") as out:
            proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, cwd=REPO, start_new_session=True,
                                    env={**os.environ, "PYTHONUNBUFFERED": "1"})
        proc.log = log  # type: ignore[attr-defined]
        self.procs.append(proc)
        return proc

    def wait(self, proc: subprocess.Popen, timeout: float) -> int:
        try:
            return proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill(proc)
            pytest.fail(f"sweep not finished after {timeout:.0f} s; log tail:\n{_tail(proc.log)}")

    def run(self, cmd: list[str], log: Path, timeout: float, ok: bool = True) -> int:
        rc = self.wait(self.start(cmd, log), timeout)
        if ok:
            assert rc == 0, f"sweep failed ({rc}):\n{_tail(log)}"
        return rc

    @staticmethod
    def kill(proc: subprocess.Popen) -> None:
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        proc.wait(timeout=30)

    def cancel_all(self, timeout: float = 45) -> None:
        subprocess.run(["scancel", "--name", self.name], capture_output=True, timeout=15)
        deadline = time.monotonic() + timeout
        while _squeue(self.name) and time.monotonic() < deadline:
            time.sleep(0.5)

    def close(self) -> None:
        for proc in self.procs:
            self.kill(proc)
        self.cancel_all()


@pytest.fixture
def cluster(tmp_path: Path):
    c = Cluster(tmp_path)
    try:
        yield c
    finally:
        c.close()


def _tail(path: Path, n: int = 4000) -> str:
    try:
        text = Path(path).read_text(errors="replace")
    except OSError:
        return "(no log)"
    lines = [line for line in text[-4 * n:].splitlines() if "sacct" not in line and "accounting" not in line]
    return "\n".join(lines)[-n:]


class RunningSampler:
    """Polls squeue for our RUNNING tasks while a sweep runs; keeps the largest count."""

    def __init__(self, name: str, interval: float = 0.3) -> None:
        self.name, self.interval, self.peak, self.samples = name, interval, 0, 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                self.peak = max(self.peak, len(_squeue(self.name, "RUNNING")))
                self.samples += 1
            except Exception:  # squeue hiccup (e.g. while slurmd restarts): try again
                pass
            self._stop.wait(self.interval)

    def __enter__(self) -> RunningSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=20)


def _submitit(sweep_root: Path) -> Path:
    return sweep_root / "hydra" / ".submitit"


def _arrays(sweep_root: Path) -> dict[str, set[int]]:
    """Array job id -> task ids, from the task folders submitit made (``<array>_<task>``)."""
    out: dict[str, set[int]] = defaultdict(set)
    folder = _submitit(sweep_root)
    for d in folder.iterdir() if folder.is_dir() else []:
        m = _TASK_DIR.match(d.name)
        if m and d.is_dir():
            out[m.group(1)].add(int(m.group(2)))
    return dict(out)


def _task_logs(sweep_root: Path) -> list[Path]:
    return sorted(_submitit(sweep_root).glob("*_*/*_log.out"))


def _job_lines(sweep_root: Path) -> Counter:
    """(job key, ran|cached) -> how many task logs printed it (``job KEY: ran, ...``)."""
    counts: Counter = Counter()
    for log in _task_logs(sweep_root):
        counts.update(_JOB_LINE.findall(log.read_text(errors="replace")))
    return counts


def _intervals(logs: list[Path]) -> list[tuple[float, float]]:
    """(start, end) of every task that ran to completion, from submitit's log lines (ms)."""
    out = []
    for log in logs:
        times = {}
        for stamp, what in _LOG_TIME.findall(log.read_text(errors="replace")):
            times.setdefault(what, dt.datetime.strptime(stamp, "%Y-%m-%d %H:%M:%S,%f").timestamp())
        if len(times) == 2:
            out.append((times["Starting with"], times["Exiting after"]))
    return out


def _peak(intervals: list[tuple[float, float]]) -> int:
    events = sorted([(s, 1) for s, _ in intervals] + [(e, -1) for _, e in intervals])
    running = peak = 0
    for _, delta in events:
        running += delta
        peak = max(peak, running)
    return peak


def _done_stamps(store: JobStore) -> dict[str, int]:
    return {k: (store.job_dir(k) / JobStore.DONE).stat().st_mtime_ns for k in store.done_keys()}


def _running_keys(store: JobStore) -> list[str]:
    """Jobs being trained right now: a claim and no done.json."""
    jobs = store.root / "jobs"
    if not jobs.is_dir():
        return []
    return sorted(d.name for d in jobs.iterdir() if (d / JobStore.CLAIM).exists() and not (d / JobStore.DONE).exists())


def _others_queued(name: str) -> bool:
    out = _run(["squeue", "-h", "-o", "%j"], timeout=15, check=False)
    return any(line.strip() and line.strip() != name for line in out.splitlines())


def _assert_complete_sweep(root: Path, logs_root: Path | None = None) -> pd.DataFrame:
    """12 done jobs, 12 unique rows, no failure left, and no job trained to completion twice."""
    store = JobStore(root)
    assert len(store.done_keys()) == SMOKE_JOBS, store.done_keys()
    assert store.failed_keys() == [] and not (root / "failed").exists()
    table = load(root)
    assert len(table) == SMOKE_JOBS, table[["model_id", "status"]]
    assert (table["status"] == "ok").all()
    assert table["model_id"].is_unique and table["job_key"].nunique() == SMOKE_JOBS
    assert set(table["job_key"]) == set(store.done_keys())
    ran = {key: n for (key, status), n in _job_lines(logs_root or root).items() if status == "ran"}
    assert all(n == 1 for n in ran.values()), f"jobs trained to completion more than once: {ran}"
    return table


# --------------------------------------------------------------------------- the smoke sweep on SLURM


@pytest.mark.slurm
@pytest.mark.timeout(300)
def test_smoke_sweep_on_slurm_matches_basic_launcher(cluster: Cluster, tmp_path: Path) -> None:
    basic, slurm = tmp_path / "basic", tmp_path / "slurm"
    cluster.run(cluster.cmd(basic, slurm=False), tmp_path / "basic.log", timeout=180)
    others = _others_queued(cluster.name)
    with RunningSampler(cluster.name) as sampler:
        t0 = time.monotonic()
        cluster.run(cluster.cmd(slurm), tmp_path / "slurm.log", timeout=200)
        elapsed = time.monotonic() - t0
    print(f"basic launcher vs local_slurm: slurm sweep took {elapsed:.0f} s")

    # One job array of 12 tasks, throttled to CAP, all completed.
    root = slurm / "smoke"
    arrays = _arrays(root)
    assert len(arrays) == 1 and list(arrays.values())[0] == set(range(SMOKE_JOBS)), arrays
    (array_id,) = arrays
    script = (_submitit(root) / array_id / f"{array_id}_submission.sh").read_text()
    assert f"#SBATCH --array=0-{SMOKE_JOBS - 1}%{CAP}" in script
    assert "#SBATCH --partition=debug" in script and "#SBATCH --cpus-per-task=1" in script
    assert "srun --unbuffered" in script and sys.executable in script  # python = the sweeping interpreter
    records = _finished_tasks(array_id, SMOKE_JOBS)
    assert len(records) == SMOKE_JOBS and {r["ArrayJobId"] for r in records} == {array_id}
    assert all(r["ArrayTaskThrottle"] == str(CAP) for r in records), records[0]
    assert all(r["JobState"] == "COMPLETED" and r["ExitCode"] == "0:0" for r in records)

    # Never more than CAP tasks at once (squeue samples and the tasks' own start/end times);
    # with the node to ourselves exactly CAP ran side by side.
    intervals = _intervals(_task_logs(root))
    assert len(intervals) == SMOKE_JOBS
    assert sampler.samples > 10 and sampler.peak <= CAP, (sampler.peak, sampler.samples)
    assert _peak(intervals) <= CAP, intervals
    if not others:
        assert _peak(intervals) == CAP and sampler.peak == CAP, (intervals, sampler.peak)

    # Results land in the sweep folder exactly as with the basic launcher.
    a_root = basic / "smoke"
    assert sorted(JobStore(a_root).done_keys()) == sorted(JobStore(root).done_keys())
    def files(r: Path, key: str) -> list[str]:
        return sorted(str(p.relative_to(r)) for p in (r / "jobs" / key).rglob("*") if not p.name.startswith("."))
    for key in JobStore(root).done_keys():
        assert files(root, key) == files(a_root, key), key
    def overrides(r: Path, num: int) -> list[str]:
        lines = (r / "hydra" / str(num) / ".hydra" / "overrides.yaml").read_text().splitlines()
        return [line for line in lines if "results_root=" not in line and "hydra.launcher" not in line]
    for num in range(SMOKE_JOBS):  # the same Hydra job folders with the same job overrides
        assert overrides(root, num) == overrides(a_root, num), num
    a = _assert_complete_sweep(a_root).set_index("model_id").sort_index()
    b = _assert_complete_sweep(root).set_index("model_id").sort_index()
    assert list(a.index) == list(b.index)
    np.testing.assert_allclose(b["final_loss"], a["final_loss"], rtol=1e-4)
    np.testing.assert_allclose(b["newton_success"], a["newton_success"], atol=0.02)
    assert (b["job_key"] == a["job_key"]).all()


# --------------------------------------------------------------------------- Optuna on SLURM


@pytest.mark.slurm
@pytest.mark.timeout(240)
@pytest.mark.parametrize("storage", [pytest.param("postgres", marks=pytest.mark.postgres), "journal"])
def test_optuna_trials_as_concurrent_slurm_jobs(cluster: Cluster, tmp_path: Path, storage: str) -> None:
    import optuna

    study_name = f"cdpr-test-{uuid.uuid4().hex[:12]}" if storage == "postgres" else None
    extra = [f"hydra.sweeper.study_name={study_name}", f"hydra.sweeper.storage='{PG_URL}'"] if study_name else []
    root = tmp_path / "smoke_optuna"
    try:
        cluster.run(cluster.cmd(tmp_path, *extra, experiment="smoke_optuna"), tmp_path / "optuna.log", timeout=200)

        if storage == "journal":  # the default: a journal file in the sweep folder, study named after the sweep
            assert (root / "optuna.journal").is_file()
            study = optuna.load_study(study_name="smoke_optuna", storage=optuna.storages.JournalStorage(
                optuna.storages.journal.JournalFileBackend(str(root / "optuna.journal"))))
            trials_table = load_optuna(root)
        else:
            assert not (root / "optuna.journal").exists()
            study = optuna.load_study(study_name=study_name, storage=PG_URL)
            trials_table = load_optuna(root, storage=PG_URL, study_name=study_name)

        # Exactly n_trials trials, none lost or duplicated, all complete.
        trials = study.get_trials(deepcopy=False)
        assert len(trials) == OPTUNA_TRIALS, [(t.number, t.state) for t in trials]
        assert sorted(t.number for t in trials) == list(range(OPTUNA_TRIALS))
        assert len({t._trial_id for t in trials}) == OPTUNA_TRIALS
        assert all(t.state == optuna.trial.TrialState.COMPLETE for t in trials), [t.state for t in trials]
        assert study.direction == optuna.study.StudyDirection.MAXIMIZE

        # Each trial's value is the newton_success of its architecture's row; the results table
        # holds exactly the trials' architectures (one job each, also when two trials drew the same).
        assert len(trials_table) == OPTUNA_TRIALS and trials_table["model_id"].notna().all()
        np.testing.assert_allclose(trials_table["value"], trials_table["newton_success"], rtol=0, atol=1e-12)
        results = load(root)
        assert (results["status"] == "ok").all() and results["model_id"].is_unique
        assert set(results["model_id"]) == set(trials_table["model_id"])
        ran = {key: n for (key, status), n in _job_lines(root).items() if status == "ran"}
        assert ran == {key: 1 for key in results["job_key"]}, "an architecture was trained twice"
        best = trials_table.loc[trials_table["number"] == study.best_trial.number].iloc[0]
        assert study.best_value == pytest.approx(best["newton_success"], abs=1e-12)
        assert study.best_value == pytest.approx(results["newton_success"].max(), abs=1e-12)

        # The trials ran as SLURM job arrays, one per batch of n_jobs, throttled, tasks side by side.
        arrays = _arrays(root)
        assert len(arrays) == OPTUNA_TRIALS // OPTUNA_BATCH, arrays
        assert all(tasks == set(range(OPTUNA_BATCH)) for tasks in arrays.values()), arrays
        for array_id in arrays:
            records = _finished_tasks(array_id, OPTUNA_BATCH)
            assert all(r["JobState"] == "COMPLETED" and r["ArrayTaskThrottle"] == str(CAP) for r in records)
        overlapping = [a for a in arrays if _peak(_intervals(sorted(_submitit(root).glob(f"{a}_*/*_log.out")))) == 2]
        assert overlapping, "no batch ran its trials concurrently"
    finally:
        if study_name:
            try:
                optuna.delete_study(study_name=study_name, storage=PG_URL)
            except KeyError:
                pass


# --------------------------------------------------------------------------- failure injection


def _slurmd_pidfile() -> Path:
    out = _run(["scontrol", "show", "config"], timeout=15)
    m = re.search(r"^SlurmdPidFile\s*=\s*(\S+)", out, re.M)
    return Path(m.group(1) if m else "/run/cdpr-slurm/slurmd.pid")


def _restart_slurmd() -> None:
    """Stop slurmd (SIGTERM, as scripts/slurm-local down does) and start it again with
    ``scripts/slurm-local up``, which starts only what is missing and waits for the node."""
    pidfile = _slurmd_pidfile()
    pid = int(pidfile.read_text().strip())
    os.kill(pid, signal.SIGTERM)
    _wait_for(lambda: not Path(f"/proc/{pid}").exists(), timeout=20, what="slurmd to stop")
    time.sleep(1.0)  # slurmd down for a moment while tasks run
    proc = subprocess.run([str(REPO / "scripts" / "slurm-local"), "up"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    new_pid = int(pidfile.read_text().strip())
    assert new_pid != pid


def _array_id(name: str, proc: subprocess.Popen) -> str:
    def find():
        ids = {job.split("_")[0] for job, _ in _squeue(name)}
        return ids.pop() if len(ids) == 1 else None
    return _wait_for(find, 60, "the job array in squeue", proc)


def _running_tasks(name: str) -> list[int]:
    return sorted(int(job.split("_")[1]) for job, _ in _squeue(name, "RUNNING") if re.fullmatch(r"\d+_\d+", job))


@pytest.mark.slurm
@pytest.mark.timeout(420)
@pytest.mark.parametrize("fault", ["scancel", "kill9", "restart_slurmd"])
def test_fault_then_relaunch_loses_and_duplicates_nothing(cluster: Cluster, tmp_path: Path, fault: str) -> None:
    root = tmp_path / "smoke"
    store = JobStore(root)
    cmd = cluster.cmd(tmp_path)
    first = cluster.start(cmd, tmp_path / "first.log")
    array_id = _array_id(cluster.name, first)
    # Mid-sweep: a few jobs done, tasks running and training (a claim without done.json).
    _wait_for(lambda: len(store.done_keys()) >= 2 and _running_keys(store) and _running_tasks(cluster.name),
              timeout=150, what="2 done jobs and a running one", proc=first)

    if fault == "scancel":
        # Cancel the running tasks and the next two pending ones: part of the array, not all.
        running = _wait_for(lambda: _running_tasks(cluster.name), 30, "a running task", first)
        victims = [t for t in sorted(set(running) | {max(running) + 1, max(running) + 2}) if t < SMOKE_JOBS]
        _run(["scancel", *[f"{array_id}_{t}" for t in victims]])
        # Running victims get SIGTERM (which submitit ignores) and SIGKILL KillWait (10 s) later;
        # pending ones just leave the array (no record of their own).
        def victim_states():
            states = _task_states(array_id)
            return states if all(states.get(t, "GONE") in _TERMINAL | {"GONE"} for t in victims) else None
        states = _wait_for(victim_states, 45, "the cancelled tasks to end")
        # (a victim that ended just before scancel reached it is COMPLETED)
        assert all(states.get(t, "GONE") in ("CANCELLED", "GONE", "COMPLETED") for t in victims), states
        assert any(states.get(t, "GONE") in ("CANCELLED", "GONE") for t in victims), states
        never_started = [t for t in victims if t not in states]  # cancelled while pending
        assert not any((_submitit(root) / f"{array_id}_{t}" / f"{array_id}_{t}_0_log.out").exists()
                       for t in never_started), "a task cancelled while pending has started"
    elif fault == "kill9":
        # kill -9 the Python worker of a running task (the pid in the job's claim).
        def youngest_claim():
            claims = []
            for key in _running_keys(store):
                try:
                    claims.append((json.loads((store.job_dir(key) / JobStore.CLAIM).read_text()), key))
                except (OSError, ValueError):  # the job just ended
                    pass
            claims = [(c["time"], c["pid"], k) for c, k in claims if Path(f"/proc/{c['pid']}").exists()]
            return max(claims) if claims else None
        _, pid, key = _wait_for(youngest_claim, 30, "a job in training", first)
        assert "submitit" in Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
        os.kill(pid, signal.SIGKILL)
        _wait_for(lambda: not Path(f"/proc/{pid}").exists(), 15, "the killed worker to disappear")
        time.sleep(1.0)
        assert not store.is_done(key)
    else:
        _restart_slurmd()

    finished_by_itself = False
    if fault == "restart_slurmd":
        # Running tasks survive a slurmd restart (slurmstepd keeps them), so the first launch
        # normally finishes by itself; if a task was lost anyway, kill it and relaunch.
        try:
            rc = first.wait(timeout=150)
            assert rc == 0, _tail(first.log)
            finished_by_itself = True
        except subprocess.TimeoutExpired:
            print("restart_slurmd: the first launch did not finish by itself; killing it")
            Cluster.kill(first)
    else:
        # submitit would wait forever for the results of the killed tasks: kill the sweeping
        # process (its whole process group) and relaunch.
        time.sleep(2.0)
        assert first.poll() is None, "the first launch should be stuck on the lost tasks"
        Cluster.kill(first)
        if fault == "kill9":
            # The clean way: also cancel what is left of the first array before relaunching.
            cluster.cancel_all()
            assert not _squeue(cluster.name)
        # After scancel the rest of the first array keeps running next to the relaunch: a task
        # of the relaunch that meets a job still being trained waits for it instead of redoing it.
    done_before = _done_stamps(store)
    assert 2 <= len(done_before) <= SMOKE_JOBS

    cluster.run(cmd, tmp_path / "relaunch.log", timeout=240)
    _assert_complete_sweep(root)
    after = _done_stamps(store)
    assert {k: after[k] for k in done_before} == done_before, "a done job was run again"
    if finished_by_itself:
        assert len(done_before) == SMOKE_JOBS
        lines = _job_lines(root)
        assert sum(n for (_, status), n in lines.items() if status == "cached") >= SMOKE_JOBS
    print(f"{fault}: {len(done_before)} jobs done before the relaunch, arrays {sorted(_arrays(root))}")


# --------------------------------------------------------------------------- failing jobs


@pytest.mark.slurm
@pytest.mark.timeout(180)
def test_failing_jobs_are_reported_and_do_not_stop_the_others(cluster: Cluster, tmp_path: Path) -> None:
    # lr=-1 fails inside the job (recorded in jobs/<key>/error.json); bundle 99 does not exist
    # and fails before the job has a key (recorded in failed/<hash>.json). Failing jobs first.
    log = tmp_path / "sweep.log"
    rc = cluster.run(cluster.cmd(tmp_path, "model.lr=-1,0.003", "bundle=99,0"), log, timeout=150, ok=False)
    assert rc != 0, "a sweep with failed jobs must exit with an error"
    root = tmp_path / "smoke"

    arrays = _arrays(root)
    assert len(arrays) == 1 and list(arrays.values())[0] == set(range(4)), arrays
    (array_id,) = arrays
    records = _finished_tasks(array_id, 4)  # every task ran to its end (the error is in its result)
    assert len(records) == 4 and all(r["JobState"] == "COMPLETED" for r in records), records
    assert len(list(_submitit(root).glob("*_*/*_result.pkl"))) == 4

    table = load(root)
    ok, failed = table[table["status"] == "ok"], table[table["status"] == "failed"]
    assert len(ok) == 1 and ok["lr"].iloc[0] == 0.003 and pd.notna(ok["model_id"].iloc[0])
    assert len(failed) == 3, table[["job_key", "status", "error"]]
    assert failed["error"].notna().all()
    lr_failures = failed[failed["error"].str.contains("lr must be > 0")]
    bundle_failures = failed[failed["error"].str.contains("bundle 99 does not exist")]
    assert len(lr_failures) == 1 and lr_failures["job_key"].notna().all()
    assert len(bundle_failures) == 2 and bundle_failures["overrides"].str.contains("bundle=99").all()
    store = JobStore(root)
    assert store.done_keys() == [ok["job_key"].iloc[0]] and len(store.failed_keys()) == 1

    out = _run([sys.executable, "-m", "sweep.cli", "results", str(root), "--cols", "model_id", "status", "error"],
               timeout=60)
    assert out.count("failed") == 3 and "lr must be > 0" in out and "bundle 99 does not exist" in out


# --------------------------------------------------------------------------- the cluster example config


@pytest.mark.slurm
@pytest.mark.timeout(60)
def test_cluster_example_config_gives_a_valid_sbatch_script(tmp_path: Path) -> None:
    from hydra import compose, initialize_config_dir
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf
    from submitit.slurm.slurm import _make_sbatch_string

    from solvers.robot import CONF_DIR
    from sweep import optuna_sweeper  # noqa: F401
    from sweep.config import register

    register()
    # The example as shipped, with what this one-node test cluster lacks (a gpu partition,
    # GPUs) swapped for what it has.
    with initialize_config_dir(config_dir=str(CONF_DIR)):
        cfg = compose("config", overrides=["experiment=smoke", "hydra/launcher=slurm_cluster",
                                           f"results_root={tmp_path}", "hydra.launcher.partition=debug",
                                           "hydra.launcher.gres=null", "hydra.launcher.mem_gb=1",
                                           "hydra.launcher.cpus_per_task=1"],
                      return_hydra_config=True)
    saved = HydraConfig.instance().cfg
    HydraConfig.instance().set_config(cfg)  # ${hydra.sweep.dir} etc. resolve against it
    try:
        launcher = OmegaConf.to_container(cfg.hydra.launcher, resolve=True)
    finally:
        HydraConfig.instance().cfg = saved
    assert launcher["_target_"].endswith("SlurmLauncher")
    assert launcher["submitit_folder"] == f"{tmp_path}/smoke/hydra/.submitit/%j"
    assert launcher["additional_parameters"]["account"] == "MYPROJECT"
    import submitit

    executor = submitit.AutoExecutor(folder=tmp_path / "submitit", cluster="slurm")
    base = {"timeout_min", "cpus_per_task", "gpus_per_node", "tasks_per_node", "mem_gb", "nodes", "name",
            "stderr_to_stdout"}
    executor.update_parameters(**{(k if k in base else f"slurm_{k}"): v for k, v in launcher.items()
                                  if k not in ("_target_", "submitit_folder", "max_num_timeout", "python")})
    script = _make_sbatch_string(command="true", folder=str(tmp_path / "submitit"), **executor._executor.parameters)
    for line in ("#SBATCH --account=MYPROJECT", "#SBATCH --time=240", "#SBATCH --partition=debug",
                 "#SBATCH --signal=USR2@120", "source /shared/project/cdpr/cdpr-sweep/.venv/bin/activate",
                 "export OMP_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}"):
        assert line in script, script
    path = tmp_path / "job.sh"
    path.write_text(script)
    out = subprocess.run(["sbatch", "--test-only", str(path)], capture_output=True, text=True, timeout=30)
    assert out.returncode == 0 and "to start at" in out.stderr, out.stderr
