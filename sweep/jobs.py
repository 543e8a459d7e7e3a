"""Idempotent, resumable jobs with atomic files.

A job is identified by :func:`job_key` of its resolved config. :class:`JobStore` keeps one
directory per job::

    root/jobs/<key>/config.json    the config the key was computed from
                    ...            artifacts written by the job function
                    metrics.json   a dict, or a list of dicts (one row per model of a bundle)
                    done.json      completion marker, written last
                    error.json     the last failure (type, message, traceback)
                    claim          who is running it (host, pid, time)
    root/results.parquet           all done jobs' metrics, see :func:`consolidate`

Every file is written atomically (temporary name in the same directory, fsync, rename), so a
job killed at any point is simply not done, and a rerun starts it again.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import fcntl
import hashlib
import json
import math
import os
import socket
import tempfile
import time
import traceback
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any, Literal

import numpy as np
import pandas as pd

__all__ = [
    "AtomicFile",
    "JobResult",
    "JobStore",
    "KEY_COLUMN",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "consolidate",
    "job_key",
    "to_jsonable",
]

Metrics = Mapping[str, Any] | Sequence[Mapping[str, Any]]

#: Column of the results table that holds the job key of each row.
KEY_COLUMN = "job_key"
_HOST = socket.gethostname()


def _now_iso() -> str:
    return dt.datetime.now(dt.timezone.utc).isoformat()


def to_jsonable(value: Any) -> Any:
    """A JSON-native copy of ``value``.

    Numpy scalars and arrays become Python numbers and lists, tuples become lists,
    dataclasses become dicts, non-finite floats become ``None`` (strict JSON has no NaN).
    Mapping keys must be strings. Anything else raises ``TypeError``.
    """
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, (np.generic, np.ndarray)):
        return to_jsonable(value.tolist())
    if isinstance(value, Mapping):
        for key in value:
            if not isinstance(key, str):
                raise TypeError(f"JSON object keys must be strings, got {key!r}")
        return {key: to_jsonable(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(item) for item in value]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return to_jsonable(dataclasses.asdict(value))
    raise TypeError(f"cannot convert {type(value).__name__} to JSON: {value!r}")


def job_key(config: Mapping[str, Any]) -> str:
    """The identity of a job: 16 hex digits of the SHA-256 of its canonical JSON.

    The canonical JSON has sorted keys, no whitespace, floats in Python's shortest
    round-trip repr, tuples as lists and numpy values as Python values (see
    :func:`to_jsonable`). Key order therefore does not matter, any value change does;
    ``1`` and ``1.0`` are different values. Pass a fully resolved config (for OmegaConf:
    ``OmegaConf.to_container(cfg, resolve=True)``).
    """
    text = json.dumps(
        to_jsonable(config), sort_keys=True, separators=(",", ":"), ensure_ascii=False
    )
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class AtomicFile:
    """Write ``path`` under a temporary name in its directory; :meth:`commit` moves it in place.

    Used as a context manager it yields the open file, commits on normal exit and discards
    on an exception. A process killed before the commit leaves at most a hidden
    ``.<name>.*.tmp`` file, never a partial file under ``path``.
    """

    def __init__(self, path: str | os.PathLike[str], mode: Literal["wb", "w"] = "wb") -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(
            dir=self.path.parent, prefix=f".{self.path.name}.", suffix=".tmp"
        )
        self.tmp = Path(tmp)
        os.fchmod(fd, 0o644)
        self.file: IO[Any] = os.fdopen(fd, mode, **({} if "b" in mode else {"encoding": "utf-8"}))

    def commit(self) -> None:
        """Flush, fsync and rename onto the final path."""
        self.file.flush()
        os.fsync(self.file.fileno())
        self.file.close()
        os.replace(self.tmp, self.path)
        dir_fd = os.open(self.path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)

    def discard(self) -> None:
        """Close and delete the temporary file; the final path is left untouched."""
        self.file.close()
        self.tmp.unlink(missing_ok=True)

    def __enter__(self) -> IO[Any]:
        return self.file

    def __exit__(self, exc_type: type[BaseException] | None, *_: object) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with AtomicFile(path, "wb") as f:
        f.write(data)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with AtomicFile(path, "w") as f:
        f.write(text)


def atomic_write_json(path: str | os.PathLike[str], obj: Any) -> None:
    """Write ``obj`` as indented strict JSON (via :func:`to_jsonable`) atomically."""
    atomic_write_text(path, json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n")


def _read_json(path: Path) -> Any:
    return json.loads(path.read_text(encoding="utf-8"))


@contextmanager
def _flock(path: Path) -> Iterator[None]:
    """Hold an exclusive ``fcntl.flock`` on ``path`` (created if missing)."""
    with open(path, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _metric_rows(metrics: Any) -> list[dict[str, Any]]:
    """Validate a job function's return value and return it as JSON-native rows."""
    rows = [metrics] if isinstance(metrics, Mapping) else metrics
    if not isinstance(rows, Sequence) or isinstance(rows, str):
        raise TypeError(f"a job must return a dict or a list of dicts, got {type(metrics)}")
    rows = to_jsonable(list(rows))
    for row in rows:
        if not isinstance(row, dict):
            raise TypeError(f"a metrics row must be a dict, got {type(row).__name__}")
        if KEY_COLUMN in row:
            raise ValueError(f"{KEY_COLUMN!r} is reserved for the results table")
    return rows


