import csv as stdcsv
import io

import pytest

from auvmission import formats
from auvmission.core.errors import InputError, MissionFormatError
from auvmission.formats import csv as mcsv

from mission_samples import DATA, assert_same_mission, random_mission

COLUMNS = ("crs", "depth_m", "altitude_m", "mode", "speed_m_s", "along_track_m", "eta_s")


def _table(text):
    return list(stdcsv.DictReader(io.StringIO(text)))


def test_latlon_default_has_header_and_crs_on_every_row():
    m = random_mission(0)
    text = mcsv.write_text(m)
    rows = _table(text)
    assert len(rows) == len(m.waypoints)
    assert set(COLUMNS) | {"lat", "lon", "seq", "kind", "tolerance_m", "imaged"} == set(rows[0])
    assert all(r["crs"] == "EPSG:4326" for r in rows)
    for r, w in zip(rows, m.waypoints):
        assert len(r["lat"].split(".")[1]) == 9
        assert float(r["lat"]) == pytest.approx(w.lat, abs=1e-9)
        assert r["mode"] == w.mode
        assert (r["depth_m"] == "") == (w.depth_m is None)
        assert (r["altitude_m"] == "") == (w.altitude_m is None)
        assert float(r["eta_s"]) == pytest.approx(w.eta_s, abs=1e-4)


@pytest.mark.parametrize("crs, epsg", [("utm", "EPSG:32619"), ("EPSG:32619", "EPSG:32619"),
                                       ("EPSG:32618", "EPSG:32618"), ("EPSG:3857", "EPSG:3857")])
def test_projected_columns(crs, epsg):
    m = random_mission(1)
    rows = _table(mcsv.write_text(m, crs=crs))
    assert "easting_m" in rows[0] and "northing_m" in rows[0] and "lat" not in rows[0]
    assert {r["crs"] for r in rows} == {epsg}
    if epsg == m.crs:
        assert float(rows[3]["easting_m"]) == pytest.approx(m.waypoints[3].x, abs=1e-3)


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("crs", ["latlon", "utm", "EPSG:32618"])
def test_round_trip(seed, crs):
    m = random_mission(seed, extra_transits=True, mid_surface=seed == 2)
    back = mcsv.read_text(mcsv.write_text(m, crs=crs), "r.csv")
    assert back.source_format == "csv"
    assert_same_mission(m, back, xy=crs != "EPSG:32618")
    if crs == "utm":
        assert back.crs == m.crs


def test_write_option_through_the_registry(tmp_path):
    m = random_mission(2)
    formats.write(m, tmp_path / "a.csv", crs="utm")
    assert "easting_m" in (tmp_path / "a.csv").read_text().splitlines()[0]
    with pytest.raises(InputError, match="crs"):
        mcsv.write_text(m, crs="EPSG:999999")
    with pytest.raises(InputError, match="geographic"):
        mcsv.write_text(m, crs="EPSG:4258")
    with pytest.raises(InputError, match="does not apply"):
        formats.write(m, tmp_path / "a.xml", crs="utm")


def test_reads_hand_written_csv():
    m = formats.read(DATA / "handwritten.csv")
    assert [w.mode for w in m.waypoints] == ["surface", "depth", "depth", "depth", "surface"]
    assert [w.kind for w in m.waypoints] == ["start", "transit", "survey", "survey", "end"]
    assert m.waypoints[2].depth_m == 22.5
    assert m.crs == "EPSG:32619"


HEAD = "seq,kind,mode,lat,lon,crs,depth_m,altitude_m,speed_m_s,tolerance_m,along_track_m,eta_s\n"
ROW = "0,start,surface,41.5,-69.0,EPSG:4326,0.0,,1.0,2.0,0.0,0.0\n"


@pytest.mark.parametrize("text, match", [
    (HEAD + ROW + "1,survey,depth,41.5,-69.0,EPSG:4326,abc,,1,2,0,0\n", "line 3: depth_m 'abc'"),
    (HEAD + ROW + "1,survey,depth,41.5,-69.0,EPSG:32619,10,,1,2,0,0\n", "line 3: crs"),
    (HEAD + ROW + "1,survey,depth,41.5,-69.0\n", "line 3: 5 fields"),
    (HEAD + ROW + "1,survey,dive,41.5,-69.0,EPSG:4326,10,,1,2,0,0\n", "line 3: mode 'dive'"),
    (HEAD + ROW + "1,survey,depth,41.5,-69.0,EPSG:4326,,,1,2,0,0\n", "line 3: depth mode"),
    (HEAD + ROW + "1,survey,depth,141.5,-69.0,EPSG:4326,5,,1,2,0,0\n", "line 3: .*latitude"),
    ("name,value\nx,1\n", "line 1"),
    ("easting_m,northing_m,depth_m\n1,2,3\n", "crs column"),
    (HEAD, "no waypoint rows"),
    ("", "empty"),
])
def test_reader_errors_name_the_line(text, match):
    with pytest.raises(MissionFormatError, match=match):
        mcsv.read_text(text, "bad.csv")
