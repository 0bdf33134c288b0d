"""Configuration of ``sunlit render``: typed defaults, built-in presets, YAML over them.

Ranges are ``[low, high]`` pairs sampled uniformly. Angles are degrees; lengths metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from estimator import config as _cfg
from estimator.core.camera_pipeline import PipelineConfig
from estimator.core.errors import InputError

Range = tuple[float, float]
MAX_IMAGE_SIZE = 8192  # pixels on a side of a rendered view
MAX_PANORAMA_WIDTH = 16384  # an equirectangular render is W x W/2


@dataclass(frozen=True)
class SceneConfig:
    # mixed: 30 % primitive, 70 % realistic. varied: streets, rural roads, plazas, parking lots, forest edges
    # and primitives (scenes.VARIED_KINDS), never park or village, which the validation and test recipes keep
    # for themselves.
    kind: Literal["primitive", "realistic", "park", "village", "rural", "plaza", "lot", "forest_edge", "mixed",
                  "varied"] = "primitive"
    objects: tuple[int, int] = (4, 10)  # primitives per scene (primitive kind)
    texture_probability: float = 0.6  # chance that a material is a procedural texture, not a flat colour
    albedo_value: Range = (0.05, 0.85)  # range of albedo brightness (HSV value)
    # hsv: brightness as an sRGB HSV value per role (the first datasets); measured: each role's broadband
    # albedo drawn from measured ranges (asphalt 0.04 to 0.18, concrete 0.2 to 0.45, grass 0.12 to 0.26, ...)
    albedo_model: Literal["hsv", "measured"] = "hsv"
    user_meshes: str = ""  # folder of .obj/.glb/.ply meshes to scatter in (loaded with trimesh)
    user_mesh_count: tuple[int, int] = (0, 3)


@dataclass(frozen=True)
class SunConfig:
    elevation_deg: Range = (5.0, 85.0)
    # Real footage is rich in low suns: with this probability the elevation is drawn from low_elevation_deg
    # instead (e.g. 0.33 and [1, 15] for a third below 15 deg); 0 keeps the plain uniform range.
    low_probability: float = 0.0
    low_elevation_deg: Range = (1.0, 15.0)
    azimuth_deg: Range = (0.0, 360.0)
    angle_deg: Range = (0.5, 2.5)  # angular diameter of the lamp: soft shadows
    direct_to_diffuse: Range = (1.5, 6.0)  # horizontal direct irradiance / sky irradiance
    # with a cloud deck, the chance that the sun is behind it: direct_to_diffuse is then drawn from the range below
    behind_cloud_probability: float = 0.0
    behind_cloud_direct_to_diffuse: Range = (0.05, 0.8)


@dataclass(frozen=True)
class SkyConfig:
    # random: one of preetham, hosek_wilkie, lm per sample. multiple_scattering / single_scattering are
    # Blender's physically based skies, baked once per sample to an environment image.
    model: Literal["preetham", "hosek_wilkie", "lm", "multiple_scattering", "single_scattering", "random"] = "preetham"
    random_models: tuple[str, ...] = ("preetham", "hosek_wilkie", "lm")  # what "random" draws from, uniformly
    turbidity: Range = (2.0, 6.0)
    beta: Range = (50.0, 300.0)  # Lalonde-Matthews sun lobe, also drawn for the camera-visible sun
    kappa: Range = (0.01, 0.05)
    strength: float = 1.0  # multiplier on the sky; 0 gives sun-only lighting (label checks)
    sun_visible: bool = True  # the camera sees the sun as the LM lobe (lighting uses the lamp)
    cloud_probability: float = 0.0  # chance of a procedural cloud deck
    cloud_coverage: Range = (0.1, 0.6)
    cloud_scale: Range = (0.3, 2.0)
    cloud_brightness: Range = (0.7, 2.5)  # cloud radiance relative to the mean clear-sky radiance


@dataclass(frozen=True)
class CameraConfig:
    hfov_deg: Range = (50.0, 80.0)
    pitch_deg: Range = (-10.0, 10.0)
    roll_deg: Range = (-2.0, 2.0)
    height_m: Range = (1.4, 2.2)  # eye to car-roof height
    clearance_m: float = 0.0  # > 0: the camera stands at least this far from every object (0: as first drawn)
    sun_in_view_probability: float = 0.0  # sequences: chance that the path is turned to have the sun in view


@dataclass(frozen=True)
class ImageConfig:
    width: int = 288
    height: int = 288
    samples: int = 64
    denoise: bool = False  # off keeps image = albedo * shading exact; the preview adds sensor noise anyway
    light_bounces: int = 3
    filter_width_px: float = 0.01  # 0.01 keeps image = albedo * shading exact per pixel (no AA); 1.5 is Blender's
    normal: bool = True
    depth: bool = True
    world_map_resolution: int = 0  # Cycles' world importance map: 0 automatic, else N x N (256: much faster sync)
    # OpenImageDenoise: high is Blender's default (accurate prefilter); fast (fast prefilter and quality) costs
    # 28 % less per 384-px panorama at 8 samples here, frames within 38.5 dB PSNR of high's
    denoise_quality: Literal["high", "balanced", "fast"] = "high"


@dataclass(frozen=True)
class OutputConfig:
    kind: Literal["triplet", "sequence", "panorama"] = "triplet"
    frames: int = 8  # frames per sequence
    # any: random or static; continuous_pan: a 40-100 deg pan in even steps (what a handheld plate does)
    path: Literal["random", "driving", "pan", "continuous_pan", "orbit", "static", "any"] = "random"
    panorama_width: int = 512  # equirectangular renders are W x W/2


@dataclass(frozen=True)
class RenderConfig:
    scene: SceneConfig = field(default_factory=SceneConfig)
    sun: SunConfig = field(default_factory=SunConfig)
    sky: SkyConfig = field(default_factory=SkyConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    image: ImageConfig = field(default_factory=ImageConfig)
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    output: OutputConfig = field(default_factory=OutputConfig)

    def validate(self) -> "RenderConfig":
        for name, (lo, hi) in (("sun.elevation_deg", self.sun.elevation_deg), ("camera.hfov_deg", self.camera.hfov_deg),
                               ("sky.turbidity", self.sky.turbidity)):
            if lo > hi:
                raise InputError(f"config key '{name}': low {lo} is above high {hi}")
        if not (0 < self.sun.elevation_deg[0] and self.sun.elevation_deg[1] <= 90):
            raise InputError("config key 'sun.elevation_deg': must lie in (0, 90]")
        if not (1.7 <= self.sky.turbidity[0] and self.sky.turbidity[1] <= 10):
            raise InputError("config key 'sky.turbidity': must lie in [1.7, 10]")
        if self.image.width < 8 or self.image.height < 8 or self.image.samples < 1:
            raise InputError("config key 'image': width/height must be >= 8 and samples >= 1")
        for name, value, limit in (("image.samples", self.image.samples, 65536),
                                   ("image.light_bounces", self.image.light_bounces, 1024),  # Blender's own maximum
                                   ("output.frames", self.output.frames, 1024),
                                   ("scene.objects", self.scene.objects[1], 1000),
                                   ("scene.user_mesh_count", self.scene.user_mesh_count[1], 100)):
            if value > limit:
                raise InputError(f"config key '{name}': {value} is above the limit of {limit}")
        for key in ("width", "height"):
            if getattr(self.image, key) > MAX_IMAGE_SIZE:
                raise InputError(f"config key 'image.{key}': {getattr(self.image, key)} is above the limit of "
                                 f"{MAX_IMAGE_SIZE} pixels")
        if self.output.panorama_width > MAX_PANORAMA_WIDTH:
            raise InputError(f"config key 'output.panorama_width': {self.output.panorama_width} is above the limit "
                             f"of {MAX_PANORAMA_WIDTH} pixels")
        for name, (lo, hi) in (("sky.cloud_coverage", self.sky.cloud_coverage),
                               ("pipeline.vignette", self.pipeline.vignette), ("pipeline.bloom", self.pipeline.bloom)):
            if not 0.0 <= lo <= hi <= 1.0:
                raise InputError(f"config key '{name}': a fraction range within [0, 1], got [{lo:g}, {hi:g}]")
        if not self.sky.strength >= 0:
            raise InputError(f"config key 'sky.strength': must be >= 0, got {self.sky.strength:g}")
        if not 0.0 <= self.sun.low_probability <= 1.0 or not 0 < self.sun.low_elevation_deg[0] <= self.sun.low_elevation_deg[1] <= 90:
            raise InputError("config key 'sun.low_probability' / 'sun.low_elevation_deg': a probability in [0, 1] "
                             "and a range within (0, 90]")
        if self.output.frames < 1:
            raise InputError("config key 'output.frames': must be >= 1")
        if self.output.panorama_width % 2 or self.output.panorama_width < 16:
            raise InputError("config key 'output.panorama_width': must be even and >= 16")
        if self.scene.user_meshes and not Path(self.scene.user_meshes).is_dir():
            raise InputError(f"config key 'scene.user_meshes': {self.scene.user_meshes} is not a folder")
        bad_sky = set(self.sky.random_models) - {"preetham", "hosek_wilkie", "lm", "multiple_scattering", "single_scattering"}
        if bad_sky or not self.sky.random_models:
            raise InputError(f"config key 'sky.random_models': unknown or no sky models {sorted(bad_sky)}")
        if self.camera.clearance_m < 0:
            raise InputError("config key 'camera.clearance_m': must be >= 0")
        bad = set(self.pipeline.tone) - {"srgb", "filmic", "reinhard", "gamma", "log", "aces"}
        if bad:
            raise InputError(f"config key 'pipeline.tone': unknown tone curve(s) {sorted(bad)}")
        return self


from .preset_list import PRESET_DIR, preset_names  # noqa: E402  (light: `sunlit render`'s registration reads it)


def load_config(path: str | Path | None = None, preset: str | None = None) -> RenderConfig:
    """Resolve a render configuration: defaults, then the named preset, then the YAML file."""
    base = {}
    if preset:
        if preset not in preset_names():
            raise InputError(f"--preset: unknown preset {preset!r} (choose from {', '.join(preset_names())})")
        base = _cfg.read_yaml(PRESET_DIR / f"{preset}.yaml")
    return _cfg.load(RenderConfig, path, base).validate()