@dataclasses.dataclass(frozen=True)
class JobResult:
    """What :meth:`JobStore.run` did.

    ``status`` is ``"ran"`` (the function ran and the job is now done), ``"cached"`` (it was
    already done; the function was not called), ``"failed"`` (the function raised; see
    ``error``) or ``"busy"`` (another live process holds the claim).
    """

    key: str
    status: Literal["ran", "cached", "failed", "busy"]
    metrics: Any = None
    error: dict[str, Any] | None = None

    @property
    def done(self) -> bool:
        """Whether the job is complete (its metrics are stored)."""
        return self.status in ("ran", "cached")


class JobStore:
    """Job directories under ``root/jobs`` (see the module docstring).

    Parameters
    ----------
    root
        Store directory (created on demand).
    stale_after_s
        A claim older than this is taken over even if its process may still be alive
        (e.g. on another host that died). ``None``: only claims of dead processes on this
        host are stale.
    """

    CONFIG = "config.json"
    METRICS = "metrics.json"
    DONE = "done.json"
    ERROR = "error.json"
    CLAIM = "claim"
    _CLAIM_LOCK = ".claim.lock"

    def __init__(self, root: str | os.PathLike[str], stale_after_s: float | None = 86400.0):
        self.root = Path(root)
        self.stale_after_s = stale_after_s

    def job_dir(self, key: str) -> Path:
        """Directory of job ``key`` (not created)."""
        if not key or key in (".", "..") or "/" in key or os.sep in key:
            raise ValueError(f"bad job key {key!r}")
        return self.root / "jobs" / key

    def is_done(self, key: str) -> bool:
        """Whether ``done.json`` exists."""
        return (self.job_dir(key) / self.DONE).exists()

    def metrics(self, key: str) -> Any:
        """The stored metrics of a job (``FileNotFoundError`` if there are none)."""
        return _read_json(self.job_dir(key) / self.METRICS)

    def _keys_with(self, name: str) -> list[str]:
        jobs = self.root / "jobs"
        if not jobs.is_dir():
            return []
        return sorted(d.name for d in jobs.iterdir() if (d / name).exists())

    def done_keys(self) -> list[str]:
        """Sorted keys of completed jobs."""
        return self._keys_with(self.DONE)

    def failed_keys(self) -> list[str]:
        """Sorted keys of jobs whose last attempt failed and that are not done."""
        return [k for k in self._keys_with(self.ERROR) if not self.is_done(k)]

    def _claim_is_stale(self, path: Path) -> bool:
        try:
            info = _read_json(path)
            host, pid, since = info["host"], int(info["pid"]), float(info["time"])
        except (ValueError, KeyError, TypeError):
            # Claims are written under the claim lock, so an unreadable one (read under
            # that lock) was left by a process that died while writing it.
            return True
        if self.stale_after_s is not None and time.time() - since > self.stale_after_s:
            return True
        return host == _HOST and not _pid_alive(pid)

    def claim(self, key: str) -> bool:
        """Claim job ``key`` for this process; ``False`` if another live claim holds it.

        The claim file is created with ``O_CREAT | O_EXCL``. A stale claim (dead process on
        this host, or older than ``stale_after_s``) is replaced; inspection and replacement
        happen under an exclusive lock, so two processes never both win.
        """
        job_dir = self.job_dir(key)
        job_dir.mkdir(parents=True, exist_ok=True)
        path = job_dir / self.CLAIM
        with _flock(job_dir / self._CLAIM_LOCK):
            if path.exists():
                if not self._claim_is_stale(path):
                    return False
                path.unlink()
            try:
                fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                return False
            info = {"host": _HOST, "pid": os.getpid(), "time": time.time(), "since": _now_iso()}
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                json.dump(info, f)
                f.flush()
                os.fsync(f.fileno())
            return True

    def release(self, key: str) -> None:
        """Remove this process's claim on ``key`` (a claim held by another is left alone)."""
        job_dir = self.job_dir(key)
        path = job_dir / self.CLAIM
        if not path.exists():
            return
        with _flock(job_dir / self._CLAIM_LOCK):
            try:
                info = _read_json(path)
            except (FileNotFoundError, ValueError):
                return
            if info.get("host") == _HOST and info.get("pid") == os.getpid():
                path.unlink()

    def run(
        self,
        key: str,
        config: Mapping[str, Any],
        fn: Callable[[Path], Metrics],
        *,
        raise_errors: bool = True,
    ) -> JobResult:
        """Run job ``key`` once: ``fn(job_dir)`` returns its metrics.

        A done job returns its stored metrics without calling ``fn``. Otherwise the job is
        claimed, ``config.json`` written, ``fn`` called, then ``metrics.json`` and finally
        ``done.json`` written and the claim released. If ``fn`` raises, ``error.json``
        records the failure, the job stays not done, and the exception is re-raised
        (``raise_errors=True``) or reported as ``status="failed"``.

        ``key`` is normally ``job_key(config)``; a key already holding a different config
        raises ``ValueError``.
        """
        job_dir = self.job_dir(key)
        config_path = job_dir / self.CONFIG
        if config_path.exists() and _read_json(config_path) != to_jsonable(config):
            raise ValueError(f"job {key} already holds a different config ({config_path})")
        if self.is_done(key):
            return JobResult(key, "cached", metrics=self.metrics(key))
        if not self.claim(key):
            return JobResult(key, "busy")
        try:
            if self.is_done(key):  # finished by another process since the first check
                return JobResult(key, "cached", metrics=self.metrics(key))
            atomic_write_json(config_path, config)
            started, t0 = _now_iso(), time.perf_counter()
            try:
                metrics = fn(job_dir)
                rows = _metric_rows(metrics)
            except Exception as exc:
                error = {
                    "type": f"{type(exc).__module__}.{type(exc).__qualname__}",
                    "message": str(exc),
                    "traceback": "".join(traceback.format_exception(exc)),
                    "host": _HOST,
                    "pid": os.getpid(),
                    "time": _now_iso(),
                }
                atomic_write_json(job_dir / self.ERROR, error)
                if raise_errors:
                    raise
                return JobResult(key, "failed", error=error)
            stored = rows[0] if isinstance(metrics, Mapping) else rows
            atomic_write_json(job_dir / self.METRICS, stored)
            (job_dir / self.ERROR).unlink(missing_ok=True)
            done = {
                "key": key,
                "host": _HOST,
                "pid": os.getpid(),
                "started": started,
                "finished": _now_iso(),
                "elapsed_s": time.perf_counter() - t0,
            }
            atomic_write_json(job_dir / self.DONE, done)
            return JobResult(key, "ran", metrics=stored)
        finally:
            self.release(key)


