"""Local NED <-> WGS84 as PX4 does it: the azimuthal equidistant projection of PX4's lib/geo
(`MapProjection::project` / `reproject`) on a sphere of radius CONSTANTS_RADIUS_OF_EARTH, about the
estimator's global origin (EKF2's reference: GPS_GLOBAL_ORIGIN). Altitudes are AMSL metres; local z is
down, so alt = origin_alt - z_ned.

The emulated PX4 works in local NWU; this module is used only at the MAVLink boundary (global
messages, mission items, DO_REPOSITION), together with sim_bridge.ned. Pure functions on floats.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Sequence

#: PX4 lib/geo/geo.h CONSTANTS_RADIUS_OF_EARTH [m]
EARTH_RADIUS_M = 6371000.0
#: PX4 SITL's default home (and EKF2 origin with its simulated GNSS): Zurich, 488 m AMSL.
PX4_SITL_HOME = (47.397742, 8.545594, 488.0)


@dataclass(frozen=True)
class GlobalOrigin:
    """The global position of the local frame's origin (lat, lon in degrees, alt in m AMSL)."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in (self.lat_deg, self.lon_deg, self.alt_m)):
            raise ValueError(f"global origin must be finite, got {self}")
        if not (-90.0 < self.lat_deg < 90.0 and -180.0 <= self.lon_deg <= 180.0):
            raise ValueError(f"global origin out of range (lat -90..90 exclusive, lon -180..180): {self}")


DEFAULT_ORIGIN = GlobalOrigin(*PX4_SITL_HOME)


def project(origin: GlobalOrigin, lat_deg: float, lon_deg: float) -> tuple[float, float]:
    """(north, east) [m] of a latitude/longitude, relative to the origin (PX4 MapProjection::project)."""
    ref_lat, ref_lon = math.radians(origin.lat_deg), math.radians(origin.lon_deg)
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    sin_lat, cos_lat = math.sin(lat), math.cos(lat)
    cos_d_lon = math.cos(lon - ref_lon)
    arg = min(1.0, max(-1.0, math.sin(ref_lat) * sin_lat + math.cos(ref_lat) * cos_lat * cos_d_lon))
    c = math.acos(arg)
    k = c / math.sin(c) if abs(c) > 0.0 else 1.0
    north = k * (math.cos(ref_lat) * sin_lat - math.sin(ref_lat) * cos_lat * cos_d_lon) * EARTH_RADIUS_M
    east = k * cos_lat * math.sin(lon - ref_lon) * EARTH_RADIUS_M
    return north, east


def reproject(origin: GlobalOrigin, north_m: float, east_m: float) -> tuple[float, float]:
    """(lat, lon) [deg] of a local (north, east) offset from the origin (PX4 MapProjection::reproject)."""
    ref_lat, ref_lon = math.radians(origin.lat_deg), math.radians(origin.lon_deg)
    x, y = north_m / EARTH_RADIUS_M, east_m / EARTH_RADIUS_M
    c = math.hypot(x, y)
    if not abs(c) > 0.0:
        return origin.lat_deg, origin.lon_deg
    sin_c, cos_c = math.sin(c), math.cos(c)
    lat = math.asin(cos_c * math.sin(ref_lat) + (x * sin_c * math.cos(ref_lat)) / c)
    lon = ref_lon + math.atan2(y * sin_c, c * math.cos(ref_lat) * cos_c - x * math.sin(ref_lat) * sin_c)
    return math.degrees(lat), math.degrees(lon)


def global_from_ned(origin: GlobalOrigin, pos_ned_m: Sequence[float]) -> tuple[float, float, float]:
    """(lat [deg], lon [deg], alt [m AMSL]) of a local NED position."""
    lat, lon = reproject(origin, float(pos_ned_m[0]), float(pos_ned_m[1]))
    return lat, lon, origin.alt_m - float(pos_ned_m[2])


def ned_from_global(origin: GlobalOrigin, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
    """Local NED [m] of a global position (altitude AMSL)."""
    n, e = project(origin, lat_deg, lon_deg)
    return n, e, origin.alt_m - alt_m


def distance_m(lat1_deg: float, lon1_deg: float, lat2_deg: float, lon2_deg: float) -> float:
    """Great-circle distance (haversine), PX4's get_distance_to_next_waypoint."""
    la1, la2 = math.radians(lat1_deg), math.radians(lat2_deg)
    dla, dlo = la2 - la1, math.radians(lon2_deg) - math.radians(lon1_deg)
    a = math.sin(dla / 2) ** 2 + math.sin(dlo / 2) ** 2 * math.cos(la1) * math.cos(la2)
    return EARTH_RADIUS_M * 2.0 * math.atan2(math.sqrt(a), math.sqrt(1.0 - a))


def parse_origin(text: str) -> GlobalOrigin:
    """`LAT,LON,ALT` (degrees, degrees, metres AMSL) -> GlobalOrigin; ValueError naming the problem."""
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) != 3:
        raise ValueError(f"expected LAT,LON,ALT (three numbers), got {text!r}")
    try:
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"expected LAT,LON,ALT (three numbers), got {text!r}") from None
    if not all(math.isfinite(v) for v in (lat, lon, alt)):
        raise ValueError(f"LAT,LON,ALT must be finite, got {text!r}")
    if not -90.0 < lat < 90.0:
        raise ValueError(f"latitude {lat:g} outside -90..90 (exclusive)")
    if not -180.0 <= lon <= 180.0:
        raise ValueError(f"longitude {lon:g} outside -180..180")
    if not -500.0 <= alt <= 10000.0:
        raise ValueError(f"altitude {alt:g} m outside -500..10000 m AMSL")
    return GlobalOrigin(lat, lon, alt)
