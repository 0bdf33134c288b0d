"""``sunlit demo``: the main job on built-in defaults.

1. render a short synthetic sequence with a known sun (datagen, Blender);
2. estimate the sun from its frames and poses with the default method (``--method auto``: the method that
   the shipped fusion card names, chosen on validation footage: a shipped network with ONNX Runtime, fused
   with the physical cues);
3. print the estimate, the truth and the error;
4. write a picture of the per-frame estimates and the result on the sky dome, next to the frames.
"""

from __future__ import annotations

import json
from pathlib import Path

from estimator.bounds import seed_arg

# The sun stands 20 to 45 deg high: high enough to light the street, low enough that its azimuth means
# something (a sun near the zenith has almost none, and the first picture a user sees could not show whether
# the tool works). tests/test_estimate_cli.py bounds the demo's error.
DEMO_CONFIG = """\
scene: {kind: realistic}
sun: {elevation_deg: [20.0, 45.0]}
output: {kind: sequence, frames: 8, path: pan}
image: {width: 320, height: 240, samples: 16, denoise: true, normal: false, depth: false, filter_width_px: 1.5}
"""


def register(sub, groups: dict) -> None:
    p = sub.add_parser("demo", help="render a synthetic sequence, estimate its sun, compare with the truth",
                       description="Render an 8-frame synthetic street sequence with a known sun, estimate the "
                                   "sun from it with the shipped model, print estimate, truth and error, and "
                                   "write a picture of the estimates on the sky.")
    p.add_argument("--out", default="demo-output", help="output folder (default: demo-output)")
    p.add_argument("--seed", type=seed_arg(), default=7, help="scene seed (default 7)")
    p.set_defaults(func=run)


def run(args) -> int:
    import numpy as np

    from estimator.core.e2e import load_e2e_model
    from estimator.core.fusion import describe_cues, plan_method, run_estimate
    from estimator.core.geometry import angular_error_deg, elevation_azimuth
    from estimator.core.inference import card_work_width, load_model
    from estimator.footage import load_footage

    from ._bpy import require_render_extra
    from .config import load_config
    from .render import render_dataset

    require_render_extra()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cfg_path = out / "demo-sequence.yaml"
    cfg_path.write_text(DEMO_CONFIG)
    data = out / "data"
    print("1/3 rendering an 8-frame synthetic sequence with Blender (about a minute on 2 cores)...")
    render_dataset(load_config(cfg_path), data, count=1, seed=args.seed, resume=True)
    seq = data / "seq_000000"
    poses = json.loads((seq / "poses.json").read_text())
    truth = np.asarray(poses["sun_world"])
    network, fused = plan_method("auto")
    print(f"2/3 estimating the sun from the frames and camera poses ({'fused: ' if fused else ''}{network} "
          f"network, ONNX Runtime{', physical cues' if fused else ''})...")
    model = load_e2e_model(None) if network == "e2e" else load_model()
    fo = load_footage(seq, seq / "poses.json", work_width=card_work_width(model), warn=lambda m: None)
    res = run_estimate(fo, network, model, fused, seed=0)
    el_t, az_t = elevation_azimuth(truth)
    err = float(angular_error_deg(res.sun_world, truth))
    print(f"3/3 result over {len(res.frames)} frames ({poses['path']} path):")
    print(f"    estimate  elevation {res.elevation_deg:6.1f} deg  azimuth {res.azimuth_deg:6.1f} deg  "
          f"(spread {res.spread_deg:.1f} deg)")
    print(f"    truth     elevation {float(el_t):6.1f} deg  azimuth {float(az_t):6.1f} deg")
    print(f"    error     {err:.1f} deg")
    if fused:
        for line in describe_cues(res):
            print("    " + line.strip())
    js = res.as_json()
    js["truth_sun_world"] = truth.tolist()
    js["error_deg"] = err
    (out / "estimate.json").write_text(json.dumps(js, indent=2))
    pic = demo_picture(res, truth, seq, poses, out / "estimate.png", err)
    print(f"wrote {pic} (frames and the estimates on the sky dome) and {out / 'estimate.json'}")
    return 0


def demo_picture(res, truth, seq: Path, poses: dict, path: Path, err: float) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from PIL import Image

    from estimator.plots import draw_sky_dome, save_figure

    fig = plt.figure(figsize=(12, 5.2), dpi=100)
    frames = poses["frames"][:8]
    for i, fr in enumerate(frames):
        ax = fig.add_axes([0.01 + (i % 4) * 0.145, 0.52 - (i // 4) * 0.45, 0.14, 0.42])
        ax.imshow(np.asarray(Image.open(seq / fr["image"])))
        ax.set_axis_off()
        ax.set_title(f"frame {i}", fontsize=8)
    ax = fig.add_axes([0.62, 0.08, 0.34, 0.8], projection="polar")
    draw_sky_dome(ax, res, truth, legend_cols=4)
    ax.set_title(f"sun on the sky dome (N up, E right): error {err:.1f}°", fontsize=10)
    return save_figure(fig, path)
