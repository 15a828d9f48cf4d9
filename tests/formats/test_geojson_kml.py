import json

import pytest
from lxml import etree

from auvmission import formats
from auvmission.core.errors import MissionFormatError
from auvmission.formats import geojson, kml

from mission_samples import assert_same_mission, random_mission

KML = "{http://www.opengis.net/kml/2.2}"


def test_geojson_is_rfc7946_lonlat_with_waypoint_properties():
    m = random_mission(0)
    doc = json.loads(geojson.write_text(m))
    assert doc["type"] == "FeatureCollection"
    line, *points = doc["features"]
    assert line["geometry"]["type"] == "LineString"
    assert line["properties"]["crs"] == m.crs and line["properties"]["n_waypoints"] == len(m.waypoints)
    assert len(line["geometry"]["coordinates"]) == len(m.waypoints)
    assert len(points) == len(m.waypoints)
    for f, w in zip(points, m.waypoints):
        lon, lat = f["geometry"]["coordinates"]
        assert lon == pytest.approx(w.lon, abs=1e-9) and lat == pytest.approx(w.lat, abs=1e-9)
        p = f["properties"]
        assert {"seq", "kind", "mode", "depth_m", "altitude_m", "speed_m_s", "tolerance_m",
                "along_track_m", "eta_s"} <= set(p)
        assert p["mode"] == w.mode and p["kind"] == w.kind
    assert "crs" not in doc  # RFC 7946 has no crs member


@pytest.mark.parametrize("seed", range(5))
def test_geojson_round_trip(seed):
    m = random_mission(seed, extra_transits=True, mid_surface=seed == 3)
    back = geojson.read_text(geojson.write_text(m), "r.geojson")
    assert back.source_format == "geojson" and back.crs == m.crs and back.name == m.name
    assert_same_mission(m, back)


def test_geojson_reader_errors():
    good = json.loads(geojson.write_text(random_mission(1)))
    with pytest.raises(MissionFormatError, match="line"):
        geojson.read_text(json.dumps(good)[:300], "cut.geojson")
    bad = json.loads(json.dumps(good))
    bad["features"][2]["properties"]["mode"] = "hover"
    with pytest.raises(MissionFormatError, match=r"features\[2\]\.properties\.mode"):
        geojson.read_text(json.dumps(bad), "bad.geojson")
    bad = json.loads(json.dumps(good))
    bad["features"] = bad["features"][:1]
    with pytest.raises(MissionFormatError, match="no waypoint Points"):
        geojson.read_text(json.dumps(bad), "bad.geojson")
    with pytest.raises(MissionFormatError, match="FeatureCollection"):
        geojson.read_text("[]", "bad.geojson")


def test_kml_written_with_the_kml_namespace():
    m = random_mission(2)
    root = etree.fromstring(kml.write_text(m).encode())
    assert root.tag == f"{KML}kml"
    pms = root.findall(f"{KML}Document/{KML}Placemark")
    assert len(pms) == len(m.waypoints) + 1
    coords = pms[0].find(f"{KML}LineString/{KML}coordinates").text.split()
    assert len(coords) == len(m.waypoints)
    lon, lat, _ = (float(v) for v in coords[1].split(","))
    assert lon == pytest.approx(m.waypoints[1].lon, abs=1e-9)
    assert lat == pytest.approx(m.waypoints[1].lat, abs=1e-9)
    data = {d.get("name"): d.find(f"{KML}value").text for d in pms[2].iter(f"{KML}Data")}
    assert data["mode"] == m.waypoints[1].mode and data["kind"] == m.waypoints[1].kind


@pytest.mark.parametrize("seed", range(5))
def test_kml_round_trip(seed):
    m = random_mission(seed, extra_transits=True)
    back = kml.read_text(kml.write_text(m), "r.kml")
    assert back.source_format == "kml" and back.crs == m.crs
    assert_same_mission(m, back)


def test_kml_reader_errors_name_the_line():
    text = kml.write_text(random_mission(3))
    with pytest.raises(MissionFormatError, match="line"):
        kml.read_text(text[: len(text) // 2], "cut.kml")
    bad = text.replace("<value>survey</value>", "<value>sightseeing</value>", 1)
    with pytest.raises(MissionFormatError, match=r"Data kind \(line \d+\)"):
        kml.read_text(bad, "bad.kml")
    with pytest.raises(MissionFormatError, match="no waypoint placemarks"):
        kml.read_text('<kml xmlns="http://www.opengis.net/kml/2.2"><Document/></kml>', "e.kml")


def test_map_formats_are_never_refused_for_a_vehicle():
    from auvmission.vehicle.profile import load_vehicle
    m = random_mission(4, modes=("altitude",))
    for fmt in ("geojson", "kml"):
        formats.check_vehicle_can_take(m, fmt, load_vehicle("bluerov2"))
