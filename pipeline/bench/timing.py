"""Timing helpers the benchmarks share: medians and rates taken in interleaved rounds (a load that
comes and goes on a shared machine weighs on a figure and its baseline alike), and the machine's
state (CPUs other processes keep busy, with a warning where torch's threads would stall)."""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path


def median_s(fn: Callable[[], object], repeats: int, sync: Callable[[], None] = lambda: None) -> float:
    """Median seconds of `fn()` over `repeats` calls after one warm-up call."""
    fn()
    sync()
    times = []
    for _ in range(max(1, repeats)):
        start = time.perf_counter()
        fn()
        sync()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def interleaved_medians(fns: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    """Median seconds of each of `fns` over `repeats` rounds, each round calling every one once (so
    a load that comes and goes on a shared machine weighs on all alike), after one warm-up call of
    the first (the others are its parts or variants)."""
    first = next(iter(fns.values()))
    first()
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(max(1, repeats)):
        for name, fn in fns.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return {name: statistics.median(values) for name, values in times.items()}


def usable_cpus() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def busy_cpus(seconds: float = 0.5) -> float | None:
    """CPUs kept busy by other processes over `seconds` while this one sleeps (/proc/stat), or the
    1-minute load average where there is no /proc/stat; None where neither exists."""

    def ticks() -> tuple[int, int]:
        fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
        return sum(fields), fields[3] + (fields[4] if len(fields) > 4 else 0)  # all, idle + iowait

    try:
        total, idle = ticks()
        time.sleep(seconds)
        total2, idle2 = ticks()
    except (OSError, ValueError, IndexError):
        return os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    if total2 == total:
        return 0.0
    return (os.cpu_count() or 1) * (1 - (idle2 - idle) / (total2 - total))


def machine_line(busy: float | None) -> str:
    import torch

    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else "none"
    others = f", {busy:.1f} busy with other work before this run" if busy is not None else ""
    return (
        f"machine: {os.cpu_count()} CPUs ({usable_cpus()} usable{others}), torch {torch.__version__} "
        f"with {torch.get_num_threads()} threads, GPU: {gpu}"
    )


def oversubscribed(busy: float | None, threads: int, usable: int) -> str | None:
    """A warning when other processes already keep the cores busy: torch's threads then wait on each
    other (an op's threads meet at a barrier that a descheduled one holds up), and CPU figures
    taken with more than one thread come out many times slower than on an idle machine."""
    if busy is None or threads < 2 or busy + threads <= usable + 0.25:
        return None
    return (
        f"  WARNING  {busy:.1f} of {usable} CPUs were busy with other work before this run: "
        f"{threads}-thread CPU figures stall on each other; rerun when idle, or with --threads 1 to compare"
    )


def step_rates(steps_of: dict[str, Callable[[], None]], batch: int, steps: int) -> dict[str, float]:
    """samples/s of each step function: one warm-up step each (it pays for allocation),
    then `steps` rounds of one step of every one (interleaved, as `interleaved_medians`)."""
    for step in steps_of.values():
        step()
    spent = dict.fromkeys(steps_of, 0.0)
    for _ in range(max(1, steps)):
        for name, step in steps_of.items():
            start = time.perf_counter()
            step()
            spent[name] += time.perf_counter() - start
    return {name: max(1, steps) * batch / seconds for name, seconds in spent.items()}
