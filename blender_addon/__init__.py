"""The Blender add-on "Sunlit": estimate the sun from footage and set the scene's sun lamp and sky.

``extension/`` holds the add-on itself (the only bpy code here); :mod:`blender_addon.build` packs it with the
pure estimator core, the shipped ONNX model and the wheels it needs into one installable extension zip.
"""
