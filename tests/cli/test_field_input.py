"""Bad operating areas, no-go zones and geofences through the real commands: each is refused with
one line that names the file and the place in it (exit code 2, no traceback, nothing written),
and the unusual but valid ones (holes, MultiPolygons, altitudes, a huge outline) are read.

Most cases are ``validate dive.waypoints --avoid BAD`` (fast); the geofence cases are also run
as ``validate dive.plan`` with the fence in the plan itself; ``--area``, ``plan``, ``export`` and
``upload`` are each checked on a few."""

from __future__ import annotations

import json
import math

import pytest
from cli_helpers import CROP, assert_clean_error, run
from conftest import export_bluerov2_dive

# A small square near the crop's south-west corner, clear of the exported dive's track.
W, E, S, N = -70.7395, -70.7390, 42.2450, 42.2454
RING = [[W, S], [E, S], [E, N], [W, N], [W, S]]
HOLE = [[-70.7394, 42.2451], [-70.7391, 42.2451], [-70.7391, 42.2453], [-70.7394, 42.2453],
        [-70.7394, 42.2451]]
QGC_RING = [[lat, lon] for lon, lat in RING[:-1]]  # QGroundControl: [lat, lon], not closed


def fc(*geoms, props=None):
    return {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": props or {"name": "moorings"}, "geometry": g}
        for g in geoms]}


def poly(coords):
    return {"type": "Polygon", "coordinates": coords}


def with_ring(k, value):
    """RING with position k replaced by ``value``."""
    r = [list(p) for p in RING]
    r[k] = value
    return fc(poly([r]))


def big_ring(n):
    pts = [[W + (E - W) * (0.5 + 0.5 * math.cos(2 * math.pi * i / n)),
            S + (N - S) * (0.5 + 0.5 * math.sin(2 * math.pi * i / n))] for i in range(n)]
    return fc(poly([pts + [pts[0]]]))


