import json
import subprocess
import sys

import pytest

from estimator.core.errors import InputError
from estimator.core.solar import parse_time, solar_position

SPA = dict(latitude_deg=39.742476, longitude_deg=-105.1786, time="2003-10-17T12:30:30-07:00",
           elevation_m=1830.14, pressure_mbar=820, temperature_c=11, delta_t_s=67)


def test_nrel_spa_report_example():
    """NREL/TP-560-34302, Table A5.2: topocentric zenith 50.11162, azimuth 194.34024 (degrees)."""
    p = solar_position(**SPA)
    assert abs(p.zenith_deg - 50.11162) < 1e-3
    assert abs(p.azimuth_deg - 194.34024) < 1e-3
    assert p.elevation_deg == pytest.approx(90 - p.zenith_deg)
    assert p.sun_world[2] == pytest.approx(0.6412, abs=1e-3)  # sin(39.888)
    assert p.sun_world[1] < 0 and p.sun_world[0] < 0  # south-south-west


def test_time_needs_offset():
    with pytest.raises(InputError, match="UTC offset"):
        parse_time("2003-10-17T12:30:30")
    assert parse_time("2003-10-17T19:30:30Z").utcoffset().total_seconds() == 0


@pytest.mark.parametrize("key,value", [("latitude_deg", 91), ("longitude_deg", -181), ("pressure_mbar", float("nan"))])
def test_out_of_range(key, value):
    with pytest.raises(InputError):
        solar_position(**{**SPA, key: value})


def test_cli_json_and_errors(capsys):
    cmd = [sys.executable, "-m", "estimator.cli", "sun-position", "--lat", "39.742476", "--lon", "-105.1786",
           "--time", "2003-10-17T12:30:30-07:00", "--elevation", "1830.14", "--pressure", "820",
           "--temperature", "11", "--delta-t", "67", "--json"]
    out = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
    assert set(out) == {"zenith_deg", "azimuth_deg", "elevation_deg", "sun_world"}
    assert abs(out["azimuth_deg"] - 194.34024) < 1e-3
    from estimator.cli import main  # the error path in this process (the same main, without a second start-up)

    assert main(cmd[3:4] + ["--lat", "95"] + cmd[6:]) == 2
    err = capsys.readouterr().err
    assert "--lat" in err and "Traceback" not in err


def test_the_add_ons_numpy_solar_position_agrees_with_spa():
    import datetime as dt

    import numpy as np

    from estimator.core.geometry import angular_error_deg
    from estimator.core.solar import solar_position, solar_position_noaa

    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(150):
        lat, lon = rng.uniform(-70, 70), rng.uniform(-180, 180)
        t = dt.datetime(int(rng.integers(1900, 2100)), int(rng.integers(1, 13)), int(rng.integers(1, 28)),
                        int(rng.integers(0, 24)), int(rng.integers(0, 60)), tzinfo=dt.timezone(dt.timedelta(hours=-5)))
        a, b = solar_position(lat, lon, t), solar_position_noaa(lat, lon, t)
        if a.elevation_deg > 2:  # refraction models part ways at the horizon
            worst = max(worst, float(angular_error_deg(a.sun_world, b.sun_world)))
    assert worst < 0.03
