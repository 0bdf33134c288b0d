"""The dataset layout as code: what ``sunlit render`` writes and what the trainers, the evaluations, the
intrinsic experiment and ``sunlit render --check`` read (the format is described in docs/formats.md).

A dataset folder holds ``dataset.yaml`` and one folder per sample, named ``<prefix>_<index:06d>``:

- ``triplet_NNNNNN/``: the views ``ref``, ``same_albedo``, ``same_shading``, each with its passes and a
  ``meta.json``, and ``triplet.json``;
- ``seq_NNNNNN/``: ``poses.json`` (hfov, the frames' images and rotations, the sun, the path) and one
  ``frame_KK/`` per frame with its ``meta.json``;
- ``pano_NNNNNN/``: ``image.exr`` (equirectangular, linear), ``image.png`` and ``meta.json``.

Render timings sit in ``timings.json`` beside each ``meta.json``, so that one seed gives the same metadata
bytes on every run and device.
"""

from __future__ import annotations

import json
from pathlib import Path

from .core.errors import InputError

SAMPLE_PREFIX = {"triplet": "triplet", "sequence": "seq", "panorama": "pano"}
TRIPLET_VIEWS = ("ref", "same_albedo", "same_shading")
DATASET_FILE = "dataset.yaml"


def sample_name(kind: str, index: int) -> str:
    return f"{SAMPLE_PREFIX[kind]}_{index:06d}"


def sample_index(folder: Path) -> int:
    """The index in a sample folder's name (``pano_000042`` -> 42)."""
    return int(Path(folder).name.rsplit("_", 1)[1])


def read_json(path: Path) -> dict:
    try:
        return json.loads(Path(path).read_text())
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: unreadable JSON ({exc})") from exc


def write_json(path: Path, data) -> None:
    Path(path).write_text(json.dumps(data, indent=2))


def require_dataset(folder, flag: str = "--data") -> Path:
    d = Path(folder)
    if not (d / DATASET_FILE).is_file():
        raise InputError(f"{flag}: {d} is not a sunlit dataset (no {DATASET_FILE})")
    return d


def panoramas(folder, every: int = 1) -> list[Path]:
    """Complete panorama samples (with meta.json and image.exr), every ``every``-th by index."""
    d = Path(folder)
    return sorted(p for p in d.iterdir() if p.name.startswith(SAMPLE_PREFIX["panorama"] + "_")
                  and (p / "meta.json").is_file() and (p / "image.exr").is_file() and sample_index(p) % every == 0)


def sequences(folder) -> list[Path]:
    """Complete sequence samples (with poses.json)."""
    d = Path(folder)
    return sorted(p for p in d.iterdir() if p.is_dir() and (p / "poses.json").is_file())


def triplets(folder) -> list[Path]:
    """Complete triplet samples (with the reference view's meta.json)."""
    d = Path(folder)
    return sorted(p for p in d.iterdir() if p.name.startswith(SAMPLE_PREFIX["triplet"] + "_")
                  and (p / TRIPLET_VIEWS[0] / "meta.json").is_file())


def read_meta(view: Path) -> dict:
    """A view's ``meta.json`` (``view`` is its folder, or a file inside it such as a frame's image)."""
    view = Path(view)
    return read_json((view if view.is_dir() else view.parent) / "meta.json")


def read_poses(seq: Path) -> dict:
    return read_json(Path(seq) / "poses.json")


def sequence_frames(seq: Path) -> list[tuple[Path, dict]]:
    """(image path, the frame's meta.json) for every frame of a sequence, in order."""
    seq = Path(seq)
    return [(seq / fr["image"], read_meta(seq / fr["image"])) for fr in read_poses(seq)["frames"]]
