"""Pack the Blender extension: add-on code, the pure estimator core (estimator/core, whole), the shipped
models, and wheels."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import zipfile
from importlib.metadata import version
from pathlib import Path

from estimator.core.errors import SunlitError

HERE = Path(__file__).parent
ESTIMATOR = HERE.parent / "estimator"
ADDON_ID = "sunlit"
WHEEL_PACKAGES = ("onnxruntime", "scikit-learn", "scipy", "joblib", "threadpoolctl", "imageio-ffmpeg")
PLATFORM_TAGS = {
    "linux-x64": ["manylinux_2_28_x86_64", "manylinux_2_27_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64"],
    "windows-x64": ["win_amd64"],
    "macos-arm64": ["macosx_14_0_arm64", "macosx_13_0_arm64", "macosx_12_0_arm64", "macosx_11_0_arm64"],
    "macos-x64": ["macosx_13_0_x86_64", "macosx_12_0_x86_64", "macosx_10_15_x86_64", "macosx_10_9_x86_64"],
}


def _manifest(wheels: list[str], platforms: list[str]) -> str:
    lines = [
        'schema_version = "1.0.0"',
        f'id = "{ADDON_ID}"',
        f'version = "{version("sunlit").split("+")[0]}"',
        'name = "Sunlit"',
        'tagline = "Estimate the sun from footage and light the scene to match"',
        'maintainer = "The sunlit developers"',
        'type = "add-on"',
        'tags = ["Lighting", "Tracking", "Camera"]',
        'blender_version_min = "4.2.0"',
        'license = ["SPDX:MIT"]',
    ]
    if wheels:
        lines.append("platforms = [" + ", ".join(f'"{p}"' for p in platforms) + "]")
        lines.append("wheels = [")
        lines += [f'  "./wheels/{w}",' for w in wheels]
        lines.append("]")
    lines += ["", "[permissions]", 'files = "Read footage frames and write sky images"']
    return "\n".join(lines) + "\n"


WHEEL_CACHE = HERE.parent / "build" / "wheel-cache"  # fetched once, reused by later builds and the tests


def download_wheels(dest: Path, pythons, platforms, cache: Path | None = None) -> list[str]:
    """Binary wheels of WHEEL_PACKAGES (the versions installed here) for each Python and platform, copied
    into ``dest``. They are fetched once into ``cache`` (default build/wheel-cache, or $SUNLIT_WHEEL_CACHE),
    one folder per Python, platform and package version, and taken from there afterwards."""
    import shutil

    cache = Path(cache or os.environ.get("SUNLIT_WHEEL_CACHE") or WHEEL_CACHE)
    names: set[str] = set()
    for py in pythons:
        for plat in platforms:
            tags = sum((["--platform", t] for t in PLATFORM_TAGS[plat]), [])
            for pkg in WHEEL_PACKAGES:
                here = py == f"{sys.version_info.major}.{sys.version_info.minor}"
                spec = f"{pkg}=={version(pkg)}" if here else pkg
                slot = cache / f"{py}-{plat}" / (spec.replace("==", "-") if here else f"{pkg}-latest")
                got = sorted(slot.glob("*.whl")) if slot.is_dir() else []
                if not got:
                    slot.mkdir(parents=True, exist_ok=True)
                    cmd = [sys.executable, "-m", "pip", "download", "--quiet", "--only-binary=:all:", "--no-deps",
                           "--python-version", py, "--implementation", "cp", *tags, "-d", str(slot), spec]
                    r = subprocess.run(cmd, capture_output=True, text=True)
                    got = sorted(slot.glob("*.whl"))
                    if r.returncode != 0 or not got:
                        raise SunlitError(f"could not download a wheel of {spec} for Python {py} on {plat}: "
                                          f"{r.stderr.strip().splitlines()[-1] if r.stderr.strip() else r.returncode}")
                for w in got:
                    if not (dest / w.name).exists():
                        shutil.copy2(w, dest / w.name)
                    names.add(w.name)
    return sorted(names)


def build_extension(out_dir, pythons=("3.11", "3.13"), platforms=("linux-x64",), wheels: bool = True) -> Path:
    """Write the extension zip into the folder ``out_dir`` (named by the add-on and the version), or to
    ``out_dir`` itself where it ends in ``.zip``; returns its path."""
    model = ESTIMATOR / "assets" / "sunnet-compact.onnx"
    if not model.is_file():
        raise SunlitError(f"the shipped model {model} is missing; train it first (see README)")
    out = Path(out_dir)
    if out.suffix.lower() == ".zip":  # the zip's own path
        out_dir, target = out.parent, out
    else:
        out_dir, target = out, out / f"{ADDON_ID}-{version('sunlit').split('+')[0]}.zip"
    if target.is_dir():
        raise SunlitError(f"--out {out}: {target} is a folder")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        hint = "" if out.suffix.lower() == ".zip" else " (give a folder, or the zip's path ending in .zip)"
        raise SunlitError(f"--out {out}: {out_dir} or a folder above it is a file, not a folder"
                          f"{hint}") from None
    with tempfile.TemporaryDirectory() as tmp:
        wheel_dir = Path(tmp) / "wheels"
        wheel_dir.mkdir()
        wheel_names = download_wheels(wheel_dir, pythons, platforms) if wheels else []
        fd, part = tempfile.mkstemp(prefix=".tmp-", suffix=".zip", dir=out_dir)
        os.close(fd)
        try:
            with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
                z.writestr("blender_manifest.toml", _manifest(wheel_names, list(platforms)))
                for f in sorted((HERE / "extension").glob("*.py")):
                    z.write(f, f.name)
                z.writestr("estimator/__init__.py", '"""The pure estimator core (estimator.core), as shipped in the add-on."""\n')
                for f in sorted((ESTIMATOR / "core").glob("*.py")):  # the pure core, whole
                    z.write(f, f"estimator/core/{f.name}")
                for f in sorted((ESTIMATOR / "assets").iterdir()):
                    z.write(f, f"estimator/assets/{f.name}")
                for w in wheel_names:
                    z.write(wheel_dir / w, f"wheels/{w}", compress_type=zipfile.ZIP_STORED)
            os.chmod(part, 0o644)
            os.replace(part, target)
        finally:
            if os.path.exists(part):
                os.unlink(part)
    return target
