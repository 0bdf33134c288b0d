"""Four-stage estimator speed on this CPU: ms per sequence of 8 frames x 4 crops (network only), torch against
ONNX Runtime; aggregation time per sequence; training throughput in crops per second."""

import os
import tempfile

import numpy as np  # noqa: E402
import torch  # noqa: E402
from common import timeit  # also puts the repository on sys.path and sets OPENBLAS_NUM_THREADS

from estimator.checkpoints import export_onnx  # noqa: E402
from estimator.core.aggregate import aggregate  # noqa: E402
from estimator.core.inference import DEFAULT_MODEL, OnnxSunNet  # noqa: E402
from estimator.losses import sun_losses  # noqa: E402
from estimator.models import build_sunnet  # noqa: E402


def main():
    torch.set_num_threads(os.cpu_count() or 1)
    rng = np.random.default_rng(0)
    for name in ("compact", "paper"):
        m = build_sunnet(name).eval()
        s = m.cfg.input_size
        x = rng.random((32, 3, s, s), dtype=np.float32)
        with tempfile.TemporaryDirectory() as tmp:
            ort = OnnxSunNet(export_onnx(m, os.path.join(tmp, "m.onnx"), s))
            reps = 10 if name == "compact" else 2
            with torch.no_grad():
                t_torch = timeit(lambda: m(torch.from_numpy(x)), reps)
            t_ort = timeit(lambda: ort.predict(x), reps)
        params = sum(p.numel() for p in m.parameters())
        print(f"{name:8s} ({params / 1e6:.2f} M params, {s}x{s}): 8 frames x 4 crops: torch {1000 * t_torch:7.1f} ms, "
              f"ONNX Runtime {1000 * t_ort:7.1f} ms (torch/ORT {t_torch / t_ort:.2f}x)")
    if DEFAULT_MODEL.is_file():
        print(f"shipped model {DEFAULT_MODEL.name}: {DEFAULT_MODEL.stat().st_size / 1e6:.2f} MB")
    # aggregation: 8 frames x 32 crops (spatial) + temporal, as `sunlit estimate` does by default
    v = rng.normal(size=(8, 32, 3)) + np.array([0, 0.5, 1.0])

    def agg():
        frames = [aggregate(v[i], seed=i).direction for i in range(8)]
        aggregate(np.stack(frames))

    print(f"aggregation for 8 frames x 32 crops (IsolationForest + MeanShift): {1000 * timeit(agg, 5):.0f} ms")
    # training throughput of the compact network (forward + backward + AdamW step, batch 64)
    m = build_sunnet("compact").train()
    opt = torch.optim.AdamW(m.parameters(), 1e-3)
    xb = torch.rand(64, 3, 64, 64)
    yb = torch.nn.functional.normalize(torch.randn(64, 3), dim=1)

    def step():
        loss = sun_losses(m(xb), yb)["total"]
        opt.zero_grad()
        loss.backward()
        opt.step()

    t = timeit(step, 5)
    print(f"training (compact, batch 64, network only): {64 / t:.0f} crops/s; see log.csv of a run for the "
          f"end-to-end rate with crop synthesis")


if __name__ == "__main__":
    main()
