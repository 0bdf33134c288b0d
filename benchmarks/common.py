"""Shared by the benchmark scripts: run from the repository root, single-threaded OpenBLAS as the CLI uses."""

import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as the CLI does
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


def timeit(fn, reps: int) -> float:
    """Seconds per call of ``fn`` over ``reps`` calls, after one warm-up call."""
    fn()
    t = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t) / reps


def ablation_runs(variants: dict, only, out):
    """(name, change, run folder) of each ablation variant that ``--only`` (substrings) keeps, one folder
    per variant under ``out``."""
    from pathlib import Path

    for name, change in variants.items():
        if only and not any(s in name for s in only):
            continue
        slug = "".join(c if c.isalnum() else "-" for c in name).strip("-")[:40]
        yield name, change, Path(out) / slug


def emit(lines, out=None) -> int:
    """Print a benchmark's report and, with ``out``, write it there too; the exit status 0."""
    from pathlib import Path

    text = "\n".join(lines)
    print(text)
    if out:
        Path(out).write_text(text + "\n")
    return 0
