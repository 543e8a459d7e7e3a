"""The worker threads shared by the batched solvers (numpy releases the GIL in its loops)."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from functools import cache

__all__ = ["WORKERS", "pool"]

#: threads of the pool: one per CPU, at most 4
WORKERS = min(4, os.cpu_count() or 1)


@cache
def pool() -> ThreadPoolExecutor:
    """The process-wide pool of ``WORKERS`` threads, created on first use."""
    return ThreadPoolExecutor(max_workers=WORKERS)
