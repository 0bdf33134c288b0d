"""``sunlit render --check DIR``: verify every sample of a dataset and report per-sample problems.

Checks: files present and readable; shapes agree; metadata complete and consistent (sun_camera is
R^T sun_world); image = albedo * shading on geometry pixels (diffuse-only materials); in triplets, the views
that must share albedo do, and the "same shading" pair's departure (indirect light carries albedo colour) is
measured and bounded; sequences' poses.json matches their frames. Against ``dataset.yaml``: the recorded count
(of one shard with ``--shard``) is all there, from the recorded seed, and nothing half-written is left in
``.tmp/``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from estimator.core.errors import InputError
from estimator.core.geometry import angular_error_deg, check_rotation, world_to_camera
from estimator.exr import read_exr

META_KEYS = ("sun_world", "sun_camera", "R_world_from_camera", "hfov_deg", "sky", "seed")
PRODUCT_TOL = 1e-3  # relative, image vs albedo * shading
SAME_ALBEDO_TOL = 1e-3  # relative mean difference of the albedo pass between ref and same_albedo
SAME_SHADING_TOL = 0.15  # relative mean difference of shading between ref and same_shading (indirect bleed)


@dataclass
class CheckReport:
    samples: int = 0
    problems: dict[str, list[str]] = field(default_factory=dict)
    figures: dict[str, list[float]] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.samples > 0 and not self.problems

    def add(self, sample: str, msg: str) -> None:
        self.problems.setdefault(sample, []).append(msg)

    def figure(self, key: str, value: float) -> None:
        self.figures.setdefault(key, []).append(float(value))

    def text(self) -> str:
        lines = [f"checked {self.samples} samples: {'OK' if self.ok else f'{len(self.problems)} with problems'}"]
        for key, vals in sorted(self.figures.items()):
            lines.append(f"  {key}: median {np.median(vals):.3g}, max {np.max(vals):.3g} over {len(vals)}")
        for s, msgs in sorted(self.problems.items()):
            for m in msgs:
                lines.append(f"  {s}: {m}")
        return "\n".join(lines)


def geometry_mask(albedo: np.ndarray, depth: np.ndarray | None = None) -> np.ndarray:
    """Pixels wholly on geometry: some albedo, finite depth, and not on a silhouette (where a pixel's
    samples mix sky and surface and the product no longer holds)."""
    from scipy.ndimage import binary_erosion

    geo = albedo[..., :3].max(axis=-1) > 1e-4
    if depth is not None:
        geo &= depth[..., 0] < 1e9
    return binary_erosion(geo, iterations=1)


def _rel_diff(a, b, mask):
    if not mask.any():
        return 0.0
    return float(np.abs(a - b)[mask].mean() / max(np.abs(b)[mask].mean(), 1e-8))


def check_view(folder: Path, rep: CheckReport, name: str, panorama: bool = False) -> dict | None:
    """Check one sample folder; returns its arrays (albedo, shading, ...) for pair checks."""
    meta_path = folder / "meta.json"
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        rep.add(name, f"meta.json missing or unreadable ({exc})")
        return None
    missing = [k for k in META_KEYS if k not in meta]
    if missing:
        rep.add(name, f"meta.json lacks {missing}")
        return None
    try:
        R = check_rotation(meta["R_world_from_camera"])
        err = float(angular_error_deg(world_to_camera(meta["sun_world"], R), meta["sun_camera"]))
        if err > 1e-3:
            rep.add(name, f"sun_camera disagrees with R^T sun_world by {err:.3f} deg")
    except InputError as exc:
        rep.add(name, str(exc))
    if not panorama and not (isinstance(meta["hfov_deg"], (int, float)) and 1 < meta["hfov_deg"] < 179):
        rep.add(name, f"hfov_deg invalid: {meta['hfov_deg']!r}")
    out = {"meta": meta}
    required = ["image.exr", "image.png"] + ([] if panorama else ["albedo.exr", "shading.exr"])
    for fname in required + [f for f in ("normal.exr", "depth.exr") if (folder / f).exists()]:
        p = folder / fname
        if not p.exists():
            rep.add(name, f"{fname} missing")
            continue
        try:
            if fname.endswith(".png"):
                from PIL import Image

                with Image.open(p) as im:
                    im.load()
                    arr = np.asarray(im)
            else:
                arr = read_exr(p)
        except Exception as exc:  # unreadable files of any kind
            rep.add(name, f"{fname} unreadable ({exc})")
            continue
        if not np.all(np.isfinite(arr)):
            rep.add(name, f"{fname} holds NaN or infinite values")
        out[fname.split(".")[0] + ("_png" if fname.endswith(".png") else "")] = arr
    shapes = {k: v.shape[:2] for k, v in out.items() if isinstance(v, np.ndarray)}
    if len(set(shapes.values())) > 1:
        rep.add(name, f"image sizes differ: {shapes}")
        return out
    if list(meta.get("image_size", [])) and shapes and list(meta["image_size"]) != [next(iter(shapes.values()))[1],
                                                                                  next(iter(shapes.values()))[0]]:
        rep.add(name, f"meta image_size {meta['image_size']} does not match the files {shapes}")
    if {"image", "albedo", "shading"} <= out.keys() and not meta.get("render", {}).get("denoised", False):
        img, alb, sh = out["image"][..., :3], out["albedo"][..., :3], out["shading"][..., :3]
        geo = geometry_mask(alb, out.get("depth"))
        rel = _rel_diff(img, alb * sh, geo)
        rep.figure("image vs albedo*shading (relative)", rel)
        if rel > PRODUCT_TOL:
            rep.add(name, f"image != albedo * shading on geometry pixels (relative error {rel:.2e} > {PRODUCT_TOL})")
    return out


def check_counts(root: Path, rep: CheckReport, shard: tuple[int, int] = (0, 1)) -> None:
    """Against ``dataset.yaml``: every index of the recorded count (of this shard) present, nothing beyond it,
    every sample from the recorded seed, and no half-written samples left in ``.tmp/``."""
    from estimator.config import read_yaml
    from estimator.dataset import SAMPLE_PREFIX, sample_name

    record = read_yaml(root / "dataset.yaml")
    kind, count, seed = record.get("kind"), int(record.get("count", 0)), record.get("seed")
    if kind not in SAMPLE_PREFIX:
        rep.add("dataset.yaml", f"unknown kind {kind!r}")
        return
    k, n = shard
    expected = {sample_name(kind, i): i for i in range(k, count, n)}
    present = {p.name for p in root.iterdir() if p.is_dir() and p.name.startswith(SAMPLE_PREFIX[kind] + "_")}
    missing = sorted(expected[m] for m in set(expected) - present)
    if missing:
        shown = ", ".join(map(str, missing[:20])) + (f" and {len(missing) - 20} more" if len(missing) > 20 else "")
        rep.add("dataset.yaml", f"{len(missing)} of {len(expected)} samples missing (count {count}"
                                f"{f', shard {k}/{n}' if n > 1 else ''}): indices {shown}; `--resume` renders them")
    extra = sorted(present - set(expected))
    if extra and n == 1:
        rep.add("dataset.yaml", f"{len(extra)} sample(s) beyond the recorded count {count}: {', '.join(extra[:5])}")
    tmp = root / ".tmp"
    left = sorted(p.name for p in tmp.iterdir()) if tmp.is_dir() else []
    if left:
        rep.add(".tmp", f"{len(left)} half-written sample(s) left by an interrupted run ({', '.join(left[:5])}); "
                        f"`--resume` completes them and cleans .tmp/")
    for name in sorted(present & set(expected)):
        meta = next((root / name).rglob("meta.json"), None)
        if meta is None:
            continue
        try:
            got = json.loads(meta.read_text()).get("seed")
        except (OSError, json.JSONDecodeError):
            continue  # reported by the per-sample checks
        if seed is not None and got != seed:
            rep.add(name, f"rendered with seed {got}, but dataset.yaml records seed {seed}")


def check_dataset(root: Path, shard: tuple[int, int] = (0, 1)) -> CheckReport:
    root = Path(root)
    if not (root / "dataset.yaml").is_file():
        raise InputError(f"{root}: no dataset.yaml here; not a sunlit dataset")
    rep = CheckReport()
    check_counts(root, rep, shard)
    for sample in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        rep.samples += 1
        name = sample.name
        if name.startswith("triplet_"):
            views = {v: check_view(sample / v, rep, f"{name}/{v}") for v in ("ref", "same_albedo", "same_shading")}
            if all(v is not None and "albedo" in v and "shading" in v for v in views.values()):
                r, a, s = views["ref"], views["same_albedo"], views["same_shading"]
                geo = r["albedo"].max(axis=-1) > 1e-4
                d_alb = _rel_diff(a["albedo"], r["albedo"], geo)
                d_sh = _rel_diff(s["shading"], r["shading"], geo)
                d_sh_other = _rel_diff(a["shading"], r["shading"], geo)
                rep.figure("same_albedo: albedo difference (relative)", d_alb)
                rep.figure("same_shading: shading difference (relative)", d_sh)
                if d_alb > SAME_ALBEDO_TOL:
                    rep.add(name, f"same_albedo does not share ref's albedo (relative difference {d_alb:.2e})")
                if d_sh > SAME_SHADING_TOL:
                    rep.add(name, f"same_shading departs from ref's shading by {d_sh:.3f} (> {SAME_SHADING_TOL})")
                if d_sh_other <= d_sh:
                    rep.add(name, "same_albedo's shading is no more different from ref than same_shading's")
                if r["meta"]["sun_world"] != s["meta"]["sun_world"] or r["meta"]["sun_world"] == a["meta"]["sun_world"]:
                    rep.add(name, "sun directions do not follow the triplet pattern (S1, S2, S1)")
        elif name.startswith("seq_"):
            try:
                poses = json.loads((sample / "poses.json").read_text())
            except (OSError, json.JSONDecodeError) as exc:
                rep.add(name, f"poses.json missing or unreadable ({exc})")
                continue
            if "hfov_deg" not in poses or not poses.get("frames"):
                rep.add(name, "poses.json lacks hfov_deg or frames")
                continue
            for fr in poses["frames"]:
                frame_dir = (sample / fr["image"]).parent
                view = check_view(frame_dir, rep, f"{name}/{frame_dir.name}")
                if view is None:
                    continue
                if not (sample / fr["image"]).is_file():
                    rep.add(name, f"poses.json names {fr['image']}, which is missing")
                if not np.allclose(fr["R_world_from_camera"], view["meta"]["R_world_from_camera"], atol=1e-9):
                    rep.add(name, f"{fr['image']}: pose differs from its meta.json")
        elif name.startswith("pano_"):
            check_view(sample, rep, name, panorama=True)
        else:
            rep.samples -= 1
    if rep.samples == 0:
        rep.add(str(root), "no samples found")
    return rep
