"""Place, time and focal length recorded in footage files: photos' EXIF (GPS, DateTimeOriginal with its
offset, the 35 mm equivalent focal length) and movies' phone tags (``location``, ``creation_time``, read by
the bundled ffmpeg in :func:`estimator.core.video.video_metadata`)."""

from __future__ import annotations

import datetime as _dt
import math
from pathlib import Path

GPS_IFD, EXIF_IFD = 0x8825, 0x8769
DATETIME_ORIGINAL, OFFSET_TIME_ORIGINAL, FOCAL_35MM, ORIENTATION = 0x9003, 0x9011, 0xA405, 0x0112
FULL_FRAME_DIAGONAL_MM = math.hypot(36.0, 24.0)


def _degrees(dms, ref) -> float | None:
    try:
        d, m, s = (float(x) for x in dms)
    except (TypeError, ValueError, ZeroDivisionError):
        return None
    v = d + m / 60.0 + s / 3600.0
    return -v if str(ref).upper() in ("S", "W") else v


def exif_metadata(path: str | Path) -> dict:
    """``latitude``, ``longitude`` (degrees), ``time`` (ISO 8601 with its UTC offset) and ``hfov_deg`` (from the
    35 mm equivalent focal length, on the diagonal, for the width of the photo as shown) where a photo records
    them, ``local_time`` where it records a time without its UTC offset (and no GPS time); {} if it records
    none or cannot be read."""
    from PIL import Image, UnidentifiedImageError

    out: dict = {}
    try:
        with Image.open(path) as im:
            exif = im.getexif()
            gps = exif.get_ifd(GPS_IFD)
            sub = exif.get_ifd(EXIF_IFD)
            w, h = im.size
            if exif.get(ORIENTATION) in (5, 6, 7, 8):  # shown turned a quarter: as read_image gives it
                w, h = h, w
    except (OSError, UnidentifiedImageError, ValueError, SyntaxError):
        return out
    lat, lon = _degrees(gps.get(2), gps.get(1)), _degrees(gps.get(4), gps.get(3))
    if lat is not None and lon is not None and -90 <= lat <= 90 and -180 <= lon <= 180:
        out["latitude"], out["longitude"] = lat, lon
    stamp = sub.get(DATETIME_ORIGINAL) or exif.get(0x0132)
    offset = sub.get(OFFSET_TIME_ORIGINAL)
    try:
        if stamp and offset:
            t = _dt.datetime.strptime(str(stamp).strip(), "%Y:%m:%d %H:%M:%S")
            out["time"] = t.isoformat() + str(offset).strip()
        elif gps.get(29) and gps.get(7):  # GPS date and time are UTC
            d = _dt.datetime.strptime(str(gps[29]).strip(), "%Y:%m:%d")
            h, m, s = (float(x) for x in gps[7])
            t = d + _dt.timedelta(hours=h, minutes=m, seconds=s)
            out["time"] = t.replace(microsecond=0).isoformat() + "+00:00"
        elif stamp:  # a local clock without its UTC offset: said, not guessed
            out["local_time"] = _dt.datetime.strptime(str(stamp).strip(), "%Y:%m:%d %H:%M:%S").isoformat()
    except (ValueError, TypeError, ZeroDivisionError):
        pass
    f35 = sub.get(FOCAL_35MM)
    try:
        if f35 and float(f35) > 0:  # the 35 mm equivalent is defined on the diagonal (43.27 mm)
            width_mm = FULL_FRAME_DIAGONAL_MM * w / math.hypot(w, h)
            hfov = math.degrees(2 * math.atan(width_mm / (2 * float(f35))))
            if 1.0 < hfov < 179.0:  # 65535 and the like say "unknown": then the command asks for --hfov
                out["hfov_deg"] = hfov
    except (TypeError, ValueError, ZeroDivisionError):
        pass
    return out


def footage_metadata(path: str | Path) -> dict:
    """Place and time of a footage ``path`` (a video, one photo, or the first photo of a folder). A place of
    exactly 0, 0 is a GPS receiver's placeholder for "no fix": left out, and ``no_fix`` says so."""
    from .footage import IMAGE_EXTS, VIDEO_EXTS

    p = Path(path)
    if p.is_dir():
        first = sorted(q for q in p.iterdir() if q.is_file() and q.suffix.lower() in IMAGE_EXTS)
        meta = exif_metadata(first[0]) if first else {}
    elif p.suffix.lower() in VIDEO_EXTS:
        from .core.video import video_metadata

        meta = video_metadata(p)
        if "creation_time" in meta:
            meta["time"] = meta.pop("creation_time")
    else:
        meta = exif_metadata(p)
    if meta.get("latitude") == 0 and meta.get("longitude") == 0:  # a receiver's "no fix", not the Gulf of Guinea
        del meta["latitude"], meta["longitude"]
        meta["no_fix"] = True
    return meta
