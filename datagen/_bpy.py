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
    require_render_extra()
    try:
        import bpy  # noqa: PLC0415
    except ImportError as exc:
        raise SunlitError(
            "this command needs Blender's Python module: pip install 'sunlit[render]' (bpy 5.0.1, Python 3.11 "
            f"only, numpy<2); import failed with: {exc}"
        ) from exc
    return bpy


def require_render_extra() -> None:
    """A one-line error naming the extra when bpy or trimesh is not installed, before any work starts."""
    from importlib.util import find_spec

    missing = [m for m in ("bpy", "trimesh") if find_spec(m) is None]
    if missing:
        raise SunlitError(f"this needs {' and '.join(missing)}, which come with the sunlit[render] extra: "
                          "pip install 'sunlit[render]'")
