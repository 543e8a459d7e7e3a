"""Shared pytest configuration.

Service markers (registered in pyproject.toml):

* ``@pytest.mark.slurm``    needs the local SLURM cluster (``scripts/slurm-local up``):
  ``sinfo`` answers and at least one node is usable (idle, mixed, allocated or completing).
* ``@pytest.mark.postgres`` needs the PostgreSQL server whose SQLAlchemy URL is
  ``$CDPR_PG_URL`` (default below; ``scripts/postgres-local up``) to accept a connection.

When a service is unavailable its tests are *skipped* with the reason, except when
``CDPR_REQUIRE_SERVICES=1`` (CI sets it): then they *fail* with the same reason, so a
broken service can never turn into silently skipped tests.
"""

from __future__ import annotations

import functools
import os
import shutil
import subprocess

import pytest

DEFAULT_PG_URL = "postgresql+psycopg2://cdpr:cdpr@127.0.0.1:5432/cdpr"

# sinfo %T states of a node that is up and accepts jobs. A trailing '*' (not
# responding), '~' (powered off), '#'/'%' (powering up/down), '!' or '$' is not usable.
_USABLE_NODE_STATES = {"idle", "mixed", "allocated", "completing"}


def pg_url() -> str:
    """The PostgreSQL SQLAlchemy URL the tests use."""
    return os.environ.get("CDPR_PG_URL") or DEFAULT_PG_URL


def services_required() -> bool:
    return os.environ.get("CDPR_REQUIRE_SERVICES", "").strip() == "1"


@functools.lru_cache(maxsize=None)
def slurm_unavailable_reason() -> str | None:
    """None when the local SLURM cluster can run jobs, else why not."""
    for tool in ("sinfo", "sbatch", "squeue", "scontrol"):
        if shutil.which(tool) is None:
            return f"SLURM unavailable: '{tool}' not found on PATH (run scripts/slurm-local up)"
    try:
        proc = subprocess.run(
            ["sinfo", "-h", "-N", "-o", "%N %T"],
            capture_output=True,
            text=True,
            timeout=15,
        )
    except subprocess.TimeoutExpired:
        return "SLURM unavailable: 'sinfo' did not answer within 15 s (is slurmctld running? scripts/slurm-local up)"
    if proc.returncode != 0:
        err = (proc.stderr or proc.stdout).strip().splitlines()
        return f"SLURM unavailable: 'sinfo' failed ({err[-1] if err else f'exit {proc.returncode}'}); run scripts/slurm-local up"
    nodes = [line.split() for line in proc.stdout.splitlines() if line.strip()]
    if not nodes:
        return "SLURM unavailable: sinfo lists no nodes"
    if not any(len(n) == 2 and n[1] in _USABLE_NODE_STATES for n in nodes):
        states = ", ".join(" ".join(n) for n in nodes)
        return f"SLURM unavailable: no node is idle/mixed/allocated (nodes: {states}); scripts/slurm-local up resumes them"
    return None


@functools.lru_cache(maxsize=None)
def postgres_unavailable_reason() -> str | None:
    """None when CDPR_PG_URL accepts a connection, else why not."""
    url = pg_url()
    try:
        import sqlalchemy
    except ImportError as exc:  # pragma: no cover - optuna depends on sqlalchemy
        return f"PostgreSQL unavailable: cannot import sqlalchemy ({exc})"
    try:
        safe_url = sqlalchemy.engine.make_url(url).render_as_string(hide_password=True)
    except Exception as exc:
        return f"PostgreSQL unavailable: CDPR_PG_URL is not a valid SQLAlchemy URL ({exc})"
    try:
        engine = sqlalchemy.create_engine(
            url, connect_args={"connect_timeout": 5}, poolclass=sqlalchemy.pool.NullPool
        )
    except Exception as exc:  # e.g. psycopg2 missing
        return f"PostgreSQL unavailable: cannot create an engine for {safe_url} ({type(exc).__name__}: {exc})"
    try:
        with engine.connect() as conn:
            conn.execute(sqlalchemy.text("SELECT 1"))
    except Exception as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        return f"PostgreSQL unavailable: cannot connect to {safe_url} ({msg}); run scripts/postgres-local up"
    finally:
        engine.dispose()
    return None


_SERVICE_CHECKS = {
    "slurm": slurm_unavailable_reason,
    "postgres": postgres_unavailable_reason,
}


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item: pytest.Item) -> None:
    for marker, check in _SERVICE_CHECKS.items():
        if item.get_closest_marker(marker) is None:
            continue
        reason = check()
        if reason is None:
            continue
        if services_required():
            pytest.fail(f"{reason} [CDPR_REQUIRE_SERVICES=1: service tests must not be skipped]", pytrace=False)
        pytest.skip(reason)


def pytest_report_header(config: pytest.Config) -> list[str]:
    return [f"service tests: CDPR_REQUIRE_SERVICES={'1 (fail if missing)' if services_required() else '0 (skip if missing)'}"]


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory):
    """The smoke sweep (12 jobs), run once per session with the basic launcher:
    ``(results_root, completed_process)``."""
    import sys

    root = tmp_path_factory.mktemp("smoke")
    proc = subprocess.run([sys.executable, "-m", "sweep.cli", "sweep", "-m", "experiment=smoke",
                           f"results_root={root}"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return root, proc
