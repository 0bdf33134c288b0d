"""The pure core of sunlit: geometry, the solar position, the sky models, colour, positional encoding, crops,
the camera pipeline and its configuration, both estimators' aggregation and their ONNX runners and model
cards, the physical cues and their fusion, and the world and lamp matching.

It imports neither torch nor bpy nor anything of datagen (tests/test_core_purity.py imports it with those
blocked), so the Blender add-on ships this folder whole. I/O, plots, training, evaluation and the CLI live
around it in :mod:`estimator`.
"""
