"""The "Sunlit" N-panel in the Movie Clip Editor and the 3D Viewport."""

import bpy


def draw_panel(layout, context):
    props = context.scene.sunlit
    col = layout.column(align=True)
    col.prop_search(props, "clip_name", bpy.data, "movieclips", text="Clip")
    if not props.clip_name:
        clip = context.scene.active_clip
        col.label(text=f"Active clip: {clip.name if clip else 'none'}", icon="SEQUENCE")
    row = col.row(align=True)
    row.prop(props, "frame_count")
    row = col.row(align=True)
    row.prop(props, "frame_start")
    row.prop(props, "frame_end")
    col = layout.column(align=True)
    col.prop(props, "method")
    col.prop(props, "crops")
    col = layout.column(align=True)
    col.prop_search(props, "sun_object", bpy.data, "objects", text="Sun lamp")
    col.prop(props, "world_mode")
    col.prop(props, "match_lamp")
    if props.world_mode == "NEW" or props.match_lamp:
        col.prop(props, "turbidity")
    col.prop(props, "use_place_time")
    if props.use_place_time:
        box = col.box()
        box.prop(props, "latitude")
        box.prop(props, "longitude")
        box.prop(props, "time_text")
    col.prop(props, "add_shadow_catcher")
    if props.add_shadow_catcher and context.scene.render.engine != "CYCLES":
        col.label(text="The shadow catcher needs Cycles:", icon="ERROR")
        col.label(text="switch Render Engine to Cycles to judge the shadows,")
        col.label(text="or judge them on a ground plane of the plate's colour")
    layout.operator("sunlit.estimate_sun", icon="LIGHT_SUN")
    layout.operator("sunlit.sun_from_shadow", icon="MOD_SHRINKWRAP",
                    text="Sun from Shadow" + (" (recommended: the estimate is uncertain)"
                                              if props.has_result and props.uncertain else ""))
    if props.has_result:
        box = layout.box()
        box.label(text=f"Elevation {props.elevation_deg:.1f}°   Azimuth {props.azimuth_deg:.1f}°")
        if props.confidence >= 0:
            words = "sure" if props.confidence >= 0.8 else "fairly sure" if props.confidence >= 0.5 else "unsure"
            box.label(text=f"Confidence {props.confidence:.2f} ({words})",
                      icon="ERROR" if props.uncertain else "CHECKMARK")
            if props.cues_summary.startswith("shadow"):
                box.label(text=f"From a shadow: ± {props.shadow_sigma_deg:.1f}° (from the click precision)")
            if props.uncertain:
                for reason in props.uncertain_reasons.split("; "):
                    box.label(text=f"Uncertain: {reason}")
                box.label(text="Check the shadows against the plate before relying on it")
            if props.cues_summary:
                box.label(text=f"Cues (weight): {props.cues_summary}")
        else:
            conf = "confident" if props.spread_deg < 20 else "uncertain" if props.spread_deg < 40 else "a guess"
            box.label(text=f"Spread {props.spread_deg:.1f}° ({conf})")
        if props.has_placement:
            box.label(text=f"Solar elevation {props.solar_elevation_deg:.1f}° (footage said "
                           f"{props.solar_elevation_deg + props.place_elevation_difference_deg:.1f}°)")
            box.label(text=f"North: {props.north_deg:.1f}° clockwise from the scene's +Y")
        if props.warning:
            for w in props.warning.split("; "):
                box.label(text=w, icon="ERROR")
        if props.pose_source:
            box.label(text=f"Poses: {props.pose_source}", icon="INFO")
        elif props.static_camera:
            box.label(text="Static camera: world = scene camera orientation", icon="INFO")
    if props.status:
        layout.label(text=props.status)


class _SunlitPanel:
    bl_label = "Sunlit"
    bl_region_type = "UI"
    bl_category = "Sunlit"

    def draw(self, context):
        draw_panel(self.layout, context)


class SUNLIT_PT_clip(_SunlitPanel, bpy.types.Panel):
    bl_idname = "SUNLIT_PT_clip"
    bl_space_type = "CLIP_EDITOR"


class SUNLIT_PT_view3d(_SunlitPanel, bpy.types.Panel):
    bl_idname = "SUNLIT_PT_view3d"
    bl_space_type = "VIEW_3D"
