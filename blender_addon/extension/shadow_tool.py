"""*Sun from Shadow*: the sun from a vertical object's foot, its top and its shadow's tip on the current frame.

``bpy.ops.sunlit.sun_from_shadow(base=(x, y), top=(x, y), tip=(x, y))`` takes the three points in the clip's
pixels of the current frame (origin top-left, x right, y down) and runs at once, for scripts. Invoked from
the Movie Clip Editor or a 3D Viewport looking through the scene camera without them, it is a click tool:
click the base, the top and the tip (the points and the shadow line are drawn), right-click undoes a point,
Esc cancels. The geometry is :mod:`estimator.core.shadow`; the pose comes from the same sources as *Estimate
Sun from Footage* (:func:`.frames.frame_poses`), and the scene is set by :func:`.apply.apply_result`.
"""

import math
from types import SimpleNamespace

import bpy
import numpy as np
from bpy.props import FloatProperty, FloatVectorProperty, IntProperty, StringProperty

from . import apply, frames
from .estimator.core.errors import SunlitError
from .estimator.core.fusion import CONFIDENCE_RADIUS_DEG
from .estimator.core.shadow import DEFAULT_CLICK_PX, MAX_CLICK_PX, ShadowClicks, sun_from_shadow

STEPS = ("base (the foot of a vertical object, on the ground)", "top (of the same object)",
         "tip (the far end of its shadow on the ground)")


def within_probability(sigma_deg: float, radius_deg: float = CONFIDENCE_RADIUS_DEG) -> float:
    """The probability that an isotropic 2-D angular error of per-axis ``sigma_deg`` stays within ``radius_deg``
    (the meaning of the fused estimate's confidence)."""
    return float(1.0 - math.exp(-(radius_deg**2) / (2.0 * max(sigma_deg, 1e-6) ** 2)))


def shadow_estimate(context, props, clip, frame: int, base, top, tip, click_px: float = DEFAULT_CLICK_PX):
    """(ShadowSun, pose source, static) for clicks on scene frame ``frame`` of ``clip``. The ground plane must
    be known: an unoriented solve is refused (estimator.core.horizon.world_is_unoriented, judged on this
    frame's camera and sky); a static clip without a scene camera is taken to be level, or tilted as little as
    its sky requires (estimator.core.fusion.assumed_level_pose, as the estimate reads it), and says so."""
    from .estimator.core.fusion import assumed_level_pose
    from .estimator.core.horizon import world_is_unoriented

    poses, static, source = frames.frame_poses(context, clip, [frame])
    if static and context.scene.camera is None:
        hfov = frames.clip_hfov_deg(clip, context.scene)
        plate = SimpleNamespace(frames=[frames.read_frame(clip, frame, 160)], hfovs=[hfov])
        poses = [assumed_level_pose(plate)]
        source = "no scene camera: the camera is taken as level, or tilted as little as its sky requires"
    elif not static:
        verdict, why = world_is_unoriented(poses)
        if verdict is None:  # a camera leaning far: its sky decides
            verdict, why = world_is_unoriented(poses, [frames.read_frame(clip, frame, 160)],
                                               [frames.clip_hfov_deg(clip, context.scene)])
        if verdict:
            raise SunlitError(f"Sun from Shadow needs the ground plane, and this camera solve is not oriented "
                              f"({why}): Set Floor in the Movie Clip Editor (Solve > Orientation) first")
    hfov = frames.clip_hfov_deg(clip, context.scene)
    w, h = clip.size
    if w == 0 or h == 0:
        raise SunlitError(f"the clip '{clip.name}' has no pixels (is its file missing?)")
    name = frames.frame_name(clip, frame)
    sun = sun_from_shadow(poses[0], ShadowClicks(tuple(base), tuple(top), tuple(tip), (w, h), hfov, name),
                          click_px)
    return sun, source, static


def apply_shadow(context, props, sun, source: str, static: bool) -> None:
    from .estimator.core.cues import Cue

    conf = within_probability(sun.sigma_deg)
    cue = Cue("shadow", True, sun.sun_world, sun.sigma_deg, {}, None, 1.0)
    result = SimpleNamespace(sun_world=np.asarray(sun.sun_world), elevation_deg=sun.elevation_deg,
                             azimuth_deg=sun.azimuth_deg, spread_deg=sun.sigma_deg, frames=[sun.frame],
                             method="shadow", confidence=conf, uncertain=False, uncertain_reasons=[], cues=[cue],
                             sky=None, pose_source=source)
    head = (f"from a shadow on {sun.frame}: elevation {sun.elevation_deg:.1f}° ± {sun.elevation_sigma_deg:.1f}°, "
            f"azimuth {sun.azimuth_deg:.1f}° ± {sun.azimuth_sigma_deg:.1f}°")
    apply.apply_result(context.scene, props, result, static, headline=head)
    props.shadow_sigma_deg = float(sun.sigma_deg)


