"""Sunlit for Blender: "Estimate Sun from Footage" sets the scene's sun lamp (and optionally the sky and a
shadow catcher) from a movie clip, with the project's estimators (the networks on ONNX Runtime, fused with the
physical cues by default) and their confidence in words."""

import bpy

from . import operators, prefs, props, shadow_tool, ui

classes = (props.SunlitSceneProps, prefs.SunlitPreferences, operators.SUNLIT_OT_estimate_sun,
           shadow_tool.SUNLIT_OT_sun_from_shadow, ui.SUNLIT_PT_clip, ui.SUNLIT_PT_view3d)
_register, _unregister = bpy.utils.register_classes_factory(classes)


def register():
    _register()
    bpy.types.Scene.sunlit = bpy.props.PointerProperty(type=props.SunlitSceneProps)


def unregister():
    operators.cancel_running()
    del bpy.types.Scene.sunlit
    _unregister()
