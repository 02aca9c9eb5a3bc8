"""Sun position: astronomical facts (declination at solstices and equinoxes, equation-of-time extremes, meridian
transit), symmetry about solar noon, the paper's Singapore times, clock-time handling."""

from __future__ import annotations

import datetime as dt
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from towerkit.errors import DataError
from towerkit.sim.rendering.sun import (
    DEFAULT_DATE,
    parse_time_of_day,
    sun_position,
    sun_position_utc,
    utc_offset_for,
)

SINGAPORE = (1.355, 103.984)


def noon_utc(date: dt.date) -> dt.datetime:
    return dt.datetime.combine(date, dt.time(12, 0), tzinfo=dt.timezone.utc)


@pytest.mark.parametrize(
    ("date", "declination"),
    [(dt.date(2023, 6, 21), 23.44), (dt.date(2023, 12, 22), -23.44), (dt.date(2023, 3, 21), 0.0), (dt.date(2023, 9, 23), 0.0)],
)
def test_declination_at_solstices_and_equinoxes(date, declination):
    sun = sun_position_utc(noon_utc(date), 0.0, 0.0)
    assert sun.declination_deg == pytest.approx(declination, abs=0.45)  # equinox days move ~0.4 deg per day


@pytest.mark.parametrize(("date", "minutes"), [(dt.date(2023, 2, 11), -14.2), (dt.date(2023, 11, 3), 16.4), (dt.date(2023, 7, 26), -6.5)])
def test_equation_of_time_matches_the_almanac(date, minutes):
    assert sun_position_utc(noon_utc(date), 0.0, 0.0).equation_of_time_min == pytest.approx(minutes, abs=0.3)


def test_meridian_transit_height_and_direction():
    """At true solar noon the sun is due south (latitude north of the declination) at 90 - |lat - decl|."""
    lat, lon = SINGAPORE
    probe = sun_position_utc(noon_utc(DEFAULT_DATE), lat, lon)
    noon_minutes_utc = 720.0 - 4.0 * lon - probe.equation_of_time_min
    moment = dt.datetime.combine(DEFAULT_DATE, dt.time(0, 0), tzinfo=dt.timezone.utc) + dt.timedelta(minutes=noon_minutes_utc)
    sun = sun_position_utc(moment, lat, lon)
    assert sun.true_solar_time_min == pytest.approx(720.0, abs=0.05)
    assert sun.elevation_deg == pytest.approx(90.0 - abs(lat - sun.declination_deg), abs=0.02)
    assert sun.azimuth_deg == pytest.approx(180.0, abs=0.5)


def test_morning_and_afternoon_mirror_each_other_about_solar_noon():
    lat, lon = 48.0, 11.0
    probe = sun_position_utc(noon_utc(DEFAULT_DATE), lat, lon)
    noon = dt.datetime.combine(DEFAULT_DATE, dt.time(0, 0), tzinfo=dt.timezone.utc) + dt.timedelta(
        minutes=720.0 - 4.0 * lon - probe.equation_of_time_min
    )
    before = sun_position_utc(noon - dt.timedelta(hours=3), lat, lon)
    after = sun_position_utc(noon + dt.timedelta(hours=3), lat, lon)
    # Equal up to the declination's drift over the 6 hours (~0.08 deg in early November).
    assert before.elevation_deg == pytest.approx(after.elevation_deg, abs=0.15)
    assert before.azimuth_deg + after.azimuth_deg == pytest.approx(360.0, abs=0.5)
    assert before.azimuth_deg < 180.0 < after.azimuth_deg  # east in the morning, west in the afternoon


def test_paper_times_at_changi_on_the_default_date():
    elevations = {t: sun_position(*SINGAPORE, t, utc_offset_h=8).elevation_deg for t in ("06:00", "08:00", "12:00", "17:00", "18:00")}
    assert -18.0 < elevations["06:00"] < -6.0  # nautical twilight, as the default date is chosen for
    assert all(elevations[t] > 5.0 for t in ("08:00", "12:00", "17:00", "18:00"))
    assert max(elevations, key=elevations.get) == "12:00"
    assert elevations["08:00"] < elevations["12:00"] and elevations["17:00"] > elevations["18:00"]
    assert sun_position(*SINGAPORE, "08:00", utc_offset_h=8).azimuth_deg < 180.0 < sun_position(*SINGAPORE, "17:00", utc_offset_h=8).azimuth_deg


def test_local_clock_time_is_utc_plus_offset():
    local = sun_position(*SINGAPORE, "12:00", date=dt.date(2023, 6, 1), utc_offset_h=8)
    utc = sun_position_utc(dt.datetime(2023, 6, 1, 4, 0, tzinfo=dt.timezone.utc), *SINGAPORE)
    assert local.elevation_deg == pytest.approx(utc.elevation_deg, abs=1e-9)
    assert local.azimuth_deg == pytest.approx(utc.azimuth_deg, abs=1e-9)
    # Without an offset the longitude's nominal zone is used: 104 E -> UTC+7, one hour later in the sun's day.
    nominal = sun_position(*SINGAPORE, "12:00", date=dt.date(2023, 6, 1))
    assert nominal.true_solar_time_min == pytest.approx(local.true_solar_time_min + 60.0, abs=0.02)


def test_utc_offset_table_and_fallback():
    assert utc_offset_for("WSSS", 103.98) == 8.0
    assert utc_offset_for("ZZZZ", -74.0) == -5.0
    assert utc_offset_for(None, 2.0) == 0.0


@pytest.mark.parametrize("bad", ["25:00", "12", "noon", "12:61", None])
def test_bad_time_of_day_is_a_clear_error(bad):
    with pytest.raises(DataError, match="HH:MM"):
        parse_time_of_day(bad)


def test_time_of_day_accepts_time_objects():
    assert parse_time_of_day(dt.time(6, 30)) == dt.time(6, 30)
    assert parse_time_of_day("06:30") == dt.time(6, 30)


@settings(max_examples=60, deadline=None)
@given(
    lat=st.floats(-66.0, 66.0), lon=st.floats(-180.0, 180.0),
    minutes=st.integers(0, 365 * 24 * 60 - 1),
)
def test_direction_vector_agrees_with_angles(lat, lon, minutes):
    moment = dt.datetime(2024, 1, 1, tzinfo=dt.timezone.utc) + dt.timedelta(minutes=minutes)
    sun = sun_position_utc(moment, lat, lon)
    assert -90.0 <= sun.elevation_deg <= 90.0 and 0.0 <= sun.azimuth_deg < 360.0
    assert abs(sun.declination_deg) <= 23.45
    d = sun.direction_enu()
    assert np.linalg.norm(d) == pytest.approx(1.0)
    assert math.degrees(math.asin(d[2])) == pytest.approx(sun.elevation_deg, abs=1e-9)
    # The elevation is the same spherical-astronomy quantity written another way: sin(alt) = sin(lat) sin(dec) +
    # cos(lat) cos(dec) cos(hour angle).
    hour_angle = math.radians(sun.true_solar_time_min / 4.0 - 180.0)
    la, de = math.radians(lat), math.radians(sun.declination_deg)
    sin_alt = math.sin(la) * math.sin(de) + math.cos(la) * math.cos(de) * math.cos(hour_angle)
    assert math.sin(math.radians(sun.elevation_deg)) == pytest.approx(sin_alt, abs=1e-9)