# (id, file content (an object is written as JSON, NaN allowed; str and bytes as they are),
#  fragments of the one-line message)
GEOJSON_CASES = [
    ("string-coordinates", with_ring(0, ["a", 1]),
     ["features[0].geometry.coordinates[0][0][0]", 'the string "a"', "must be numbers"]),
    ("numeric-strings", with_ring(1, ["-70.7", "42.2"]),
     ["coordinates[0][1][0]", 'the string "-70.7"', "must be numbers", "without the quotes"]),
    ("boolean-coordinate", with_ring(2, [True, 42.2]),
     ["coordinates[0][2][0]", "true (a boolean)", "must be numbers"]),
    ("null-coordinate", with_ring(2, [-70.7, None]),
     ["coordinates[0][2][1]", "is null", "must be numbers"]),
    ("nan-coordinate", with_ring(1, [math.nan, 42.2]),
     ["coordinates[0][1][0]", "NaN", "finite"]),
    ("infinity-coordinate", with_ring(1, [-70.7, math.inf]),
     ["coordinates[0][1][1]", "Infinity", "finite"]),
    ("huge-integer", "{\"type\": \"Polygon\", \"coordinates\": [[[1" + "0" * 400
     + ", 42], [-70.739, 42.245], [-70.738, 42.246], [-70.739, 42.246]]]}",
     ["coordinates[0][0][0]", "finite"]),
    ("one-number-position", with_ring(1, [-70.7]),
     ["coordinates[0][1]", "has 1 value(s)", "[lon, lat]"]),
    ("four-number-position", with_ring(1, [-70.7, 42.2, 0, 1]),
     ["coordinates[0][1]", "has 4 value(s)"]),
    ("null-position", with_ring(1, None), ["coordinates[0][1]", "is null", "not a position"]),
    ("lat-out-of-range", with_ring(1, [-70.7, 142.2]),
     ["coordinates[0][1]", "not lon/lat degrees", "EPSG:4326"]),
    ("lon-out-of-range", with_ring(1, [-270.7, 42.2]), ["coordinates[0][1]", "lon/lat"]),
    ("projected-metres", fc(poly([[[356500, 4678500], [356600, 4678500], [356600, 4678600],
                                   [356500, 4678500]]])), ["not lon/lat degrees"]),
    ("too-deep", fc(poly([[[p] for p in RING]])),
     ["coordinates[0][0]", "a list of lists", "brackets too many"]),
    ("too-shallow", fc(poly(RING)),
     ["coordinates[0][0]", "the number -70.7395", "brackets missing"]),
    ("much-too-shallow", fc(poly([W, S, E, N])),
     ["coordinates[0]", "not a list of positions"]),
    ("coordinates-string", fc(poly("[[-70.7, 42.2]]")),
     ["features[0].geometry.coordinates", "the string", "not a list of rings"]),
    ("coordinates-null", fc(poly(None)), ["geometry.coordinates", "is null"]),
    ("coordinates-missing", fc({"type": "Polygon"}), ["geometry.coordinates", "missing"]),
    ("empty-polygon", fc(poly([])), ["coordinates", "an empty list", "not a list of rings"]),
    ("empty-ring", fc(poly([[]])), ["coordinates[0]", "fewer than 3 distinct points (0)"]),
    ("two-points", fc(poly([[[W, S], [E, N], [W, S]]])),
     ["coordinates[0]", "fewer than 3 distinct points (2)"]),
    ("one-point-repeated", fc(poly([[[W, S]] * 5])), ["fewer than 3 distinct points (1)"]),
    ("collinear", fc(poly([[[W, S], [E, S], [-70.7385, S], [W, S]]])),
     ["coordinates[0]", "has no area", "one line"]),
    ("self-intersecting", fc(poly([[[W, S], [E, N], [E, S], [W, N], [W, S]]])),
     ["moorings (features[0].geometry.coordinates)", "not a valid polygon", "Self-intersection",
      "Check Validity"]),
    ("hole-outside-shell", fc(poly([RING, [[W - 0.01, S], [W - 0.009, S], [W - 0.009, N],
                                          [W - 0.01, S]]])), ["not a valid polygon", "Hole"]),
    ("bad-hole", fc(poly([RING, [[W, S], "x"]])),
     ["coordinates[1][1]", 'the string "x"', "not a position"]),
    ("empty-multipolygon", fc({"type": "MultiPolygon", "coordinates": []}),
     ["coordinates", "an empty list", "not a list of polygons"]),
    ("multipolygon-bad-part", fc({"type": "MultiPolygon", "coordinates": [[RING], [[RING[0]]]]}),
     ["coordinates[1][0]", "fewer than 3 distinct points"]),
    ("multipolygon-as-polygon", fc({"type": "MultiPolygon", "coordinates": [RING]}),
     ["coordinates[0][0][0]", "the number", "brackets missing"]),
    ("null-geometry", {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {}, "geometry": poly([RING])},
        {"type": "Feature", "properties": {"name": "wreck"}, "geometry": None}]},
     ["wreck (features[1].geometry) is null", "draw it, or delete the feature"]),
    ("missing-geometry", {"type": "Feature", "properties": None},
     ["geometry (geometry) is missing"]),
    ("point", fc({"type": "Point", "coordinates": [W, S]}),
     ["features[0].geometry", "is a Point", "polygons or multipolygons"]),
    ("linestring", fc({"type": "LineString", "coordinates": RING}),
     ["is a LineString", "Polygon or MultiPolygon"]),
    ("lowercase-type", fc({"type": "polygon", "coordinates": [RING]}), ["is a polygon;"]),
    ("type-not-a-string", fc({"type": ["Polygon"], "coordinates": [RING]}),
     ["features[0].geometry.type", "a list of 1", "not a GeoJSON type name"]),
    ("feature-not-object", {"type": "FeatureCollection", "features": ["zone"]},
     ["feature 1 (features[0])", 'the string "zone"', "not a GeoJSON object"]),
    ("feature-without-type",
     {"type": "FeatureCollection", "features": [{"geometry": poly([RING])}]},
     ["features[0]", "no 'type'"]),
    ("features-string", {"type": "FeatureCollection", "features": "all"},
     ["features is the string", "not a list of Features"]),
    ("features-null", {"type": "FeatureCollection", "features": None},
     ["features is null", "not a list of Features"]),
    ("no-features", {"type": "FeatureCollection", "features": []}, ["holds no polygon"]),
    ("empty-geometry-collection", fc({"type": "GeometryCollection", "geometries": []}),
     ["geometries", "an empty list"]),
    ("point-in-geometry-collection",
     fc({"type": "GeometryCollection", "geometries": [poly([RING]), {"type": "Point",
                                                                     "coordinates": [W, S]}]}),
     ["features[0].geometry.geometries[1]", "is a Point"]),
    ("top-level-list", [poly([RING])], ["holds a list of 1 at its top level", "FeatureCollection"]),
    ("top-level-number", 42, ["holds the number 42 at its top level"]),
    ("top-level-string", "\"zones\"", ["holds the string \"zones\" at its top level"]),
    ("top-level-null", "null", ["holds null at its top level"]),
    ("no-type", {"features": []}, ["not a GeoJSON object (no 'type')"]),
    ("plan-without-filetype", {"geoFence": {"polygons": []}},
     ["fileType is missing", "not a QGroundControl .plan"]),
    ("empty-file", "", ["the file is empty"]),
    ("whitespace-file", " \n\t\n", ["the file is empty"]),
    ("not-utf8", b"\xff\xfe{\x00}\x00", ["not UTF-8 text (byte 0xff at offset 0)"]),
    ("latin1", "{\"type\": \"Feature\", \"properties\": {\"name\": \"caf\xe9\"}}".encode("latin-1"),
     ["not UTF-8 text", "save it as UTF-8"]),
    ("truncated-json", json.dumps(fc(poly([RING])))[:-7], ["not valid JSON"]),
    ("nested-too-deep", "[" * 100000 + "]" * 100000, ["nested too deeply"]),
]

