"""``sunlit demo``: the main job on built-in defaults."""

from __future__ import annotations

from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("demo", help="run the built-in demo and say where its outputs went",
                       description="Compute today's noon sun for a built-in place and render its sky.")
    p.add_argument("--out", default="demo-output", help="output folder (default: demo-output)")
    p.set_defaults(func=run)


def run(args) -> int:
    import numpy as np

    from .exr import write_exr
    from .sky import LMParams, render_lm
    from .solar import solar_position

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pos = solar_position(47.3769, 8.5417, "2026-06-21T13:30:00+02:00", 408)
    print(f"sun over Zurich, 2026-06-21 13:30 CEST: elevation {pos.elevation_deg:.2f} deg, "
          f"azimuth {pos.azimuth_deg:.2f} deg, sun_world {np.round(pos.sun_world, 4).tolist()}")
    img = render_lm(1024, LMParams(pos.elevation_deg, pos.azimuth_deg, 3.0))
    path = write_exr(out / "sky_lm.exr", img)
    print(f"wrote the matching Lalonde-Matthews sky to {path}")
    return 0
