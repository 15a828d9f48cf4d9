"""The checked zones are part of the record: the validator's report, `validate`'s text and
--json, the HTML pre-dive report and the `plan` / `export` summaries name the operating area and
every no-go zone the track was checked against (its file, that file's SHA-256, the buffer) and
the track's least clearance from each, exact on the replayed track (turn arcs included)."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest
import shapely
from click.testing import CliRunner
from lxml import html as lhtml
from shapely.geometry import LineString, Polygon

from auvmission.cli.main import cli
from auvmission.core.geo import to_lonlat
from auvmission.core.io import sha256_file
from auvmission.formats import read
from auvmission.motion.field import FieldGeometry, field_geometry
from auvmission.planners.plan import SurveyPlan
from auvmission.predive.validate import bathymetry_for_mission, validate_file
from auvmission.terrain.bathymetry import Bathymetry
from auvmission.vehicle.profile import load_vehicle

CROP = Path(__file__).resolve().parent / "data" / "duxbury_hull_5m_200x200.tif"
NONE_GIVEN = "no operating area or no-go zones given"


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def bathy():
    return Bathymetry.open(CROP)


def lonlat(bathy, x, y):
    lon, lat = to_lonlat(bathy.crs, np.array([x]), np.array([y]))
    return float(lat[0]), float(lon[0])


def box(x, y, w, h):
    return [(x, y), (x + w, y), (x + w, y + h), (x, y + h)]


def polygon_file(path, bathy, rings_xy, names):
    feats = []
    for name, ring in zip(names, rings_xy):
        pts = [lonlat(bathy, x, y)[::-1] for x, y in ring]
        feats.append({"type": "Feature", "properties": {"name": name},
                      "geometry": {"type": "Polygon", "coordinates": [pts + [pts[0]]]}})
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    return path


def csv_mission(path, bathy, pts_xy):
    rows = []
    for i, (x, y) in enumerate(pts_xy):
        lat, lon = lonlat(bathy, x, y)
        rows.append({"seq": i, "lat": f"{lat:.9f}", "lon": f"{lon:.9f}", "crs": "EPSG:4326",
                     "mode": "altitude", "depth_m": "", "altitude_m": 3.0, "speed_m_s": 1.0,
                     "kind": "survey"})
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return path


@pytest.fixture(scope="module")
def site(bathy, tmp_path_factory):
    """A mission with a turn, an operating area, a zone 60 m beside its second leg and one far
    off, each zone in its own file."""
    folder = tmp_path_factory.mktemp("checked")
    x0, y0, _, _ = bathy.bounds
    mission = csv_mission(folder / "dive.csv", bathy,
                          [(x0 + 300, y0 + 300), (x0 + 400, y0 + 300), (x0 + 400, y0 + 380)])
    area = polygon_file(folder / "area.geojson", bathy, [box(x0 + 60, y0 + 60, 880, 880)],
                        ["site"])
    near = polygon_file(folder / "near.geojson", bathy, [box(x0 + 460, y0 + 300, 50, 50)],
                        ["mooring"])
    far = polygon_file(folder / "far.geojson", bathy, [box(x0 + 800, y0 + 800, 60, 60)],
                       ["wreck"])
    return {"folder": folder, "x0": x0, "y0": y0, "mission": mission, "area": area,
            "near": near, "far": far}


@pytest.fixture(scope="module")
def checked(site, bathy):
    """The validate command with the area and both zones: its text, JSON and HTML report."""
    folder = site["folder"]
    js, page = folder / "r.json", folder / "r.html"
    res = run("validate", site["mission"], "--bathy", CROP, "--vehicle", "sparus2",
              "--area", site["area"], "--avoid", site["near"], "--avoid", site["far"],
              "--avoid-buffer", 10, "--json", js, "--report", page)
    assert res.exit_code == 0, res.output
    return res.output, json.loads(js.read_text()), page.read_text()


def replayed(site, bathy):
    """The validator's report through the API, and the field it was checked against."""
    m = read(site["mission"])
    b = bathymetry_for_mission(m, CROP)
    fg = field_geometry(b.crs, area=str(site["area"]),
                        avoid=[str(site["near"]), str(site["far"])], buffer_m=10.0)
    return validate_file(site["mission"], b, load_vehicle("sparus2"), mission=m, field=fg), fg