# geoFence values of a .plan, each bad
FENCE_CASES = [
    ("fence-string", "big", ["geoFence is the string \"big\"", "not an object"]),
    ("fence-list", [], ["geoFence is an empty list"]),
    ("polygons-string", {"polygons": "none", "circles": []},
     ["geoFence.polygons is the string", "not a list"]),
    ("polygon-entry-number", {"polygons": [3]},
     ["geofence polygon 1 (geoFence.polygons[0]) is the number 3"]),
    ("one-vertex", {"polygons": [{"inclusion": False, "polygon": [QGC_RING[0]]}]},
     ["geofence polygon 1 (geoFence.polygons[0].polygon)", "fewer than 3 distinct points (1)"]),
    ("one-number-vertex", {"polygons": [{"inclusion": False,
                                         "polygon": [QGC_RING[0], [42.2], QGC_RING[2]]}]},
     ["geoFence.polygons[0].polygon[1]", "has 1 value(s)", "[lat, lon]"]),
    ("polygon-as-string", {"polygons": [{"inclusion": False, "polygon": "42.24,-70.73"}]},
     ["geoFence.polygons[0].polygon", "the string", "not a list of positions [lat, lon]"]),
    ("polygon-missing", {"polygons": [{"inclusion": False}]},
     ["geoFence.polygons[0].polygon", "missing"]),
    ("string-vertices", {"polygons": [{"inclusion": False,
                                       "polygon": [[str(a), str(b)] for a, b in QGC_RING]}]},
     ["geoFence.polygons[0].polygon[0][0]", "the string \"42.245\"", "must be numbers"]),
    ("nan-vertex", {"polygons": [{"inclusion": False, "polygon": [[math.nan, W]] + QGC_RING}]},
     ["geoFence.polygons[0].polygon[0][0]", "NaN"]),
    ("vertex-out-of-range", {"polygons": [{"inclusion": False,
                                           "polygon": [[142.2, W]] + QGC_RING[1:]}]},
     ["geoFence.polygons[0].polygon[0]", "not lon/lat degrees", "[lat, lon]"]),
    ("self-intersecting-fence", {"polygons": [{"inclusion": False, "polygon": [
        [S, W], [N, E], [S, E], [N, W]]}]}, ["geofence polygon 1", "not a valid polygon"]),
    ("inclusion-string", {"polygons": [{"inclusion": "false", "polygon": QGC_RING}]},
     ["geoFence.polygons[0].inclusion", "the string \"false\"", "true", "false"]),
    ("circles-number", {"circles": 1}, ["geoFence.circles is the number 1", "not a list"]),
    ("radius-big", {"circles": [{"inclusion": False, "circle": {"center": [S, W],
                                                                "radius": "big"}}]},
     ["geofence circle 1 (geoFence.circles[0].circle.radius)", "the string \"big\"",
      "positive number"]),
    ("radius-negative", {"circles": [{"inclusion": False, "circle": {"center": [S, W],
                                                                     "radius": -5}}]},
     ["circle.radius", "the number -5", "positive"]),
    ("radius-zero", {"circles": [{"inclusion": False, "circle": {"center": [S, W], "radius": 0}}]},
     ["circle.radius", "positive"]),
    ("radius-missing", {"circles": [{"inclusion": False, "circle": {"center": [S, W]}}]},
     ["circle.radius", "missing"]),
    ("radius-infinite", {"circles": [{"inclusion": False, "circle": {"center": [S, W],
                                                                     "radius": math.inf}}]},
     ["circle.radius", "Infinity"]),
    ("radius-boolean", {"circles": [{"inclusion": False, "circle": {"center": [S, W],
                                                                    "radius": True}}]},
     ["circle.radius", "true (a boolean)"]),
    ("center-missing", {"circles": [{"inclusion": False, "circle": {"radius": 10}}]},
     ["geoFence.circles[0].circle.center", "missing", "not a position"]),
    ("center-string", {"circles": [{"inclusion": False, "circle": {"center": "here",
                                                                   "radius": 10}}]},
     ["circle.center", "the string \"here\""]),
    ("center-one-number", {"circles": [{"inclusion": False, "circle": {"center": [S],
                                                                       "radius": 10}}]},
     ["circle.center", "has 1 value(s)"]),
    ("center-out-of-range", {"circles": [{"inclusion": False, "circle": {"center": [S + 100, W],
                                                                         "radius": 10}}]},
     ["circle.center", "not lon/lat degrees"]),
    ("circle-null", {"circles": [{"inclusion": False, "circle": None}]},
     ["geoFence.circles[0].circle", "is null", "\"radius\""]),
]


