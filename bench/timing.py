"""Wall-clock helpers shared by the benchmark programs."""

import statistics
import time


def median_s(func, repeat: int) -> float:
    """Return the median wall time [s] of ``repeat`` calls of ``func()``."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        func()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def best(func, repeat: int = 5):
    """Return (best wall time [s], last result) of ``repeat`` calls of ``func()``."""
    times = []
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = func()
        times.append(time.perf_counter() - t0)
    return min(times), out
