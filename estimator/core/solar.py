"""Solar position from place and time, through pvlib's implementation of NREL's SPA (Reda & Andreas 2004).

Results are topocentric and include atmospheric refraction. Azimuth is clockwise from north, degrees.
"""

from __future__ import annotations

import datetime as _dt
import math
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .geometry import sun_vector


@dataclass(frozen=True)
class SolarPosition:
    zenith_deg: float
    azimuth_deg: float
    elevation_deg: float
    sun_world: tuple[float, float, float]

    def as_dict(self) -> dict:
        return {
            "zenith_deg": self.zenith_deg,
            "azimuth_deg": self.azimuth_deg,
            "elevation_deg": self.elevation_deg,
            "sun_world": list(self.sun_world),
        }


SPA_YEARS = (-2000, 6000)  # NREL SPA's stated range of validity


def parse_time(text: str) -> _dt.datetime:
    """Parse an ISO 8601 time that carries its own UTC offset (``2003-10-17T12:30:30-07:00`` or ``...Z``)."""
    try:
        t = _dt.datetime.fromisoformat(text.strip().replace("Z", "+00:00").replace("z", "+00:00"))
    except ValueError as exc:
        raise InputError(f"--time: not an ISO 8601 time: {text!r}") from exc
    if t.tzinfo is None or t.utcoffset() is None:
        raise InputError(f"--time: {text!r} has no UTC offset; write e.g. {text}+00:00 or {text}-07:00")
    if t.year > SPA_YEARS[1]:  # Python's dates start at year 1, inside SPA's lower bound
        raise InputError(f"--time: year {t.year} is outside the years {SPA_YEARS[0]} to {SPA_YEARS[1]} for which "
                         f"the solar position algorithm (SPA) is valid")
    return t


def _finite(name: str, value: float, lo: float | None = None, hi: float | None = None) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: not a number: {value!r}") from exc
    if not math.isfinite(value):
        raise InputError(f"{name}: must be finite, got {value}")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise InputError(f"{name}: {value} is outside [{lo}, {hi}]")
    return value


def solar_position(
    latitude_deg: float,
    longitude_deg: float,
    time: _dt.datetime | str,
    elevation_m: float = 0.0,
    pressure_mbar: float = 1013.25,
    temperature_c: float = 12.0,
    delta_t_s: float = 67.0,
) -> SolarPosition:
    """Topocentric sun position with refraction (SPA). ``time`` must carry a UTC offset."""
    import pandas as pd
    from pvlib import solarposition

    lat = _finite("--lat", latitude_deg, -90.0, 90.0)
    lon = _finite("--lon", longitude_deg, -180.0, 180.0)
    elev = _finite("--elevation", elevation_m, -500.0, 10000.0)
    pres = _finite("--pressure", pressure_mbar, 1.0, 2000.0)
    temp = _finite("--temperature", temperature_c, -100.0, 100.0)
    dt = _finite("--delta-t", delta_t_s, -8000.0, 8000.0)
    if isinstance(time, str):
        time = parse_time(time)
    if time.tzinfo is None:
        raise InputError("--time: has no UTC offset")
    index = pd.DatetimeIndex([pd.Timestamp(time)])
    res = solarposition.spa_python(
        index, lat, lon, altitude=elev, pressure=pres * 100.0, temperature=temp, delta_t=dt,
        atmos_refract=0.5667, how="numpy",
    )
    zen = float(res["apparent_zenith"].iloc[0])
    az = float(res["azimuth"].iloc[0]) % 360.0
    el = 90.0 - zen
    v = sun_vector(el, az)
    return SolarPosition(zen, az, el, tuple(float(x) for x in np.asarray(v)))
