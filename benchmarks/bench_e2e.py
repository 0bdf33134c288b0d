"""End-to-end Transformer speed on this CPU: ms per 32-crop sequence (8 frames x 4 crops), torch against
ONNX Runtime, for the compact and the paper configuration (the thesis reports 90 ms on an RTX 3090 for the
paper's); the time to cut and encode the tokens; training sequences per second (network only, and with the
sequence synthesis from panoramas when a dataset is given)."""

import argparse
import os
import tempfile
from pathlib import Path

import numpy as np  # noqa: E402
import torch  # noqa: E402
from common import timeit  # also puts the repository on sys.path and sets OPENBLAS_NUM_THREADS

from estimator.core.e2e import tokens_for_frames  # noqa: E402
from estimator.core.geometry import camera_pose  # noqa: E402
from estimator.models import build_e2e  # noqa: E402
from estimator.models.e2e import align_mean  # noqa: E402
from estimator.train_e2e import export_onnx, light_losses  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", nargs="*", default=[], help="panorama datasets, to time training with synthesis")
    args = ap.parse_args()
    torch.set_num_threads(os.cpu_count() or 1)
    import onnxruntime as ort

    rng = np.random.default_rng(0)
    for name in ("compact", "paper"):
        m = build_e2e(name).eval()
        s, w = m.cfg.input_size, m.cfg.width
        x = rng.random((1, 32, 3, s, s), dtype=np.float32)
        pe = rng.random((1, 32, w), dtype=np.float32)
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "m.onnx"
            diff = export_onnx(m, path, s, w)
            sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
            size_mb = path.stat().st_size / 1e6
            reps = 10 if name == "compact" else 3
            with torch.no_grad():
                t_torch = timeit(lambda: m(torch.from_numpy(x), torch.from_numpy(pe)), reps)
            t_ort = timeit(lambda: sess.run(None, {"crops": x, "posenc": pe}), reps)
        params = sum(p.numel() for p in m.parameters())
        print(f"{name:8s} ({params / 1e6:.2f} M params, {s}x{s} crops, ONNX {size_mb:.1f} MB, |torch-ORT| {diff:.1e}): "
              f"32 tokens: torch {1000 * t_torch:7.1f} ms, ONNX Runtime {1000 * t_ort:7.1f} ms "
              f"(torch/ORT {t_torch / t_ort:.2f}x; thesis: 90 ms on an RTX 3090)")
    frames = [rng.integers(0, 255, (107, 160, 3), dtype=np.uint8) for _ in range(8)]
    poses = [camera_pose(45 * k) for k in range(8)]
    t_tok = timeit(lambda: tokens_for_frames(frames, poses, [60.0] * 8, 4, 64, 192, np.random.default_rng(0)), 5)
    print(f"cutting and encoding 32 tokens from 8 frames of 160x107: {1000 * t_tok:.1f} ms")
    m = build_e2e("compact").train()
    opt = torch.optim.AdamW(m.parameters(), 5e-4)
    xb, peb = torch.rand(8, 32, 3, 64, 64), torch.rand(8, 32, 192)
    R = torch.from_numpy(np.stack([[camera_pose(rng.uniform(0, 360)) for _ in range(32)] for _ in range(8)])).float()
    sun = torch.nn.functional.normalize(torch.rand(8, 3) + 0.1, dim=1)
    par, has = torch.randn(8, 9), torch.ones(8, dtype=torch.bool)

    def step():
        s_, p_, _ = align_mean(m(xb, peb), R)
        loss = light_losses(s_, p_, sun, par, has, True)["total"]
        opt.zero_grad()
        loss.backward()
        opt.step()

    t = timeit(step, 3)
    print(f"training (compact, 8 sequences x 32 tokens, network only): {8 / t:.2f} sequences/s")
    if args.data:
        from estimator.core.e2e import ParamCodec
        from estimator.train_e2e import discover, load_pixels, load_train_config, make_batch

        cfg = load_train_config()
        src = [s for _, s in discover(args.data)][:20]
        for s_ in src:
            load_pixels(s_)
        codec = ParamCodec.fit(np.stack([s_.params for s_ in src if s_.params is not None]))
        t = timeit(lambda: make_batch(src, cfg, codec, np.random.SeedSequence(0), 192, 64), 3)
        print(f"sequence synthesis from panoramas (8 sequences per batch): {8 / t:.2f} sequences/s on one core; "
              f"the training log's sequences_per_s is the end-to-end rate")


if __name__ == "__main__":
    main()
