"""Shared test set-up: Blender's user folders go to a temporary directory before bpy is imported."""

import os
import tempfile

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the CLI does (estimator/cli.py)
os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="sunlit-test-blender-"))
os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402


@pytest.fixture
def bpy_scene():
    """A factory-empty Blender scene (tier-2 tests use the real pip ``bpy`` module)."""
    from datagen import blender_scene

    return blender_scene.reset_scene()
