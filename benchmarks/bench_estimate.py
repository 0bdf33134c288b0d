"""`sunlit estimate` on one 8-frame sequence, as a user runs it: wall time of the whole command per method
(median of 3 runs, Python start-up and imports included), and the in-process split of the default method into
model loading, decoding, network, cues and aggregation/fusion.

    .venv/bin/python benchmarks/bench_estimate.py [SEQUENCE_FOLDER]

The default sequence is the first of the committed regression footage (tests/data/footage)."""

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import timeit  # noqa: F401  (puts the repository on sys.path, single-threaded BLAS)

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "tests" / "data" / "footage" / "seq_000000"
TARGET_S = 1.5


def wall(seq: Path, method: str, reps: int = 3) -> float:
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        subprocess.run(
            [
                sys.executable,
                "-m",
                "estimator.cli",
                "estimate",
                str(seq),
                "--poses",
                str(seq / "poses.json"),
                "--method",
                method,
            ],
            check=True,
            capture_output=True,
        )
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def split(seq: Path) -> dict:
    from estimator.core.e2e import load_e2e_model
    from estimator.core.fusion import plan_method, run_estimate
    from estimator.core.inference import card_work_width, load_model
    from estimator.footage import load_footage

    out = {}
    t0 = time.perf_counter()
    network, fused = plan_method("auto")
    model = load_e2e_model(None) if network == "e2e" else load_model(None)
    t1 = time.perf_counter()
    fo = load_footage(
        seq, seq / "poses.json", work_width=card_work_width(model), warn=lambda m: None
    )
    t2 = time.perf_counter()
    res = run_estimate(fo, network, model, fused)
    t3 = time.perf_counter()
    tm = res.timings
    out = {
        "method": f"{res.method} ({network})",
        "load model": t1 - t0,
        "decode": t2 - t1,
        "network": tm.get("network_s", 0.0) + tm.get("crops_s", 0.0),
        "cues": tm.get("cues_s", 0.0),
        "aggregation + fusion": tm.get("aggregation_s", 0.0) + tm.get("fusion_s", 0.0),
        "estimate": t3 - t2,
    }
    return out


def main():
    seq = Path(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT
    if not (seq / "poses.json").is_file():
        sys.exit(f"{seq}: not a sequence folder with poses.json")
    n = len(json.loads((seq / "poses.json").read_text())["frames"])
    print(f"`sunlit estimate` on {seq.name} ({n} frames), this machine:")
    for method in ("auto", "four-stage", "e2e", "fused"):
        w = wall(seq, method)
        print(
            f"  --method {method:<11} {w:6.2f} s wall "
            f"(target for the default {TARGET_S} s: ratio {w / TARGET_S:.2f})"
        )
    s = split(seq)
    print(f"split of the default ({s.pop('method')}), in process, model already imported:")
    for k, v in s.items():
        print(f"  {k:<22} {1000 * v:7.0f} ms")


if __name__ == "__main__":
    with tempfile.TemporaryDirectory():
        main()
