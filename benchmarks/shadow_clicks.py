"""Sun from a shadow on rendered pole plates (datagen/shadow_plate.py): the default fused estimate with one
``--shadow`` from exact clicks and from clicks with N px of noise, against the true sun; the geometry alone
for the same clicks; and the network-and-cues estimate without the shadow, for comparison.

    .venv/bin/python benchmarks/shadow_clicks.py --plates 8 --noise 3 --draws 5
    .venv/bin/python benchmarks/shadow_clicks.py --plates 1 --figure docs/shadow.png   # the how-to's picture
"""

import argparse
import tempfile
from pathlib import Path

import common  # noqa: F401  (repository root on the path, single-threaded BLAS)
import numpy as np


def _clicks_arg(pts):
    return ":".join(f"{x:.3f},{y:.3f}" for x, y in pts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--plates", type=int, default=8)
    ap.add_argument("--noise", type=float, default=3.0, help="click noise, pixels (one standard deviation)")
    ap.add_argument("--draws", type=int, default=5, help="noisy click sets per plate")
    ap.add_argument("--seed", type=int, default=500)
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--figure", help="write the how-to's picture of the first plate here (PNG)")
    args = ap.parse_args()

    from datagen.shadow_plate import render_plate, sample_plate
    from estimator.checkpoints import load_e2e_model
    from estimator.core.fusion import run_estimate
    from estimator.core.geometry import angular_error_deg
    from estimator.core.shadow import ShadowClicks, parse_shadow_spec, sun_from_shadow
    from estimator.footage import load_footage

    model = load_e2e_model(None)
    rng = np.random.default_rng(args.seed)
    tmp = Path(tempfile.mkdtemp(prefix="sunlit-shadow-"))
    exact, noisy, geometry, without = [], [], [], []
    first = None
    for k in range(args.plates):
        plate = sample_plate(rng)
        folder = render_plate(plate, tmp / f"plate_{k}", samples=args.samples, seed=k)
        footage = load_footage(folder, folder / "poses.json", warn=lambda m: None)
        truth = plate.sun_world
        pts = [np.asarray(p) for p in (plate.base_px, plate.top_px, plate.tip_px)]
        spec = parse_shadow_spec("image.png:" + _clicks_arg(pts))
        res = run_estimate(footage, "e2e", model, True, shadows=[spec])
        exact.append(float(angular_error_deg(res.sun_world, truth)))
        cues = ", ".join(f"{c.name} {c.sigma_deg:.1f} deg wide, {float(angular_error_deg(c.sun_world, truth)):.1f} off"
                         for c in res.cues if c.fired and c.sun_world is not None)
        without.append(float(angular_error_deg(run_estimate(footage, "e2e", model, True).sun_world, truth)))
        for _ in range(args.draws):
            q = [p + rng.normal(0, args.noise, 2) for p in pts]
            try:
                spec = parse_shadow_spec("image.png:" + _clicks_arg(q))
                res = run_estimate(footage, "e2e", model, True, shadows=[spec], click_px=args.noise)
                geo = sun_from_shadow(plate.R_world_from_camera, ShadowClicks(*map(tuple, q), plate.size,
                                                                              plate.hfov_deg), args.noise)
            except Exception as exc:  # a noisy click can fall on impossible geometry: refused, counted
                print(f"plate {k}: refused: {exc}")
                continue
            noisy.append(float(angular_error_deg(res.sun_world, truth)))
            geometry.append(float(angular_error_deg(geo.sun_world, truth)))
            if first is None:
                first = (plate, folder, q, res.sun_world, geo)
        print(f"plate {k}: sun {plate.sun_elevation_deg:.1f} deg high; exact clicks {exact[-1]:.2f} deg, "
              f"without a shadow {without[-1]:.1f} deg; cues with exact clicks: {cues}")

    def stats(v):
        return f"median {np.median(v):.2f}, mean {np.mean(v):.2f}, max {np.max(v):.2f} deg (n={len(v)})"

    print(f"default fused estimate with the shadow, exact clicks: {stats(exact)}")
    print(f"default fused estimate with the shadow, {args.noise:g} px click noise: {stats(noisy)}")
    print(f"the shadow's geometry alone, {args.noise:g} px click noise: {stats(geometry)}")
    print(f"default fused estimate without the shadow: {stats(without)}")
    if args.figure and first:
        figure(first, args, tmp)


def figure(first, args, tmp: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    from datagen.shadow_plate import render_plate
    from estimator.core.geometry import angular_error_deg, elevation_azimuth

    plate, folder, q, sun, geo = first
    result = render_plate(plate, tmp / "result", samples=args.samples, sun_world=sun, virtual_box=True)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.9), dpi=110)
    names = ("1 base", "2 top", "3 tip")
    colours = ("#ff4040", "#40ff60", "#40d0ff")
    for ax, img, title in ((axes[0], folder / "image.png", "the plate: three clicks"),
                           (axes[1], result / "image.png", "the scene lit by the answer, a virtual box added")):
        ax.imshow(Image.open(img))
        ax.set_title(title, fontsize=10)
        ax.axis("off")
    a = axes[0]
    a.plot([q[0][0], q[1][0]], [q[0][1], q[1][1]], color="#ffd030", lw=1.2)
    a.plot([q[0][0], q[2][0]], [q[0][1], q[2][1]], color="#ffd030", lw=1.2, ls="--")
    for p, n, c in zip(q, names, colours):
        a.scatter([p[0]], [p[1]], s=40, facecolors="none", edgecolors=c, linewidths=1.8)
        a.annotate(n, p, xytext=(6, -6), textcoords="offset points", color=c, fontsize=9, weight="bold")
    axes[1].scatter([plate.tip_px[0]], [plate.tip_px[1]], s=40, facecolors="none", edgecolors="#40d0ff",
                    linewidths=1.8)
    el, az = elevation_azimuth(sun)
    err = float(angular_error_deg(sun, plate.sun_world))
    fig.suptitle(f"Sun from a shadow with {args.noise:g} px click noise: elevation {float(el):.1f}° ± "
                 f"{geo.elevation_sigma_deg:.1f}°, azimuth {float(az):.1f}° ± {geo.azimuth_sigma_deg:.1f}° "
                 f"(true {plate.sun_elevation_deg:.1f}°, {plate.sun_azimuth_deg:.1f}°; {err:.1f}° off)", fontsize=10)
    fig.tight_layout()
    fig.savefig(args.figure)
    print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()
