"""The structure the project promises: the pure core imports without torch, bpy, datagen or PIL (so the
Blender add-on can ship it whole), and no import in estimator/ points into datagen or the add-on."""

import ast
import pkgutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

BLOCKED = ("torch", "torchvision", "bpy", "datagen", "blender_addon", "PIL", "trimesh", "ray")


def test_the_core_imports_with_torch_bpy_datagen_and_pil_blocked():
    import estimator.core

    modules = sorted(m.name for m in pkgutil.iter_modules(estimator.core.__path__))
    assert {"geometry", "sky", "fusion", "inference", "camera_pipeline", "world", "video"} <= set(modules)
    code = f"""
import importlib, importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {BLOCKED!r}:
            raise ImportError("blocked: " + name)
sys.meta_path.insert(0, Block())
for m in {modules!r}:
    importlib.import_module("estimator.core." + m)
from estimator.core.fusion import plan_method
from estimator.core.inference import load_model, shipped_model
load_model(None)  # the shipped ONNX network runs without torch
print("ok", len(sys.modules))
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0 and r.stdout.startswith("ok"), r.stderr[-2000:]


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module)
    return out


def test_no_arrow_from_estimator_into_datagen_or_the_addon():
    bad = {str(p.relative_to(ROOT)): sorted(m for m in _imports(p) if m.split(".")[0] in ("datagen", "blender_addon"))
           for p in (ROOT / "estimator").rglob("*.py")}
    assert not {k: v for k, v in bad.items() if v}


def test_the_core_imports_nothing_of_the_rest_of_estimator():
    for p in (ROOT / "estimator" / "core").glob("*.py"):
        tree = ast.parse(p.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                assert node.level <= 1, f"{p.name}: reaches out of the core ({'.' * node.level}{node.module})"
                assert not (node.level == 0 and (node.module or "").startswith("estimator")), p.name