def test_the_report_lists_the_area_and_both_zones_with_exact_distances(site, bathy):
    rep, fg = replayed(site, bathy)
    rec = rep.field
    track = LineString(np.column_stack([rep.profile.x, rep.profile.y]))
    # the area: the least distance of the track inside its boundary (240 m: the start)
    assert rec["area"]["source"] == str(site["area"])
    assert rec["area"]["sha256"] == sha256_file(site["area"])
    want = track.distance(fg.area.boundary)
    assert track.within(fg.area) and rec["area"]["clearance_m"] == pytest.approx(want, abs=1e-3)
    assert want == pytest.approx(240.0, abs=0.01)
    zones = {z["name"]: z for z in rec["zones"]}
    assert list(zones) == ["mooring", "wreck"]
    for z, path in zip(fg.zones, (site["near"], site["far"])):
        r = zones[z.name]
        assert r["source"] == str(path) and r["sha256"] == sha256_file(path)
        assert r["buffer_m"] == 10.0
        d = shapely.distance(track, z.geometry)
        assert r["distance_m"] == pytest.approx(d, abs=1e-3)
        assert r["clearance_m"] == pytest.approx(d - 10.0, abs=1e-3)
    # the mooring is 60 m beside the straight second leg; the wreck hundreds of metres off
    assert zones["mooring"]["distance_m"] == pytest.approx(60.0, abs=0.01)
    far = Polygon(box(site["x0"] + 800, site["y0"] + 800, 60, 60))
    assert zones["wreck"]["distance_m"] == pytest.approx(track.distance(far), abs=0.01)
    assert zones["wreck"]["distance_m"] > 400
    # the text says it in a short section
    text = rep.to_text()
    assert "checked against:" in text
    assert (f"operating area ({site['area']}, sha256 {sha256_file(site['area'])[:12]}...): "
            f"track at least {want:.1f} m inside its boundary") in text
    assert (f"no-go zone 'mooring' ({site['near']}, sha256 {sha256_file(site['near'])[:12]}...)"
            f": track 50.0 m from its 10 m buffer") in text
    assert f"no-go zone 'wreck' ({site['far']}, sha256 {sha256_file(site['far'])[:12]}" in text


def test_validate_text_and_json_have_them(site, bathy, checked):
    out, doc, _ = checked
    rep, _ = replayed(site, bathy)
    assert doc["field"] == json.loads(json.dumps(rep.field))
    assert [z["name"] for z in doc["field"]["zones"]] == ["mooring", "wreck"]
    assert doc["field"]["area"]["sha256"] == sha256_file(site["area"])
    assert "checked against:" in out and "no-go zone 'mooring'" in out
    assert "no-go zone 'wreck'" in out and "track 50.0 m from its 10 m buffer" in out


def test_the_html_report_has_them(site, checked):
    """The appendix's table of the files checked names the area and each zone, with its path,
    its SHA-256 and the track's buffer, distance and clearance (exact in data-value)."""
    _, doc, page = checked
    tree = lhtml.fromstring(page)
    (h2,) = [h for h in tree.iter("h2") if h.text_content() == "Files checked, with their SHA-256"]
    (table,) = tree.xpath("//table[@class='files']")
    rows = [r for r in table.xpath(".//tr")[1:]
            if r.xpath("./td")[0].text_content().startswith(("operating area", "no-go zone"))]
    assert len(rows) == 3
    names = [r.xpath("./td")[0].text_content() for r in rows]
    assert names[0].startswith("operating area") and names[1:] == ["no-go zone: mooring",
                                                                    "no-go zone: wreck"]
    recs = [doc["field"]["area"]] + doc["field"]["zones"]
    for row, rec, path in zip(rows, recs, (site["area"], site["near"], site["far"])):
        cells = row.xpath("./td")
        assert cells[1].text_content() == str(path)
        assert cells[2].text_content() == sha256_file(path) == rec["sha256"]
        values = {e.get("data-value") for e in row.xpath(".//*[@data-value]")}
        assert json.dumps(rec["clearance_m"]) in values


