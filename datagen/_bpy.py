"""The one place that imports Blender's ``bpy`` module, with a message saying how to get it."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

from estimator.core.errors import SunlitError


def import_bpy():
    """Import and return ``bpy``. Points Blender's user folders at a temporary directory unless the caller
    already set ``BLENDER_USER_RESOURCES`` (bpy would otherwise write under ~/.config/blender)."""
    if "BLENDER_USER_RESOURCES" not in os.environ:
        os.environ["BLENDER_USER_RESOURCES"] = tmp = tempfile.mkdtemp(prefix="sunlit-blender-")
        atexit.register(shutil.rmtree, tmp, True)
    try:
        import bpy  # noqa: PLC0415
    except ImportError as exc:
        raise SunlitError(
            "this command needs Blender's Python module: pip install bpy==5.0.1 (Python 3.11 only, numpy<2); "
            f"import failed with: {exc}"
        ) from exc
    return bpy
