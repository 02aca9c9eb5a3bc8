"""Where the sun is, for lighting rendered scenes: elevation and azimuth from date, local time and position.

The NOAA solar position algorithm (Meeus' low-precision formulae, ~0.01 deg over 1800-2100): the sun's apparent
longitude and declination, and the equation of time that turns clock time into true solar time at a longitude.
Elevations are geometric (no refraction: it lifts the sun by at most ~0.6 deg at the horizon, which does not change
how the sky looks here).

The paper gives only clock times (06:00, 08:00, 12:00, 17:00, 18:00 Singapore time, UTC+8), not a date, so scenes
use one fixed default date, `DEFAULT_DATE` = 2023-11-03. It is about the date of Singapore's earliest sunrise
(~06:45): 06:00 is then in nautical twilight rather than full night, 18:00 is ~11 deg of sun before sunset, and the
equation of time is at its yearly maximum (+16.4 min), so solar noon is ~12:48.
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass

import numpy as np

DEFAULT_DATE = dt.date(2023, 11, 3)

# UTC offsets of the airports this repository ships descriptors for; other airports fall back to the nominal zone
# of their longitude (round(lon / 15) hours) unless the caller passes `utc_offset_h`.
KNOWN_UTC_OFFSETS_H: dict[str, float] = {"WSSS": 8.0, "EGLL": 0.0}


@dataclass(frozen=True)
class SunPosition:
    """The sun seen from one place at one instant (degrees; azimuth from true north, clockwise)."""

    elevation_deg: float
    azimuth_deg: float
    declination_deg: float
    equation_of_time_min: float
    true_solar_time_min: float

    def direction_enu(self) -> np.ndarray:
        """Unit vector towards the sun in a local ENU frame (east, north, up)."""
        e, a = math.radians(self.elevation_deg), math.radians(self.azimuth_deg)
        return np.array([math.sin(a) * math.cos(e), math.cos(a) * math.cos(e), math.sin(e)])


def parse_time_of_day(value: str | dt.time) -> dt.time:
    """'HH:MM' (or a datetime.time) -> datetime.time; DataError (a ValueError) naming the value otherwise."""
    if isinstance(value, dt.time):
        return value
    from towerkit.errors import DataError

    try:
        hours, minutes = (int(part) for part in str(value).split(":"))
        return dt.time(hours, minutes)
    except (ValueError, TypeError):
        raise DataError(f"time of day must be 'HH:MM' in 00:00-23:59, e.g. '12:00' (got {value!r})") from None


def utc_offset_for(icao: str | None, lon_deg: float) -> float:
    """The UTC offset (hours) of an airport: the known table, else the nominal zone of the longitude."""
    if icao is not None and icao in KNOWN_UTC_OFFSETS_H:
        return KNOWN_UTC_OFFSETS_H[icao]
    return float(round(lon_deg / 15.0))


def julian_century(moment_utc: dt.datetime) -> float:
    """Julian centuries since J2000.0 (2000-01-01 12:00 UTC; UTC stands in for TT, ~70 s apart)."""
    j2000 = dt.datetime(2000, 1, 1, 12, 0, tzinfo=dt.timezone.utc)
    if moment_utc.tzinfo is None:
        moment_utc = moment_utc.replace(tzinfo=dt.timezone.utc)
    return (moment_utc - j2000).total_seconds() / 86400.0 / 36525.0


def sun_position_utc(moment_utc: dt.datetime, lat_deg: float, lon_deg: float) -> SunPosition:
    """Solar elevation and azimuth at an instant (UTC) seen from a latitude/longitude (NOAA algorithm)."""
    t = julian_century(moment_utc)
    mean_long = (280.46646 + t * (36000.76983 + t * 0.0003032)) % 360.0
    mean_anom = math.radians(357.52911 + t * (35999.05029 - 0.0001537 * t))
    eccentricity = 0.016708634 - t * (0.000042037 + 0.0000001267 * t)
    centre = (
        math.sin(mean_anom) * (1.914602 - t * (0.004817 + 0.000014 * t))
        + math.sin(2 * mean_anom) * (0.019993 - 0.000101 * t)
        + math.sin(3 * mean_anom) * 0.000289
    )
    omega = math.radians(125.04 - 1934.136 * t)
    apparent_long = math.radians(mean_long + centre - 0.00569 - 0.00478 * math.sin(omega))
    mean_obliquity = 23.0 + (26.0 + (21.448 - t * (46.815 + t * (0.00059 - t * 0.001813))) / 60.0) / 60.0
    obliquity = math.radians(mean_obliquity + 0.00256 * math.cos(omega))
    declination = math.asin(math.sin(obliquity) * math.sin(apparent_long))
    y = math.tan(obliquity / 2.0) ** 2
    l0 = math.radians(mean_long)
    eot_min = 4.0 * math.degrees(
        y * math.sin(2 * l0)
        - 2 * eccentricity * math.sin(mean_anom)
        + 4 * eccentricity * y * math.sin(mean_anom) * math.cos(2 * l0)
        - 0.5 * y * y * math.sin(4 * l0)
        - 1.25 * eccentricity * eccentricity * math.sin(2 * mean_anom)
    )
    if moment_utc.tzinfo is not None:
        moment_utc = moment_utc.astimezone(dt.timezone.utc)
    utc_min = moment_utc.hour * 60.0 + moment_utc.minute + (moment_utc.second + moment_utc.microsecond * 1e-6) / 60.0
    true_solar_min = (utc_min + eot_min + 4.0 * lon_deg) % 1440.0
    hour_angle = math.radians(true_solar_min / 4.0 - 180.0)
    lat = math.radians(lat_deg)
    cos_zenith = math.sin(lat) * math.sin(declination) + math.cos(lat) * math.cos(declination) * math.cos(hour_angle)
    elevation = math.asin(max(-1.0, min(1.0, cos_zenith)))
    azimuth = math.atan2(
        -math.sin(hour_angle), math.tan(declination) * math.cos(lat) - math.sin(lat) * math.cos(hour_angle)
    )
    return SunPosition(
        elevation_deg=math.degrees(elevation),
        azimuth_deg=math.degrees(azimuth) % 360.0,
        declination_deg=math.degrees(declination),
        equation_of_time_min=eot_min,
        true_solar_time_min=true_solar_min,
    )


def sun_position(
    lat_deg: float,
    lon_deg: float,
    time_of_day: str | dt.time,
    *,
    date: dt.date = DEFAULT_DATE,
    utc_offset_h: float | None = None,
) -> SunPosition:
    """The sun at local clock time `time_of_day` ('HH:MM') on `date` at a place.

    `utc_offset_h` is the local zone (Singapore: +8); None uses the nominal zone of the longitude, round(lon / 15).
    """
    clock = parse_time_of_day(time_of_day)
    offset_h = float(round(lon_deg / 15.0)) if utc_offset_h is None else float(utc_offset_h)
    local = dt.datetime.combine(date, clock)
    moment_utc = (local - dt.timedelta(hours=offset_h)).replace(tzinfo=dt.timezone.utc)
    return sun_position_utc(moment_utc, lat_deg, lon_deg)