# -- where a click lands, in the clip's pixels (origin top-left, y down) ------------------------------------
def clip_editor_pixel(region, clip, mx: float, my: float):
    """A Movie Clip Editor region's mouse position as clip pixels: the frame's corners through View2D (whose
    view units are the frame's width and height)."""
    w, h = clip.size
    x0, y0 = region.view2d.view_to_region(0.0, 0.0, clip=False)
    x1, y1 = region.view2d.view_to_region(1.0, 1.0, clip=False)
    if x1 == x0 or y1 == y0:
        return None
    u, v = (mx - x0) / (x1 - x0), (my - y0) / (y1 - y0)
    return (u * w, (1.0 - v) * h)


def clip_editor_region(region, clip, px):
    w, h = clip.size
    x0, y0 = region.view2d.view_to_region(0.0, 0.0, clip=False)
    x1, y1 = region.view2d.view_to_region(1.0, 1.0, clip=False)
    return (x0 + px[0] / w * (x1 - x0), y0 + (1.0 - px[1] / h) * (y1 - y0))


def camera_view_pixel(context, region, rv3d, clip, mx: float, my: float):
    """A 3D Viewport mouse position (looking through the scene camera) as clip pixels."""
    from bpy_extras.object_utils import world_to_camera_view
    from bpy_extras.view3d_utils import region_2d_to_origin_3d, region_2d_to_vector_3d

    cam = context.scene.camera
    d = region_2d_to_vector_3d(region, rv3d, (mx, my))
    o = region_2d_to_origin_3d(region, rv3d, (mx, my))
    p = world_to_camera_view(context.scene, cam, o + d * 10.0)
    w, h = clip.size
    return (p.x * w, (1.0 - p.y) * h)


def camera_view_region(context, region, rv3d, clip, px):
    from bpy_extras.view3d_utils import location_3d_to_region_2d

    cam = context.scene.camera
    w, h = clip.size
    frame = cam.data.view_frame(scene=context.scene)  # camera-space corners: (+,+), (+,-), (-,-), (-,+)
    tr, br, bl = (cam.matrix_world @ v for v in frame[:3])
    u, v = px[0] / w, 1.0 - px[1] / h
    p = bl + (br - bl) * u + (tr - br) * v
    q = location_3d_to_region_2d(region, rv3d, p)
    return (q.x, q.y) if q is not None else None


