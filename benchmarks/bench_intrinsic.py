"""Chapter 3 U-Net speed on this CPU: triplets per second in training (three Siamese branches, forward +
backward + AdamW) and milliseconds per image in inference, torch against ONNX Runtime."""

import os
import tempfile

import torch  # noqa: E402
from common import timeit  # also puts the repository on sys.path and sets OPENBLAS_NUM_THREADS

from intrinsic.losses import total_loss  # noqa: E402
from intrinsic.models import build  # noqa: E402
from intrinsic.train import export_onnx  # noqa: E402


def main():
    import onnxruntime as ort

    torch.set_num_threads(os.cpu_count() or 1)
    for name, size, batch in (("compact", 128, 4), ("paper", 288, 2)):
        m = build(name)
        opt = torch.optim.AdamW(m.parameters(), 1e-3)
        I = [torch.rand(batch, 3, size, size) for _ in range(3)]
        sun = [torch.nn.functional.normalize(torch.randn(batch, 3), dim=1)] * 3

        def step():
            outs = [m(x) for x in I]
            t = total_loss([o[0] for o in outs], [o[1] for o in outs], I, [o[2] for o in outs], sun)
            opt.zero_grad()
            t["total"].backward()
            opt.step()

        t_train = timeit(step, 2 if name == "compact" else 1)
        m.eval()
        x = torch.rand(1, 3, size, size)
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "u.onnx")
            export_onnx(m, path)
            sess = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
            with torch.no_grad():
                t_torch = timeit(lambda: m(x), 5)
            t_ort = timeit(lambda: sess.run(None, {"image": x.numpy()}), 5)
        params = sum(p.numel() for p in m.parameters()) / 1e6
        print(f"{name:8s} ({params:.2f} M params, {size}x{size}): training {batch / t_train:6.2f} triplets/s; "
              f"inference torch {1000 * t_torch:7.1f} ms, ONNX Runtime {1000 * t_ort:7.1f} ms per image "
              f"(torch/ORT {t_torch / t_ort:.2f}x)")


if __name__ == "__main__":
    main()
