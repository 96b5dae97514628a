"""sim_bridge.geo against values computed independently: pyproj 3.7.2's azimuthal equidistant projection
on the same sphere (`Proj(proj='aeqd', lat_0=47.397742, lon_0=8.545594, R=6371000)`, run outside the
project), hand-computed offsets along a meridian and the equator, and pyproj itself when installed."""
import math

import pytest

from sim_bridge import geo

O = geo.DEFAULT_ORIGIN
R = geo.EARTH_RADIUS_M

#: (lat, lon, north_m, east_m) from pyproj: MAVSDK's mission.py waypoints, goto.py's target, far points.
PYPROJ_FORWARD = [
    (47.39803986, 8.54557254, 33.12052107288504, -1.6152507203734852),
    (47.39803622236247, 8.545014643942551, 32.71619629402756, -43.60695963463236),
    (47.397825620791885, 8.545009283016327, 9.298373118896956, -44.01064162735187),
    (47.397606, 8.54306, -15.11940551029812, -190.73061638962523),
    (47.5, 8.7, 11382.081493007901, 11599.317504161738),
    (46.0, 10.0, -154380.03939273607, 112346.68789734942),
]
#: (north_m, east_m, lat, lon) from pyproj's inverse.
PYPROJ_INVERSE = [
    (100.0, -50.0, 47.39864131968717, 8.54492969926016),
    (-2000.0, 3000.0, 47.379748663551545, 8.585437760807121),
    (0.5, 0.25, 47.39774649660797, 8.54559732144729),
]


def test_default_origin_is_px4_sitl_home():
    assert (O.lat_deg, O.lon_deg, O.alt_m) == (47.397742, 8.545594, 488.0)


@pytest.mark.parametrize("lat, lon, n, e", PYPROJ_FORWARD)
def test_project_matches_pyproj_aeqd(lat, lon, n, e):
    got = geo.project(O, lat, lon)
    assert got == pytest.approx((n, e), abs=1e-6)


@pytest.mark.parametrize("n, e, lat, lon", PYPROJ_INVERSE)
def test_reproject_matches_pyproj_aeqd(n, e, lat, lon):
    assert geo.reproject(O, n, e) == pytest.approx((lat, lon), abs=1e-11)  # 1e-11 deg ~ 1 um


def test_small_offsets_by_hand():
    # along the meridian: 1e-5 deg of latitude is R * pi/180 * 1e-5 = 1.111949 m north, nothing east
    n, e = geo.project(O, O.lat_deg + 1e-5, O.lon_deg)
    assert n == pytest.approx(R * math.pi / 180 * 1e-5, rel=1e-6) and e == pytest.approx(0.0, abs=1e-9)
    # on the equator, longitude is distance east: 1e-4 deg = 11.11949 m
    eq = geo.GlobalOrigin(0.0, 0.0, 0.0)
    n, e = geo.project(eq, 0.0, 1e-4)
    assert e == pytest.approx(R * math.pi / 180 * 1e-4, rel=1e-9) and n == pytest.approx(0.0, abs=1e-9)
    # west and south are negative; the origin is (0, 0)
    n, e = geo.project(O, O.lat_deg - 1e-5, O.lon_deg - 1e-5)
    assert n < 0 and e < 0
    assert geo.project(O, O.lat_deg, O.lon_deg) == (0.0, 0.0)
    # at 47.4 deg a degree of longitude is cos(lat) shorter
    _, e = geo.project(O, O.lat_deg, O.lon_deg + 1e-5)
    assert e == pytest.approx(R * math.pi / 180 * 1e-5 * math.cos(math.radians(O.lat_deg)), rel=1e-6)


def test_round_trip_and_altitude_sign():
    for ned in [(0.0, 0.0, 0.0), (12.5, -3.25, -2.0), (-400.0, 250.0, 10.0)]:
        lat, lon, alt = geo.global_from_ned(O, ned)
        assert alt == pytest.approx(O.alt_m - ned[2])
        assert geo.ned_from_global(O, lat, lon, alt) == pytest.approx(ned, abs=1e-7)
    assert geo.global_from_ned(O, (0, 0, -2.0))[2] == 490.0  # 2 m up is 2 m higher


def test_haversine_distance():
    assert geo.distance_m(0.0, 0.0, 0.0, 1.0) == pytest.approx(R * math.pi / 180, rel=1e-12)
    lat, lon = geo.reproject(O, 30.0, 40.0)
    assert geo.distance_m(O.lat_deg, O.lon_deg, lat, lon) == pytest.approx(50.0, rel=1e-6)


def test_parse_origin_names_the_problem():
    assert geo.parse_origin("47.1, 8.2, 500") == geo.GlobalOrigin(47.1, 8.2, 500.0)
    for bad, why in [("47,8", "three numbers"), ("a,b,c", "three numbers"), ("95,8,0", "latitude"),
                     ("47,181,0", "longitude"), ("47,8,nan", "finite"), ("47,8,20000", "altitude")]:
        with pytest.raises(ValueError, match=why):
            geo.parse_origin(bad)


def test_against_pyproj_when_installed():
    pyproj = pytest.importorskip("pyproj", reason="pyproj not installed: the pinned pyproj values above still run")
    p = pyproj.Proj(proj="aeqd", lat_0=O.lat_deg, lon_0=O.lon_deg, R=R, units="m")
    for lat, lon in [(47.41, 8.52), (47.3, 8.6), (47.397742, 8.545594)]:
        e, n = p(lon, lat)
        assert geo.project(O, lat, lon) == pytest.approx((n, e), abs=1e-6)
