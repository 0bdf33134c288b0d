"""Add-on preferences: model file and inference threads."""

import bpy
from bpy.props import IntProperty, StringProperty


class SunlitPreferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    model_path: StringProperty(name="Model", subtype="FILE_PATH",
                               description="ONNX model of the single-image network (empty: the bundled model)")
    threads: IntProperty(name="Inference threads", default=0, min=0, max=64, description="0: all cores")

    def draw(self, context):
        self.layout.prop(self, "model_path")
        self.layout.prop(self, "threads")


def get(context):
    addon = context.preferences.addons.get(__package__)
    return addon.preferences if addon else None
