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
        # suggest what parses: a date alone gains its time of day, so "2024-06-21" becomes 2024-06-21T00:00:00+00:00
        base = t.isoformat()
        hint = " (a date alone is midnight: give the time of day too)" if ":" not in text else ""
        raise InputError(f"--time: {text!r} has no UTC offset; write e.g. {base}+00:00 or {base}-07:00{hint}")
    if t.year > SPA_YEARS[1]:  # Python's dates start at year 1, inside SPA's lower bound
        raise InputError(f"--time: year {t.year} is outside the years {SPA_YEARS[0]} to {SPA_YEARS[1]} for which "
                         f"the solar position algorithm (SPA) is valid")
    return t


def _place_time(latitude_deg, longitude_deg, time, flag: str) -> tuple[float, float, _dt.datetime]:
    """Checked latitude, longitude and an aware time; ``flag`` "--" names them as the CLI's options."""
    lat = _finite(f"{flag}lat" if flag else "latitude", latitude_deg, -90.0, 90.0)
    lon = _finite(f"{flag}lon" if flag else "longitude", longitude_deg, -180.0, 180.0)
    if isinstance(time, str):
        time = parse_time(time)
    if time.tzinfo is None:
        raise InputError(f"{flag}time: has no UTC offset")
    return lat, lon, time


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

    lat, lon, time = _place_time(latitude_deg, longitude_deg, time, "--")
    elev = _finite("--elevation", elevation_m, -500.0, 10000.0)
    pres = _finite("--pressure", pressure_mbar, 1.0, 2000.0)
    temp = _finite("--temperature", temperature_c, -100.0, 100.0)
    dt = _finite("--delta-t", delta_t_s, -8000.0, 8000.0)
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


NOAA_YEARS = (1800, 2200)  # where the series below stay within a few hundredths of a degree of SPA


def solar_position_noaa(latitude_deg: float, longitude_deg: float, time: _dt.datetime | str,
                        pressure_mbar: float = 1013.25, temperature_c: float = 12.0) -> SolarPosition:
    """The sun's position from NOAA's solar calculator equations (after Meeus, *Astronomical Algorithms*),
    in numpy alone, for the Blender add-on, which cannot carry pvlib and pandas. Against SPA it agrees to
    about 0.01 deg for years 1800 to 2200 (tests/test_solar.py checks it against pvlib). Refraction as
    Bennett's formula with SPA's pressure and temperature correction."""
    lat, lon, time = _place_time(latitude_deg, longitude_deg, time, "")
    if not NOAA_YEARS[0] <= time.year <= NOAA_YEARS[1]:
        raise InputError(f"time: year {time.year} is outside {NOAA_YEARS[0]} to {NOAA_YEARS[1]}")
    utc = time.astimezone(_dt.timezone.utc).replace(tzinfo=None)
    jd = (utc - _dt.datetime(2000, 1, 1, 12)).total_seconds() / 86400.0 + 2451545.0
    T = (jd - 2451545.0) / 36525.0  # Julian centuries (UT; the ~1 min of delta T moves the sun 0.0001 deg)
    L0 = (280.46646 + T * (36000.76983 + 0.0003032 * T)) % 360.0
    M = 357.52911 + T * (35999.05029 - 0.0001537 * T)
    e = 0.016708634 - T * (0.000042037 + 0.0000001267 * T)
    Mr = math.radians(M)
    C = (math.sin(Mr) * (1.914602 - T * (0.004817 + 0.000014 * T)) + math.sin(2 * Mr) * (0.019993 - 0.000101 * T)
         + math.sin(3 * Mr) * 0.000289)
    omega = 125.04 - 1934.136 * T
    lam = L0 + C - 0.00569 - 0.00478 * math.sin(math.radians(omega))  # apparent longitude
    eps0 = 23 + (26 + (21.448 - T * (46.815 + T * (0.00059 - T * 0.001813))) / 60) / 60
    eps = math.radians(eps0 + 0.00256 * math.cos(math.radians(omega)))
    decl = math.asin(math.sin(eps) * math.sin(math.radians(lam)))
    y = math.tan(eps / 2) ** 2
    L0r = math.radians(L0)
    eq_time = 4 * math.degrees(y * math.sin(2 * L0r) - 2 * e * math.sin(Mr) + 4 * e * y * math.sin(Mr) * math.cos(2 * L0r)
                               - 0.5 * y * y * math.sin(4 * L0r) - 1.25 * e * e * math.sin(2 * Mr))  # minutes
    minutes = utc.hour * 60 + utc.minute + utc.second / 60 + utc.microsecond / 6e7
    hour_angle = math.radians(((minutes + eq_time + 4 * lon) / 4) - 180)
    latr = math.radians(lat)
    cos_z = math.sin(latr) * math.sin(decl) + math.cos(latr) * math.cos(decl) * math.cos(hour_angle)
    zen = math.acos(max(-1.0, min(1.0, cos_z)))
    az = math.degrees(math.atan2(math.sin(hour_angle), math.cos(hour_angle) * math.sin(latr)
                                 - math.tan(decl) * math.cos(latr))) + 180.0
    el = 90.0 - math.degrees(zen)
    if el > -1.0:  # Bennett (1982) refraction, corrected for pressure and temperature as SPA does
        r = 1.02 / math.tan(math.radians(el + 10.3 / (el + 5.11))) / 60.0
        el += r * (pressure_mbar / 1010.0) * (283.0 / (273.0 + temperature_c))
    az %= 360.0
    return SolarPosition(90.0 - el, az, el, tuple(float(x) for x in np.asarray(sun_vector(el, az))))
