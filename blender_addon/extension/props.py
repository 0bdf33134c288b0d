"""Scene settings and results of the add-on (``scene.sunlit``; formats in docs/formats.md)."""

import bpy
from bpy.props import (
    BoolProperty,
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    StringProperty,
)

from .estimator.core.defaults import CROPS_PER_FRAME


class SunlitSceneProps(bpy.types.PropertyGroup):
    # source and sampling
    clip_name: StringProperty(name="Clip", description="Movie clip to estimate from (empty: the scene's active clip)")
    frame_count: IntProperty(name="Frames", default=8, min=1, max=256, description="Frames to sample from the clip")
    frame_start: IntProperty(name="Start", default=0, description="First frame to sample (0: the clip's first)")
    frame_end: IntProperty(name="End", default=0, description="Last frame to sample (0: the clip's last)")
    method: EnumProperty(name="Method", default="auto", items=[
        ("auto", "Auto", "The default that the shipped fusion card names (chosen on validation footage)"),
        ("fused", "Fused", "A network plus the physical cues (the visible sun, the glare, a fit of the sky's "
                           "gradient), with a confidence and an 'uncertain' warning"),
        ("four-stage", "Four-stage", "Crops, single-image network, spatial and temporal aggregation (Sec. 4.2.1)"),
        ("e2e", "End-to-end", "Transformer over 8 frames x 4 crops; also estimates the sky's turbidity (Sec. 4.2.2)")])
    crops: IntProperty(name="Crops per frame", default=CROPS_PER_FRAME, min=1, max=256)
    seed: IntProperty(name="Seed", default=0, min=0)
    # what to set
    sun_object: StringProperty(name="Sun lamp", description="Sun lamp to point (empty: create or reuse 'Sun')")
    world_mode: EnumProperty(name="World", default="KEEP", items=[
        ("KEEP", "Leave the world", "Do not touch the scene's world"),
        ("ALIGN", "Turn the HDRI", "Turn the world's environment image about the vertical (through its Mapping "
                                   "node, added if none) so that the image's own sun lands on the estimate; "
                                   "nothing else in the node tree changes"),
        ("NEW", "New Sunlit Sky", "Make a new world 'Sunlit Sky' (Blender's Preetham sky, as the estimator "
                                  "fits) for the estimated sun; the old world stays in the file")])
    match_lamp: BoolProperty(name="Match lamp strength", default=True,
                             description="Set the lamp's strength, colour and angular size from the estimate: "
                                         "the end-to-end sky where there is one, else a clear sky's sun-to-sky "
                                         "ratio at that elevation, in the units of the world's sky")
    turbidity: FloatProperty(name="Turbidity", default=3.0, min=1.7, max=10.0,
                             description="Sky turbidity for the Sunlit Sky and the lamp (the end-to-end method "
                                         "sets it from footage)")
    # where and when (optional): the solar position fixes the elevation, the footage gives the azimuth
    use_place_time: BoolProperty(name="Place and time", default=False,
                                 description="Take the sun's elevation from the place and time of the footage "
                                             "(solar position); the footage then gives its azimuth, i.e. the "
                                             "scene's north. Movie files fill these in where they record them")
    latitude: FloatProperty(name="Latitude", default=0.0, min=-90.0, max=90.0, precision=4,
                            description="Degrees, north positive")
    longitude: FloatProperty(name="Longitude", default=0.0, min=-180.0, max=180.0, precision=4,
                             description="Degrees, east positive")
    time_text: StringProperty(name="Time", default="",
                              description="ISO 8601 with its UTC offset, e.g. 2024-06-21T09:30:00+02:00")
    add_shadow_catcher: BoolProperty(name="Shadow catcher", default=False,
                                     description="Add a shadow-catcher ground plane to judge the match")
    # results
    sun_world: FloatVectorProperty(name="Sun direction", size=3, default=(0.0, 0.0, 1.0), subtype="DIRECTION")
    elevation_deg: FloatProperty(name="Elevation", default=0.0, precision=1)
    azimuth_deg: FloatProperty(name="Azimuth", default=0.0, precision=1)
    spread_deg: FloatProperty(name="Spread", default=0.0, precision=1,
                              description="Mean angle of the per-crop estimates from the result: lower is surer")
    confidence: FloatProperty(name="Confidence", default=-1.0, precision=2,
                              description="Fused: the probability that the sun lies within 15° of the estimate "
                                          "(-1: the method gives none)")
    uncertain: BoolProperty(name="Uncertain", default=False,
                            description="Fused: the cues disagree or none of them is informative")
    uncertain_reasons: StringProperty(name="Why uncertain", default="")
    cues_summary: StringProperty(name="Cues", default="", description="Which cues fired, and their weights")
    has_result: BoolProperty(default=False)
    static_camera: BoolProperty(name="Static camera", default=False)
    frames_used: IntProperty(name="Frames used", default=0)
    north_deg: FloatProperty(name="North", default=0.0, precision=1,
                             description="True north, clockwise from the scene's +Y (from place, time and footage)")
    solar_elevation_deg: FloatProperty(name="Solar elevation", default=0.0, precision=2)
    place_elevation_difference_deg: FloatProperty(name="Estimate - solar elevation", default=0.0, precision=1)
    has_placement: BoolProperty(default=False)
    hdri_elevation_difference_deg: FloatProperty(name="HDRI elevation difference", default=0.0, precision=1,
                                                 description="The turned HDRI's sun elevation minus the estimate's")
    status: StringProperty(name="Status", default="")
    pose_source: StringProperty(name="Pose source", default="",
                                description="Where the camera orientations came from (animated camera, camera "
                                            "solve, static camera) and how they were oriented")
    warning: StringProperty(name="Warning", default="", description="What the last result must be checked for")
    shadow_sigma_deg: FloatProperty(name="Shadow uncertainty", default=0.0, precision=1,
                                    description="The last Sun from Shadow result's angular standard deviation")
