"""The four-stage spatio-temporal estimator (Sec. 4.2.1, Fig. 4.1):

1. random sub-images of every frame, each with its angular position (:mod:`estimator.core.crops`);
2. the single-image network on every crop, in the crop's own camera frame, brought back to the frame's camera;
3. spatial aggregation per frame (IsolationForest + MeanShift, :mod:`estimator.core.aggregate`);
4. calibration: ``R_world_from_camera`` takes every frame's estimate to the world frame;
5. temporal aggregation over the frames in the same way.

Deterministic for a given seed. Pure numpy plus the model's ``predict``: the Blender add-on runs this module
too. ``footage`` is anything with ``frames`` (uint8 (H, W, 3)), ``names``, ``poses`` and ``hfovs`` lists, such as
:class:`estimator.footage.Footage`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .aggregate import aggregate
from .crops import CROPS_PER_FRAME, WORK_WIDTH, cut_crops, sample_crops
from .errors import InputError
from .geometry import angular_error_deg, camera_to_world, elevation_azimuth

DEFAULT_CROPS = CROPS_PER_FRAME
DEFAULT_WORK_WIDTH = WORK_WIDTH


@dataclass
class FrameResult:
    name: str
    sun_camera: np.ndarray  # spatially aggregated, camera frame
    sun_world: np.ndarray
    crops_camera: np.ndarray  # (n, 3) per-crop unit estimates, camera frame
    crops_world: np.ndarray
    inliers: np.ndarray


@dataclass
class SequenceResult:
    sun_world: np.ndarray
    elevation_deg: float
    azimuth_deg: float
    spread_deg: float
    frames: list[FrameResult]
    method: str = "four-stage"
    model: str = ""
    timings: dict = field(default_factory=dict)
    sky: dict | None = None  # the Lalonde-Matthews sky block, for methods that estimate it (e2e)
    params_normalised: np.ndarray | None = None
    token_std_deg: float | None = None  # e2e: RMS angular distance of the per-token estimates from the result
    # filled by estimator.core.fusion.apply_cues (method "fused"):
    confidence: float | None = None
    uncertain: bool | None = None
    uncertain_reasons: list = field(default_factory=list)
    cues: list = field(default_factory=list)
    network_method: str | None = None
    expected_error_deg: float | None = None
    raw_confidence: float | None = None  # the fused posterior's own probability, before the card's map
    camera_kind: str | None = None  # static, narrow, moving or wide: the card's calibration used
    confidence_features: dict | None = None  # what the confidence's map read (fusion.confidence_features)

    def as_json(self) -> dict:
        out = {
            "sun_world": [float(x) for x in self.sun_world],
            "elevation_deg": float(self.elevation_deg),
            "azimuth_deg": float(self.azimuth_deg),
            "spread_deg": float(self.spread_deg),
            "method": self.method,
            "model": self.model,
            "frames": [{"image": f.name, "sun_camera": [float(x) for x in f.sun_camera],
                        "sun_world": [float(x) for x in f.sun_world]} for f in self.frames],
        }
        if self.sky is not None:
            out["sky"] = self.sky
        if self.confidence is not None:
            out["confidence"] = float(self.confidence)
            out["uncertain"] = bool(self.uncertain)
            out["uncertain_reasons"] = list(self.uncertain_reasons)
            out["expected_error_deg"] = float(self.expected_error_deg)
            out["network_method"] = self.network_method
            if self.camera_kind is not None:
                out["camera_kind"] = self.camera_kind
                out["raw_confidence"] = float(self.raw_confidence)
            out["cues"] = {c.name: c.as_json() for c in self.cues}
        return out


def predict_crops(model, frame: np.ndarray, hfov_deg: float, n: int, rng: np.random.Generator) -> np.ndarray:
    """Per-crop unit sun estimates (n, 3) in the frame's camera frame."""
    crops = sample_crops(frame.shape[:2], hfov_deg, n, rng)
    pred = model.predict(cut_crops(frame, crops, model.input_size))
    pred = pred / np.maximum(np.linalg.norm(pred, axis=1, keepdims=True), 1e-9)
    return np.einsum("nij,nj->ni", np.stack([c.R_camera_from_crop for c in crops]), pred)


def estimate_sequence(footage, model, crops_per_frame: int = DEFAULT_CROPS, seed: int = 0,
                      progress=None) -> SequenceResult:
    if crops_per_frame < 1:
        raise InputError("--crops: must be >= 1")
    rng = np.random.default_rng(seed)
    t_net = t_agg = 0.0
    frames = []
    for i, (img, name, R, hfov) in enumerate(zip(footage.frames, footage.names, footage.poses, footage.hfovs)):
        t0 = time.perf_counter()
        try:
            cam = predict_crops(model, img, hfov, crops_per_frame, rng)
        except InputError as exc:
            raise InputError(f"{name}: {exc}") from exc
        t1 = time.perf_counter()
        spatial = aggregate(cam, seed=seed + i)
        t2 = time.perf_counter()
        t_net += t1 - t0
        t_agg += t2 - t1
        frames.append(FrameResult(name, spatial.direction, camera_to_world(spatial.direction, R), cam,
                                  camera_to_world(cam, R), spatial.inliers))
        if progress:
            progress(i + 1, len(footage.frames))
    t0 = time.perf_counter()
    temporal = aggregate(np.stack([f.sun_world for f in frames]), seed=seed)
    all_crops = np.concatenate([f.crops_world for f in frames])
    spread = float(np.mean(angular_error_deg(all_crops, temporal.direction[None])))
    t_agg += time.perf_counter() - t0
    el, az = elevation_azimuth(temporal.direction)
    return SequenceResult(temporal.direction, float(el), float(az), spread, frames, "four-stage",
                          getattr(model, "name", ""), {"network_s": t_net, "aggregation_s": t_agg})


def in_world_frame(result: SequenceResult, R_new_from_world) -> SequenceResult:
    """A copy of ``result`` with every world-frame direction (the sun, each frame's and crop's estimate, each
    cue's sun) turned into another world frame by ``R_new_from_world``. The elevation and azimuth are left as
    they were: those of the frame the estimate was made in (where up was known)."""
    from dataclasses import replace

    R = np.asarray(R_new_from_world, dtype=np.float64)
    frames = [replace(f, sun_world=R @ np.asarray(f.sun_world), crops_world=np.asarray(f.crops_world) @ R.T)
              for f in result.frames]
    cues = [c.turned(R) for c in (result.cues or [])]
    return replace(result, sun_world=R @ np.asarray(result.sun_world), frames=frames, cues=cues)
