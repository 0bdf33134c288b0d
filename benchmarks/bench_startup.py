"""How much of the default `sunlit estimate` is start-up: the whole command on the committed 8-frame footage
against a bare `python -c "import numpy, onnxruntime, PIL.Image"` (the imports no estimate can do without),
both timed here in the same run, interleaved, median of N runs each. Prints both and their ratio (the
target is 3.5 or less) in wall time and in CPU time (user + system of the child: on a machine shared with
other work the wall times swing with the load, the CPU times much less), and which modules the estimate
imports that it does not run.

    .venv/bin/python benchmarks/bench_startup.py [--reps 7] [SEQUENCE_FOLDER]
"""

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "tests" / "data" / "footage" / "seq_000000"
TARGET_RATIO = 3.5
# modules the default estimate never runs: importing them is start-up time spent for nothing
UNNEEDED = ("datagen", "scipy.ndimage", "torch", "matplotlib", "sklearn", "estimator.training", "tqdm", "yaml")


def run(cmd: list[str], env: dict) -> tuple[float, float]:
    """(wall seconds, CPU seconds) of one run of ``cmd``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, cwd=ROOT)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sequence", nargs="?", default=str(DEFAULT))
    ap.add_argument("--reps", type=int, default=7)
    a = ap.parse_args()
    seq = Path(a.sequence)
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}",
           "OPENBLAS_NUM_THREADS": "1"}
    bare = [sys.executable, "-c", "import numpy, onnxruntime, PIL.Image"]
    estimate = [sys.executable, "-m", "estimator.cli", "estimate", str(seq), "--poses", str(seq / "poses.json")]
    run(bare, env), run(estimate, env)  # warm the file cache
    tb, te = [], []
    for _ in range(a.reps):
        tb.append(run(bare, env))
        te.append(run(estimate, env))
    b, e = statistics.median(w for w, _ in tb), statistics.median(w for w, _ in te)
    bc, ec = statistics.median(c for _, c in tb), statistics.median(c for _, c in te)
    probe = ("import sys, runpy; sys.argv = " + repr(estimate[2:]) + "\n"
             "try:\n    runpy.run_module('estimator.cli', run_name='__main__')\nexcept SystemExit:\n    pass\n"
             "print('\\n'.join(sorted(sys.modules)))")
    mods = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, cwd=ROOT).stdout
    loaded = set(mods.split())
    extra = sorted(u for u in UNNEEDED if u in loaded)
    name = seq.relative_to(ROOT) if seq.is_relative_to(ROOT) else seq
    print(f"bare imports (numpy, onnxruntime, PIL.Image): wall {b:.3f} s, CPU {bc:.3f} s (medians of {a.reps})")
    print(f"sunlit estimate {name} (default method): wall {e:.3f} s, CPU {ec:.3f} s (medians of {a.reps})")
    print(f"ratio: wall {e / b:.2f}, CPU {ec / bc:.2f} (target <= {TARGET_RATIO}); load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    print(f"modules imported that the estimate does not run: {', '.join(extra) or 'none'}")


if __name__ == "__main__":
    main()
