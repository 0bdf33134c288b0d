"""The end-to-end estimator (Sec. 4.2.2) outside the network: tokens, parameter normalisation, alignment.

- :func:`sample_tokens` picks up to ``max_frames`` frames of a sequence, ``n`` random crops of each, and their
  stacked positional encodings (camera yaw, crop's horizontal and vertical angle; Eq. 4.13).
- :class:`ParamCodec` maps the 9 Lalonde-Matthews sky parameters (w_sun, w_sky, beta, kappa, turbidity) to the
  network's normalised targets and back: logarithms of the positive ones, then the training-set mean and
  standard deviation, which travel with the model in its card.
- :func:`aggregate_tokens` aligns each token's sun vector to the world frame by its camera pose and averages
  all tokens' parameters (Sec. 4.2.2, Alignment).

Pure numpy plus the model's ``predict``, like :mod:`estimator.core.four_stage`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .crops import WORK_WIDTH, cut_crops, sample_crops
from .errors import InputError, ModelError
from .four_stage import FrameResult, SequenceResult
from .geometry import angular_error_deg, camera_yaw_deg, elevation_azimuth, world_to_camera
from .posenc import stacked_encoding

PARAM_NAMES = ("w_sun_r", "w_sun_g", "w_sun_b", "w_sky_r", "w_sky_g", "w_sky_b", "beta", "kappa", "turbidity")
PARAM_GROUPS = {"w_sun": slice(0, 3), "w_sky": slice(3, 6), "beta": slice(6, 7), "kappa": slice(7, 8),
                "turbidity": slice(8, 9)}
_LOG = np.array([True] * 8 + [False])  # turbidity stays linear
MAX_FRAMES = 16  # the exported model is checked for 1 to 16 frames


def lm_vector(lm: dict) -> np.ndarray:
    """The 9 sky parameters of a ``meta.json`` ``sky.lalonde_matthews`` block, in PARAM_NAMES order."""
    try:
        return np.array([*lm["w_sun"], *lm["w_sky"], lm["beta"], lm["kappa"], lm["turbidity"]], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"Lalonde-Matthews block without the 9 sky parameters ({exc})") from exc


def sky_block(v: np.ndarray) -> dict:
    """The contract's ``sky`` block of ``sunlit estimate --json`` from a 9-vector (turbidity clipped to the
    Preetham model's range)."""
    from .sky import TURBIDITY_RANGE

    v = [float(x) for x in v]
    v[8] = float(np.clip(v[8], *TURBIDITY_RANGE))
    return {"turbidity": v[8], "w_sun": v[0:3], "w_sky": v[3:6], "beta": v[6], "kappa": v[7]}


@dataclass(frozen=True)
class ParamCodec:
    mean: tuple
    std: tuple

    @staticmethod
    def fit(params: np.ndarray) -> "ParamCodec":
        t = ParamCodec._forward(np.asarray(params, dtype=np.float64))
        return ParamCodec(tuple(t.mean(axis=0).tolist()), tuple(np.maximum(t.std(axis=0), 1e-6).tolist()))

    @staticmethod
    def _forward(p):
        if np.any(p[..., _LOG] <= 0):
            raise InputError("sky parameters: w_sun, w_sky, beta and kappa must be positive")
        return np.where(_LOG, np.log(np.where(_LOG, p, 1.0)), p)

    def encode(self, params) -> np.ndarray:
        return (self._forward(np.asarray(params, dtype=np.float64)) - np.asarray(self.mean)) / np.asarray(self.std)

    def decode(self, z) -> np.ndarray:
        t = np.asarray(z, dtype=np.float64) * np.asarray(self.std) + np.asarray(self.mean)
        return np.where(_LOG, np.exp(np.where(_LOG, t, 0.0)), t)

    def as_dict(self) -> dict:
        return {"names": list(PARAM_NAMES), "transform": ["log" if x else "linear" for x in _LOG],
                "mean": list(self.mean), "std": list(self.std)}

    @staticmethod
    def from_dict(d: dict) -> "ParamCodec":
        if list(d.get("names", [])) != list(PARAM_NAMES):
            raise ModelError("model card: parameter statistics for other parameters than the 9 sky parameters")
        return ParamCodec(tuple(d["mean"]), tuple(d["std"]))


@dataclass
class Tokens:
    crops: np.ndarray  # (T, 3, S, S) float32
    posenc: np.ndarray  # (T, width) float32
    R_world_from_camera: np.ndarray  # (T, 3, 3) of each token's frame
    frame: np.ndarray  # (T,) frame index in the footage


