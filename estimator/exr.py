"""Reading and writing linear float EXR images with the OpenEXR bindings. Row 0 is the top row.

Writes are atomic: the file is written beside its destination and renamed into place.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from .core.errors import InputError
from .outputs import final_mode


def write_exr(path: str | Path, image: np.ndarray) -> Path:
    """Write an (H, W), (H, W, 3) or (H, W, 4) float image as a float32 ZIP-compressed EXR."""
    import OpenEXR

    path = Path(path)
    img = np.ascontiguousarray(np.asarray(image, dtype=np.float32))
    if img.ndim == 2:
        channels = {"Y": img}
    elif img.ndim == 3 and img.shape[2] in (3, 4):
        channels = {"RGB" if img.shape[2] == 3 else "RGBA": img}
    else:
        raise InputError(f"write_exr: unsupported image shape {img.shape}")
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".exr", prefix=".tmp-", dir=path.parent)
    os.close(fd)
    try:
        with OpenEXR.File(header, channels) as f:
            f.write(tmp)
        os.chmod(tmp, final_mode(path))  # mkstemp made it 0600; a PNG or JSON beside it gets the umask's mode
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def read_exr(path: str | Path) -> np.ndarray:
    """Read a single-part EXR as float32 (H, W, C), C = 1, 3 or 4 (RGB(A) in that order when present)."""
    import OpenEXR

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such EXR file")
    try:
        with OpenEXR.File(str(path), separate_channels=True) as f:
            chans = {k: np.asarray(v.pixels, dtype=np.float32) for k, v in f.channels().items()}
    except Exception as exc:  # OpenEXR raises bare RuntimeErrors
        raise InputError(f"{path}: not a readable EXR ({exc})") from exc
    return _stack(chans, path)


def _stack(chans: dict[str, np.ndarray], path) -> np.ndarray:
    def last(name):
        return name.rsplit(".", 1)[-1]

    by_suffix = {last(k): v for k, v in chans.items()}
    for order in (["R", "G", "B", "A"], ["R", "G", "B"], ["X", "Y", "Z"], ["Y"], ["Z"], ["V"]):
        if all(c in by_suffix for c in order) and len(order) >= min(3, len(by_suffix)):
            return np.stack([by_suffix[c] for c in order], axis=-1)
    if len(chans) == 1:
        return next(iter(chans.values()))[..., None]
    raise InputError(f"{path}: unexpected EXR channels {sorted(chans)}")


def read_multilayer_exr(path: str | Path) -> dict[str, np.ndarray]:
    """Read a Blender multilayer EXR (one part per pass, channels ``ViewLayer.<Pass>.<C>``) into
    ``{pass name: float32 (H, W, C)}``, plus the header under the key ``"__header__"`` (not an array)."""
    import OpenEXR

    path = Path(path)
    passes: dict[str, dict[str, np.ndarray]] = {}
    header = {}
    try:
        with OpenEXR.File(str(path), separate_channels=True) as f:
            for part in f.parts:
                header.update({k: v for k, v in part.header.items() if isinstance(v, (str, int, float))})
                for name, ch in part.channels.items():
                    bits = name.split(".")
                    pass_name = bits[-2] if len(bits) >= 2 else "Combined"
                    passes.setdefault(pass_name, {})[name] = np.asarray(ch.pixels, dtype=np.float32)
    except Exception as exc:
        raise InputError(f"{path}: not a readable EXR ({exc})") from exc
    out = {name: _stack(chans, path) for name, chans in passes.items()}
    out["__header__"] = header  # type: ignore[assignment]
    return out
