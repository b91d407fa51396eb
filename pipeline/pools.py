"""Process pools whose workers start fresh instead of being forked from the caller.

A forked worker inherits every lock another thread of the parent held at that instant, and the
parent's MuJoCo GL and torch state: under pytest (threads from earlier tests, GL contexts, torch
loaded) a forked simulation worker was seen waiting on such a lock forever. Workers from the
`forkserver` start method come from a clean server process instead; they import what they run.
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor


def fresh_process_pool(max_workers: int, **kwargs) -> ProcessPoolExecutor:
    """A ProcessPoolExecutor of `max_workers` forkserver workers (`kwargs` as ProcessPoolExecutor's)."""
    return ProcessPoolExecutor(
        max_workers=max_workers, mp_context=multiprocessing.get_context("forkserver"), **kwargs
    )