def write(path, content):
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif isinstance(content, str):
        path.write_text(content, encoding="utf-8")
    else:
        path.write_text(json.dumps(content), encoding="utf-8")  # NaN and Infinity as Python has
    return path


@pytest.fixture(scope="module")
def dive(crop_path, tmp_path_factory):
    """The exported BlueROV2 dive as .waypoints and as a QGroundControl .plan (empty fence)."""
    folder = tmp_path_factory.mktemp("dive")
    waypoints = export_bluerov2_dive(crop_path, folder)
    plan = folder / "dive.plan"
    res = run("export", folder / "plan.geojson", "--bathy", crop_path, "--vehicle", "bluerov2",
              "-o", plan)
    assert res.exit_code == 0, res.output
    return {"waypoints": waypoints, "plan": plan, "folder": folder}


def validate(dive, *extra, mission=None):
    return run("validate", mission or dive["waypoints"], "--bathy", CROP, "--vehicle", "bluerov2",
               *extra)


def fence_plan(dive, path, fence):
    doc = json.loads(dive["plan"].read_text())
    doc["geoFence"] = fence
    return write(path, doc)


def no_traceback(res):
    assert "Traceback" not in res.output and "Traceback" not in res.stderr


@pytest.mark.parametrize("content, fragments", [pytest.param(c, f, id=i)
                                                for i, c, f in GEOJSON_CASES])
def test_a_bad_zone_file_is_one_line(dive, tmp_path, content, fragments):
    bad = write(tmp_path / "zones.geojson", content)
    res = validate(dive, "--avoid", bad)
    assert_clean_error(res, str(bad), *fragments)
    no_traceback(res)


@pytest.mark.parametrize("content, fragments", [
    pytest.param(c, f, id=i) for i, c, f in GEOJSON_CASES
    if i in ("string-coordinates", "null-geometry", "self-intersecting", "not-utf8",
             "top-level-list", "empty-multipolygon", "point")])
def test_a_bad_area_file_is_one_line(dive, tmp_path, content, fragments):
    bad = write(tmp_path / "area.geojson", content)
    res = validate(dive, "--area", bad)
    assert_clean_error(res, str(bad), *fragments)


@pytest.mark.parametrize("fence, fragments", [pytest.param(c, f, id=i)
                                              for i, c, f in FENCE_CASES])
def test_a_bad_geofence_is_one_line_as_avoid_and_in_the_plan(dive, tmp_path, fence, fragments):
    bad = fence_plan(dive, tmp_path / "fence.plan", fence)
    res = validate(dive, "--avoid", bad)
    assert_clean_error(res, str(bad), *fragments)
    no_traceback(res)
    # the plan's own geofence, checked when the plan is validated
    res = validate(dive, mission=bad)
    if isinstance(fence, dict):
        assert_clean_error(res, str(bad), *fragments)
    else:  # not an object: the .plan reader refuses it first
        assert_clean_error(res, str(bad), "geoFence: ", "is not an object", '"circles": []')
    no_traceback(res)


def test_what_is_not_a_zone_file_is_named(dive, tmp_path):
    shp = write(tmp_path / "zones.shp", b"\x00\x00\x27\x0a\xff\xfe" + bytes(94))
    assert_clean_error(validate(dive, "--avoid", shp), str(shp), "not UTF-8 text",
                       "looks like a shapefile", "GeoJSON")
    kml = write(tmp_path / "zones.kml", "<?xml version=\"1.0\"?><kml></kml>")
    assert_clean_error(validate(dive, "--avoid", kml), "not valid JSON", "looks like KML")
    folder = tmp_path / "zones"
    folder.mkdir()
    assert_clean_error(validate(dive, "--avoid", folder), str(folder), "is a directory")
    assert_clean_error(validate(dive, "--avoid", tmp_path / "nowhere.geojson"), "no such file")
    # a .plan whose fence has no exclusion: nothing to avoid in it
    empty = fence_plan(dive, tmp_path / "fence.plan", {"polygons": [], "circles": []})
    assert_clean_error(validate(dive, "--avoid", empty), "no exclusion polygon or circle")
    assert_clean_error(validate(dive, "--area", empty), "no inclusion polygon or circle")