def consolidate(root: str | os.PathLike[str]) -> pd.DataFrame:
    """Bring ``root/results.parquet`` up to date with the done jobs and return it.

    One row per metrics row of every done job, with the job's key in :data:`KEY_COLUMN`;
    nested metric objects are flattened to dotted column names (``metrics.L0_1.mae``).
    Only jobs not yet in the table are read; the table is rewritten atomically. Concurrent
    calls (any process on a filesystem with working ``flock``) are serialised by a lock
    file, so each job appears exactly once. Rows are never removed.
    """
    store = JobStore(root)
    store.root.mkdir(parents=True, exist_ok=True)
    path = store.root / "results.parquet"
    with _flock(store.root / ".results.lock"):
        table = pd.read_parquet(path) if path.exists() else pd.DataFrame({KEY_COLUMN: []})
        known = set(table[KEY_COLUMN])
        keys, rows = [], []
        for key in store.done_keys():
            if key not in known:
                new = _metric_rows(store.metrics(key))
                keys += [key] * len(new)
                rows += new
        if not rows:
            return table
        new_table = pd.json_normalize(rows, sep=".")
        new_table.insert(0, KEY_COLUMN, keys)
        table = pd.concat([table, new_table], ignore_index=True) if len(table) else new_table
        with AtomicFile(path, "wb") as f:
            table.to_parquet(f, index=False)
        return table