def frame_indices(n_frames: int, k: int) -> list[int]:
    """``k`` frames spread evenly over ``n_frames`` (all of them when there are fewer)."""
    if n_frames < 1:
        raise InputError("no frames")
    if n_frames <= k:
        return list(range(n_frames))
    return sorted({int(round(x)) for x in np.linspace(0, n_frames - 1, k)})


def tokens_for_frames(frames, poses, hfovs, n: int, size: int, width: int, rng: np.random.Generator,
                      posenc: str = "cyclic", alpha: float = 1.0, crop_frac=(0.35, 0.7), min_pixels: int = 16,
                      names=None) -> Tokens:
    """``n`` random crops of every given frame with their encodings (Sec. 4.2.2)."""
    xs, yaw, h, v, R, fi = [], [], [], [], [], []
    for i, (img, pose, hfov) in enumerate(zip(frames, poses, hfovs)):
        try:
            crops = sample_crops(img.shape[:2], hfov, n, rng, crop_frac, min_pixels)
        except InputError as exc:
            raise InputError(f"{names[i] if names else f'frame {i}'}: {exc}") from exc
        xs.append(cut_crops(img, crops, size))
        y = np.radians(camera_yaw_deg(pose))
        for c in crops:
            yaw.append(y)
            h.append(np.radians(c.h_angle_deg))
            v.append(np.radians(c.v_angle_deg))
            R.append(pose)
            fi.append(i)
    pe = stacked_encoding(np.array(yaw), np.array(h), np.array(v), width, alpha, posenc).astype(np.float32)
    return Tokens(np.concatenate(xs), pe, np.stack(R).astype(np.float64), np.array(fi))