def test_without_a_field_the_record_says_none_given(site, tmp_path):
    js, page = tmp_path / "r.json", tmp_path / "r.html"
    res = run("validate", site["mission"], "--bathy", CROP, "--vehicle", "sparus2",
              "--json", js, "--report", page)
    assert res.exit_code == 0, res.output
    assert f"checked against: {NONE_GIVEN}" in res.output
    assert json.loads(js.read_text())["field"] == {"area": None, "zones": []}
    text = lhtml.fromstring(page.read_text()).text_content()
    assert NONE_GIVEN in text


def test_a_plan_records_the_sources_and_hashes(site, bathy, tmp_path):
    fg = field_geometry(bathy.crs, area=str(site["area"]),
                        avoid=[str(site["near"]), str(site["far"])], buffer_m=10.0)
    x0, y0 = site["x0"], site["y0"]
    plan = SurveyPlan(np.array([[x0 + 300, y0 + 300], [x0 + 400, y0 + 300]]), bathy.crs,
                      field_record=fg.to_record())
    path = plan.save(tmp_path / "p.geojson")
    rec = json.loads(path.read_text())["features"][0]["properties"]["field"]
    assert rec["area_source"] == str(site["area"])
    assert rec["area_sha256"] == sha256_file(site["area"])
    assert [(z["name"], z["source"], z["sha256"]) for z in rec["zones"]] == [
        ("mooring", str(site["near"]), sha256_file(site["near"])),
        ("wreck", str(site["far"]), sha256_file(site["far"]))]
    back = SurveyPlan.load(path).field_geometry()
    assert isinstance(back, FieldGeometry)
    assert back.area_sha256 == fg.area_sha256
    assert [(z.source, z.sha256) for z in back.zones] == [(z.source, z.sha256) for z in fg.zones]
    # what it was checked against reads the same from the plan's record as from the files
    xy = np.column_stack([np.linspace(x0 + 300, x0 + 400, 11), np.full(11, y0 + 300)])
    a, b = fg.checked(xy), back.checked(xy)
    assert a["zones"][0]["sha256"] == b["zones"][0]["sha256"]
    assert a["area"]["clearance_m"] == pytest.approx(b["area"]["clearance_m"], abs=1e-3)


def test_plan_and_export_summaries_list_them(site, tmp_path):
    out = tmp_path / "p.geojson"
    res = run("plan", CROP, "--vehicle", "sparus2", "--budget", 500, "--iterations", 200,
              "--restarts", 1, "--area", site["area"], "--avoid", site["near"],
              "--avoid", site["far"], "-o", out)
    assert res.exit_code == 0, res.output
    lines = res.output.splitlines()
    (i,) = [k for k, ln in enumerate(lines) if ln.startswith("  checked against")]
    assert "operating area (" in lines[i] and sha256_file(site["area"])[:12] in lines[i]
    assert "no-go zone 'mooring'" in lines[i + 1] and "no-go zone 'wreck'" in lines[i + 2]
    assert re.search(r"track -?\d+\.\d m (from|inside) its 10 m buffer", lines[i + 1])
    dive = tmp_path / "dive.xml"
    res = run("export", out, "--vehicle", "sparus2", "-o", dive)
    assert res.exit_code == 0, res.output
    assert res.output.count("checked against") == 1
    assert "no-go zone 'mooring'" in res.output and sha256_file(site["near"])[:12] in res.output
