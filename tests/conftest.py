"""Shared test set-up: Blender's user folders go to a temporary directory before bpy is imported."""

import atexit
import os
import shutil
import tempfile

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the CLI does (estimator/cli.py)
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as the CLI does: spinning OpenMP threads starve the others
if "BLENDER_USER_RESOURCES" not in os.environ:
    os.environ["BLENDER_USER_RESOURCES"] = _blender_tmp = tempfile.mkdtemp(prefix="sunlit-test-blender-")
    atexit.register(shutil.rmtree, _blender_tmp, True)
os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402


@pytest.fixture
def bpy_scene():
    """A factory-empty Blender scene (tier-2 tests use the real pip ``bpy`` module)."""
    from datagen import blender_scene

    return blender_scene.reset_scene()