def aggregate_tokens(out: np.ndarray, R_world_from_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(T, 12) token outputs -> (unit world sun vector, mean normalised parameters (9,), per-token unit world
    sun vectors (T, 3))."""
    sun_tok = np.einsum("tij,tj->ti", R_world_from_camera, out[:, :3])
    mean = sun_tok.mean(axis=0)
    unit_tok = sun_tok / np.maximum(np.linalg.norm(sun_tok, axis=1, keepdims=True), 1e-9)
    return mean / max(float(np.linalg.norm(mean)), 1e-9), out[:, 3:].mean(axis=0), unit_tok


def token_spread_deg(unit_tokens: np.ndarray, direction: np.ndarray) -> tuple[float, float]:
    """(mean, standard deviation) of the per-token angular distance from the result (Fig. 4.13 analogue)."""
    e = angular_error_deg(unit_tokens, direction[None])
    return float(np.mean(e)), float(np.sqrt(np.mean(e ** 2)))


# ------------------------------------------------------------------------------------------ runners


class OnnxE2ENet:
    """ONNX Runtime session of an exported end-to-end model: ``predict(crops (T,3,S,S), posenc (T,W)) -> (T, 12)``."""

    def __init__(self, path: str | Path, threads: int = 0):
        from .inference import check_onnx_kind, model_card, onnx_session

        self.path = Path(path)
        self.session = onnx_session(self.path, threads)
        check_onnx_kind(self.session, self.path, "e2e")
        self.card = model_card(self.path)
        if self.card.get("kind") != "e2e":
            raise ModelError(f"{self.path}: its model card does not describe an end-to-end model "
                             f"(use --method four-stage for single-image networks)")
        self._setup_from_card()

    def _setup_from_card(self):
        c = self.card
        self.name = c.get("name", self.path.stem)
        self.input_size, self.width = int(c["input_size"]), int(c["width"])
        self.crops_per_frame, self.frames = int(c["crops_per_frame"]), int(c["frames"])
        self.posenc, self.alpha = c.get("posenc", "cyclic"), float(c.get("alpha", 1.0))
        self.work_width = int(c.get("work_width", WORK_WIDTH))
        self.codec = ParamCodec.from_dict(c["param_stats"])

    def predict(self, crops: np.ndarray, posenc: np.ndarray) -> np.ndarray:
        feed = {"crops": np.ascontiguousarray(crops[None], np.float32),
                "posenc": np.ascontiguousarray(posenc[None], np.float32)}
        return self.session.run(None, feed)[0][0].astype(np.float64)


def load_e2e_model(path: str | Path | None = None, threads: int = 0):
    from .inference import shipped_model

    path = path or shipped_model("e2e")
    if path is None:
        raise ModelError("--method e2e: no end-to-end model is shipped with this version; train one with "
                         "`sunlit train e2e` and pass --model RUN/model.onnx")
    if str(path).endswith(".pt"):
        raise ModelError(f"{path}: a training checkpoint needs torch (the sunlit[train] extra); pass the run's "
                         "model.onnx instead")
    return OnnxE2ENet(path, threads)


# ------------------------------------------------------------------------------------------ the estimator


MIRROR = np.diag([-1.0, 1.0, 1.0])  # a reflection across the x = 0 plane (camera: left-right; world: east-west)


def mirrored_view(frames, poses) -> tuple[list, list]:
    """The same footage seen in a mirror: every frame flipped left to right and every pose reflected (``M R M``
    with ``M`` = :data:`MIRROR`), so the mirrored world is one the camera could have filmed, with its sun at
    ``M @ sun``. A network's answer on it, reflected back, is a second opinion on the footage."""
    return ([np.ascontiguousarray(np.asarray(f)[:, ::-1]) for f in frames],
            [MIRROR @ np.asarray(R, dtype=np.float64) @ MIRROR for R in poses])


def estimate_sequence_e2e(footage, model, seed: int = 0, max_frames: int | None = None,
                          passes: int = 1, mirror: bool = True) -> SequenceResult:
    """``passes`` forward passes over up to ``max_frames`` (default: the model's trained frame count, at most
    16) frames spread over the footage, ``model.crops_per_frame`` fresh random crops of each per pass; the
    answer averages every pass's tokens (one pass is Sec. 4.2.2's estimate; more passes average out which
    crops were drawn). With ``mirror``, every pass also runs on the footage's :func:`mirrored_view` (fresh
    crops of the flipped frames) and its tokens, reflected back, join the average: a second opinion from the
    same footage (on the 680 pieces of validation footage the e2e network alone went from 31.5 / 40.8 to
    28.9 / 38.9 deg median / mean; four passes, with or without it, did not do better:
    docs/eval/e2e-mirror-validation/report.json)."""
    if passes < 1:
        raise InputError(f"--passes: must be >= 1, got {passes}")
    k = min(max_frames or model.frames, MAX_FRAMES)
    idx = frame_indices(len(footage.frames), k)
    rng = np.random.default_rng(seed)
    t_crops = t_net = 0.0
    outs, Rs, frame_of = [], [], []
    shown, poses = [footage.frames[i] for i in idx], [footage.poses[i] for i in idx]
    hfovs, names = [footage.hfovs[i] for i in idx], [footage.names[i] for i in idx]
    views = [(shown, poses, False)]
    if mirror:
        views.append((*mirrored_view(shown, poses), True))
    for _ in range(passes):
        for fr, po, mirrored in views:
            t0 = time.perf_counter()
            tok = tokens_for_frames(fr, po, hfovs, model.crops_per_frame, model.input_size, model.width, rng,
                                    model.posenc, model.alpha, names=names)
            t1 = time.perf_counter()
            out = model.predict(tok.crops, tok.posenc)
            t_net += time.perf_counter() - t1
            t_crops += t1 - t0
            if mirrored:  # a mirrored camera's sun, reflected back to this camera: R' M v = M R v (world M)
                out = out.copy()
                out[:, 0] = -out[:, 0]
            outs.append(out)
            Rs.append(np.stack([np.asarray(poses[j], dtype=np.float64) for j in tok.frame]))
            frame_of.append(tok.frame)
    t2 = time.perf_counter()
    sun, z, unit_tok = aggregate_tokens(np.concatenate(outs), np.concatenate(Rs))
    token_frame = np.concatenate(frame_of)
    frames = []
    for j, i in enumerate(idx):
        m = token_frame == j
        fw = unit_tok[m].mean(axis=0)
        fw /= max(float(np.linalg.norm(fw)), 1e-9)
        R = footage.poses[i]
        frames.append(FrameResult(footage.names[i], world_to_camera(fw, R), fw, world_to_camera(unit_tok[m], R),
                                  unit_tok[m], np.ones(int(m.sum()), bool)))
    el, az = elevation_azimuth(sun)
    spread, std = token_spread_deg(unit_tok, sun)
    return SequenceResult(sun, float(el), float(az), spread, frames, "e2e", model.name,
                          {"crops_s": t_crops, "network_s": t_net, "aggregation_s": time.perf_counter() - t2},
                          sky=sky_block(model.codec.decode(z)), params_normalised=z, token_std_deg=std)


def lm_params(sky: dict, sun_world) -> "LMParams":  # noqa: F821
    """:class:`estimator.core.sky.LMParams` from a ``sky`` block and a world sun vector."""
    from .sky import LMParams

    el, az = elevation_azimuth(sun_world)
    return LMParams(float(np.clip(el, -90, 90)), float(az) % 360.0, sky["turbidity"], tuple(sky["w_sun"]),
                    tuple(sky["w_sky"]), sky["beta"], sky["kappa"])