class SUNLIT_OT_sun_from_shadow(bpy.types.Operator):
    """Set the sun from a vertical object's foot, its top and the tip of its shadow on the current frame"""

    bl_idname = "sunlit.sun_from_shadow"
    bl_label = "Sun from Shadow"
    bl_options = {"REGISTER", "UNDO"}

    base: FloatVectorProperty(name="Base", size=2, options={"SKIP_SAVE"},
                              description="The object's foot on the ground, in the clip's pixels (origin top-left, "
                                          "y down)")
    top: FloatVectorProperty(name="Top", size=2, options={"SKIP_SAVE"}, description="The object's top, in pixels")
    tip: FloatVectorProperty(name="Tip", size=2, options={"SKIP_SAVE"},
                             description="The tip of its shadow on the ground, in pixels")
    frame: IntProperty(name="Frame", default=0, options={"SKIP_SAVE"},
                       description="Scene frame the points are on (0: the current frame)")
    clip: StringProperty(name="Clip", default="", options={"SKIP_SAVE", "HIDDEN"},
                         description="Movie clip (default: the panel's clip or the scene's active clip)")
    click_px: FloatProperty(name="Click precision", default=DEFAULT_CLICK_PX, min=0.0, max=MAX_CLICK_PX,
                            description="One standard deviation of each clicked coordinate, in pixels")

    def _fail(self, msg):
        self.report({"ERROR"}, msg)
        return {"CANCELLED"}

    def execute(self, context):
        if not all(self.properties.is_property_set(k) for k in ("base", "top", "tip")):
            return self._fail("Sun from Shadow: give base, top and tip (clip pixels), or run it from the Movie "
                              "Clip Editor or the camera view to click them")
        props = context.scene.sunlit
        try:
            clip = frames.resolve_clip(context, self.clip or props.clip_name)
            frame = self.frame or context.scene.frame_current
            sun, source, static = shadow_estimate(context, props, clip, frame, self.base, self.top, self.tip,
                                                  self.click_px)
            apply_shadow(context, props, sun, source, static)
        except (SunlitError, ValueError) as exc:
            return self._fail(str(exc))
        except Exception as exc:  # never let a failure escape into Blender
            return self._fail(f"Sun from Shadow failed: {type(exc).__name__}: {exc}")
        self.report({"INFO"}, f"Sun: {props.status}")
        return {"FINISHED"}

    # -- the click tool ---------------------------------------------------------------------------------
    def invoke(self, context, event):
        if all(self.properties.is_property_set(k) for k in ("base", "top", "tip")):
            return self.execute(context)
        area = context.area
        in_camera = (area is not None and area.type == "VIEW_3D" and context.space_data.region_3d.view_perspective
                     == "CAMERA" and context.scene.camera is not None)
        if area is None or not (area.type == "CLIP_EDITOR" or in_camera):
            return self._fail("Sun from Shadow: click the points in the Movie Clip Editor or in the 3D Viewport's "
                              "camera view (Numpad 0), or give base, top and tip")
        try:
            self._clip = frames.resolve_clip(context, self.clip or context.scene.sunlit.clip_name)
        except SunlitError as exc:
            return self._fail(str(exc))
        self._points = []
        self._kind = area.type
        self._area = area
        # the panel's button runs in the sidebar: clicks and drawing belong to the area's main region
        self._region = next(r for r in area.regions if r.type == "WINDOW")
        space = type(context.space_data)
        self._space = space
        self._space_data = context.space_data
        self._handle = space.draw_handler_add(self._draw, (context,), "WINDOW", "POST_PIXEL")
        self._prompt(context)
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def _prompt(self, context, note: str = ""):
        n = len(self._points)
        self._area.header_text_set(f"Sun from Shadow: click the {STEPS[n]}; right-click undoes a point, Esc "
                                   f"cancels" + (f" ({note})" if note else ""))

    def _to_pixel(self, context, mx, my):
        if self._kind == "CLIP_EDITOR":
            return clip_editor_pixel(self._region, self._clip, mx, my)
        return camera_view_pixel(context, self._region, self._space_data.region_3d, self._clip, mx, my)

    def _to_region(self, context, px):
        if self._kind == "CLIP_EDITOR":
            return clip_editor_region(self._region, self._clip, px)
        return camera_view_region(context, self._region, self._space_data.region_3d, self._clip, px)

    def _draw(self, context):
        import gpu
        from gpu_extras.batch import batch_for_shader

        try:
            pts = [self._to_region(context, p) for p in self._points]
        except Exception:
            return
        pts = [p for p in pts if p is not None]
        if not pts:
            return
        shader = gpu.shader.from_builtin("UNIFORM_COLOR")
        gpu.state.point_size_set(8.0)
        gpu.state.line_width_set(2.0)
        colours = ((1.0, 0.2, 0.2, 1.0), (0.2, 1.0, 0.3, 1.0), (0.2, 0.8, 1.0, 1.0))
        for p, c in zip(pts, colours):
            shader.uniform_float("color", c)
            batch_for_shader(shader, "POINTS", {"pos": [p]}).draw(shader)
        shader.uniform_float("color", (1.0, 0.85, 0.2, 1.0))
        if len(pts) >= 2:
            batch_for_shader(shader, "LINES", {"pos": [pts[0], pts[1]]}).draw(shader)  # the object
        if len(pts) >= 3:
            batch_for_shader(shader, "LINES", {"pos": [pts[0], pts[2], pts[1], pts[2]]}).draw(shader)  # shadow, ray
        gpu.state.point_size_set(1.0)
        gpu.state.line_width_set(1.0)

    def _end(self, context):
        if getattr(self, "_handle", None) is not None:
            self._space.draw_handler_remove(self._handle, "WINDOW")
            self._handle = None
        area = getattr(self, "_area", None)
        if area is not None:
            area.header_text_set(None)
            area.tag_redraw()

    def modal(self, context, event):
        self._area.tag_redraw()
        if event.type == "ESC":
            self._end(context)
            self.report({"INFO"}, "Sun from Shadow cancelled; the scene is unchanged")
            return {"CANCELLED"}
        if event.type == "RIGHTMOUSE" and event.value == "PRESS":
            if self._points:
                self._points.pop()
                self._prompt(context)
            return {"RUNNING_MODAL"}
        if event.type == "LEFTMOUSE" and event.value == "PRESS":
            r = self._region
            mx, my = event.mouse_x - r.x, event.mouse_y - r.y
            if not (0 <= mx < r.width and 0 <= my < r.height):
                return {"PASS_THROUGH"}  # a click on the sidebar, the header or another editor
            if self._kind == "VIEW_3D" and self._space_data.region_3d.view_perspective != "CAMERA":
                self._prompt(context, "look through the camera again (Numpad 0): clicks count only there")
                return {"RUNNING_MODAL"}
            px = self._to_pixel(context, mx, my)
            w, h = self._clip.size
            if px is None or not (0 <= px[0] <= w and 0 <= px[1] <= h):
                self._prompt(context, "that click lies outside the frame")
                return {"RUNNING_MODAL"}
            self._points.append(px)
            if len(self._points) < 3:
                self._prompt(context)
                return {"RUNNING_MODAL"}
            self._end(context)
            self.base, self.top, self.tip = self._points
            return self.execute(context)
        if event.type in {"MIDDLEMOUSE", "WHEELUPMOUSE", "WHEELDOWNMOUSE", "TRACKPADPAN", "TRACKPADZOOM"}:
            return {"PASS_THROUGH"}  # pan and zoom the view while clicking
        return {"RUNNING_MODAL"}

    def cancel(self, context):
        self._end(context)