def test_a_bad_geofence_given_as_area_is_one_line(dive, tmp_path):
    bad = fence_plan(dive, tmp_path / "fence.plan", {"polygons": [
        {"inclusion": True, "polygon": [QGC_RING[0], [42.2], QGC_RING[2]]}]})
    assert_clean_error(validate(dive, "--area", bad), "geoFence.polygons[0].polygon[1]")


def test_plan_and_export_write_nothing_for_a_bad_zone_file(tmp_path):
    bad = write(tmp_path / "zones.geojson", with_ring(0, ["a", 1]))
    out = tmp_path / "p.geojson"
    res = run("plan", CROP, "--vehicle", "bluerov2", "--budget", 300, "--iterations", 10,
              "--restarts", 1, "--avoid", bad, "-o", out)
    assert_clean_error(res, str(bad), "coordinates[0][0][0]")
    assert not out.exists()
    out = tmp_path / "dive.plan"
    res = run("export", CROP, "--vehicle", "bluerov2", "--budget", 300, "--iterations", 10,
              "--restarts", 1, "--avoid", bad, "-o", out)
    assert_clean_error(res, str(bad), "coordinates[0][0][0]")
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["zones.geojson"]


def test_export_of_a_plan_with_a_bad_area_writes_nothing(dive, tmp_path):
    bad = write(tmp_path / "area.geojson", fc(poly([[[W, S], [E, N], [W, S]]])))
    out = tmp_path / "dive.waypoints"
    res = run("export", dive["folder"] / "plan.geojson", "--bathy", CROP, "--vehicle",
              "bluerov2", "--area", bad, "-o", out)
    assert_clean_error(res, str(bad), "fewer than 3 distinct points")
    assert not out.exists()


def test_upload_refuses_a_bad_zone_file_before_connecting(dive, tmp_path):
    bad = write(tmp_path / "zones.geojson", fc(poly([[["-70.7", "42.2"]] * 4])))
    res = run("upload", dive["waypoints"], "--connect", "udpout:127.0.0.1:9", "--bathy", CROP,
              "--vehicle", "bluerov2", "--avoid", bad)
    assert_clean_error(res, str(bad), "must be numbers")


@pytest.mark.parametrize("content", [
    pytest.param(fc(poly([RING, HOLE])), id="hole"),
    pytest.param(fc({"type": "MultiPolygon", "coordinates": [[RING], [[[W, N + 0.0002],
                                                                      [E, N + 0.0002],
                                                                      [E, N + 0.0004],
                                                                      [W, N + 0.0002]]]]}),
                 id="multipolygon"),
    pytest.param(fc(poly([[p + [3.0] for p in RING]])), id="altitudes"),
    pytest.param(fc(poly([RING[:-1]])), id="ring-not-closed"),
    pytest.param(fc(poly([RING]), props=None), id="properties-null"),
    pytest.param({"type": "GeometryCollection", "geometries": [poly([RING])]},
                 id="geometry-collection"),
    pytest.param(poly([RING]), id="bare-geometry"),
    pytest.param("\ufeff" + json.dumps(fc(poly([RING]))), id="utf8-bom"),
    pytest.param(big_ring(50_000), id="50000-vertices"),
])
def test_unusual_but_valid_zone_files_are_read(dive, tmp_path, content):
    zones = write(tmp_path / "zones.geojson", content)
    res = validate(dive, "--avoid", zones)
    assert res.exit_code == 0, res.output
    assert "error:" not in res.stderr


def test_a_valid_geofence_with_a_circle_is_read(dive, tmp_path):
    good = fence_plan(dive, tmp_path / "fence.plan", {"version": 2, "polygons": [
        {"inclusion": False, "version": 1, "polygon": QGC_RING}], "circles": [
        {"inclusion": False, "version": 1, "circle": {"center": [S, W], "radius": 5}}]})
    res = validate(dive, mission=good)
    assert res.exit_code == 0, res.output
    assert "2 no-go zone(s)" in res.output
