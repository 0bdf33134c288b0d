"""Shared by the benchmark scripts: run from the repository root, single-threaded OpenBLAS as the CLI uses."""

import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


def timeit(fn, reps: int) -> float:
    """Seconds per call of ``fn`` over ``reps`` calls, after one warm-up call."""
    fn()
    t = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t) / reps
