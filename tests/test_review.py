"""`auvmission review`: a flown dive's logs against the mission it flew.

The dive: the Duxbury BlueROV2 ArduSub SITL flight. Its full logs (``../shared/data/flights/
duxbury_bluerov2/``, relative to the project root) are checked when present, against the numbers
its README gives (derived there from the harness's own record); the trimmed copies in
``tests/data/flights/`` (README.md there) are checked always, against counts made here with
pymavlink directly.
"""

from __future__ import annotations

import gzip
import json
import shutil
from pathlib import Path

import lxml.html
import numpy as np
import pytest
from click.testing import CliRunner
from pymavlink import mavutil, mavwp

from auvmission.cli.main import cli

ROOT = Path(__file__).resolve().parent.parent
FULL = ROOT.parent / "shared" / "data" / "flights" / "duxbury_bluerov2"
FULL_REL = "../shared/data/flights/duxbury_bluerov2"
LOCAL = ROOT / "tests" / "data" / "flights"
SAMPLE = ROOT / "samples" / "duxbury_hull_5m.tif"
MISSION = LOCAL / "mission_flown.waypoints"
#: What the flight's README says (t = 0 at AUTO).
NAV_ITEMS = 28
IMAGES = 950
DURATION_S = 1161.6  # AUTO -> MISSION_ITEM_REACHED 31 (surfaced)
LAND_START_S = 1139.0  # "Mission: 31 Land"
XTRACK_MAX_M = 0.30
DEPTH_ERROR_MAX_M = 0.10
#: A log without a reached message for the surfacing (dataflash, CSV) ends the dive at the
#: first position shallower than 0.5 m, about 2.5 s before ArduSub's own MISSION_ITEM_REACHED.
SURFACED_EARLY_S = 3.5


def _full(name: str) -> Path:
    p = FULL / name
    if not p.exists():
        pytest.skip(f"{p} is not here (the full flight logs); the trimmed copies in "
                    f"{LOCAL.relative_to(ROOT)} are checked instead")
    return p


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """One site cache for the module: the held-out fits are made once."""
    return tmp_path_factory.mktemp("site-cache")


def run(*args, cwd=None):
    import os

    old = os.getcwd()
    if cwd is not None:
        os.chdir(cwd)
    try:
        return CliRunner().invoke(cli, ["review", *[str(a) for a in args]])
    finally:
        os.chdir(old)


def review_json(tmp_path, log, *extra, name="review.json"):
    out = tmp_path / name
    res = run(log, "--mission", MISSION, "--json", out, *extra)
    assert res.exit_code == 0, res.output + res.stderr
    return json.loads(out.read_text()), res


# ---------------------------------------------------------------------- independent counts
def _tlog_facts(path):
    """Counted with pymavlink directly: the images, the reached items, the AUTO start and the
    surfacing (each at the last time_boot_ms received before it)."""
    conn = mavutil.mavlink_connection(str(path))
    images, reached, t_boot = set(), [], None
    auto = end = None
    while True:
        m = conn.recv_match()
        if m is None:
            break
        if hasattr(m, "time_boot_ms"):
            t_boot = m.time_boot_ms / 1000.0
        kind = m.get_type()
        if kind == "CAMERA_FEEDBACK":
            images.add(m.img_idx)
        elif kind == "MISSION_ITEM_REACHED":
            reached.append(m.seq)
            if m.seq == 31:
                end = t_boot
        elif kind == "HEARTBEAT" and auto is None and m.custom_mode == 3 \
                and m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
            auto = t_boot
    conn.close()
    return len(images), reached, end - auto


def _nav_items(path) -> int:
    wp = mavwp.MAVWPLoader()
    wp.load(str(path))
    nav = (16, 17, 18, 19, 21)
    return sum(1 for i in range(1, wp.count()) if wp.wp(i).command in nav)


def test_the_mission_file_has_28_nav_items_for_pymavlink():
    assert _nav_items(MISSION) == NAV_ITEMS
    if FULL.exists():
        assert _full("mission_flown.waypoints").read_bytes() == MISSION.read_bytes()


# ---------------------------------------------------------------------- the telemetry log
def _check_tlog_review(d, facts=None):
    assert d["progress"]["text"] == f"{NAV_ITEMS} of {NAV_ITEMS} NAV items"
    assert d["progress"]["not_reached"] == []
    assert d["images"]["taken"] == IMAGES
    assert abs(d["timing"]["duration_s"] - DURATION_S) < 0.3
    assert abs(d["timing"]["surfacing_started_s"] - LAND_START_S) < 0.3
    assert d["timing"]["end"].startswith("item 31 reached (MISSION_ITEM_REACHED")
    assert abs(d["track"]["xtrack_max_m"] - XTRACK_MAX_M) < 0.02
    assert abs(d["track"]["depth_error_max_m"] - DEPTH_ERROR_MAX_M) < 0.03
    assert len(d["legs"]) == NAV_ITEMS and all(leg["reached"] for leg in d["legs"])
    assert sum(leg["images"] for leg in d["legs"]) == IMAGES
    assert all(leg["time_s"] > 0 for leg in d["legs"])
    assert abs(sum(leg["time_s"] for leg in d["legs"]) - d["timing"]["duration_s"]) < 1e-6
    assert len(d["images"]["positions"]) == IMAGES
    # planned from the mission's camera commands (1 m, one image at once), as the validator
    # counts them
    assert d["images"]["planned_from"] == "the mission's camera commands"
    assert 900 < d["images"]["planned"] < 1000
    assert 80 < d["energy"]["used_wh"] < 100  # the SITL battery's energy_consumed
    if facts is not None:
        n_images, reached, duration = facts
        assert d["images"]["taken"] == n_images
        assert len(reached) == NAV_ITEMS
        assert abs(d["timing"]["duration_s"] - duration) < 0.3


def _check_page(html_path):
    text = html_path.read_text()
    doc = lxml.html.fromstring(text)
    assert doc.xpath('//meta[@name="viewport"]/@content') == \
        ["width=device-width, initial-scale=1"]
    assert "print-color-adjust: exact" in text
    assert "http://" not in text and "https://" not in text
    assert not doc.xpath("//script") and not doc.xpath("//link")
    assert all(s.startswith("data:") for s in doc.xpath("//@src | //@href"))
    assert len(doc.xpath("//svg")) == 2
    assert "28 of 28 NAV items" in doc.text_content()


@pytest.fixture(scope="module")
def full_review(tmp_path_factory, cache):
    """The command of the issue, run from the project root on the full telemetry log: (its
    result, its JSON, its page); None without the full logs."""
    if not (FULL / "flight.tlog").exists():
        return None
    tmp = tmp_path_factory.mktemp("full-review")
    html, out = tmp / "review.html", tmp / "review.json"
    res = run(f"{FULL_REL}/flight.tlog", "--mission", f"{FULL_REL}/mission_flown.waypoints",
              "--bathy", "samples/duxbury_hull_5m.tif", "--vehicle", "bluerov2", "-o", html,
              "--json", out, "--cache-dir", cache, cwd=ROOT)
    assert res.exit_code == 0, res.output + res.stderr
    return res, json.loads(out.read_text()), html


def _check_coverage(c):
    assert c["n_fits"] == 5 and len(c["flown"]["per_fit"]["m_k"]) == 5
    assert 0 < c["flown"]["m_c"] <= 1 and c["flown"]["m_k"] > 0
    assert c["unvisited_per_fit"] == [f["unvisited"] for f in c["fits"]]
    for f, mc in zip(c["fits"], c["flown"]["per_fit"]["m_c"]):
        # M_C is the share of the fit's clusters visited; the rest are listed
        assert f["visited"] / f["n_clusters"] == pytest.approx(mc)
        assert f["unvisited"] + f["visited"] == f["n_clusters"]
        assert len(f["clusters"]) == f["unvisited"]


def test_done_when_the_full_tlog(full_review):
    if full_review is None:
        _full("flight.tlog")
    res, d, html = full_review
    assert "waypoints: 28 of 28 NAV items" in res.output
    assert "images: 950 taken" in res.output
    _check_tlog_review(d)
    assert d["log"]["kind"] == "tlog"
    pr = d["prediction"]
    assert pr["verdict"] == "PASS" and pr["duration_s"] > d["timing"]["duration_s"]
    assert d["energy"]["predicted_wh"] == pr["energy_wh"]
    _check_coverage(d["coverage"])
    _check_page(html)


def test_the_trimmed_tlog_gives_the_same_review(tmp_path, cache, full_review):
    log = LOCAL / "flight_trimmed.tlog"
    d, res = review_json(tmp_path, log, "--bathy", SAMPLE, "--vehicle", "bluerov2",
                         "--cache-dir", cache, "-o", tmp_path / "review.html")
    _check_tlog_review(d, _tlog_facts(log))
    _check_coverage(d["coverage"])
    _check_page(tmp_path / "review.html")
    if full_review is not None:
        full = full_review[1]
        # the same positions, reached items and images: the same review (the trimmed log's
        # times between positions are interpolated over fewer messages)
        assert [leg["xtrack_max_m"] for leg in full["legs"]] == \
            pytest.approx([leg["xtrack_max_m"] for leg in d["legs"]], abs=1e-9)
        assert full["energy"]["used_wh"] == pytest.approx(d["energy"]["used_wh"], abs=0.05)
        assert full["timing"]["duration_s"] == pytest.approx(d["timing"]["duration_s"],
                                                             abs=0.1)
        assert full["coverage"]["flown"] == d["coverage"]["flown"]


def test_a_short_dive_leaves_clusters_unvisited(tmp_path, cache):
    """The first 200 s of the dive: most clusters of every fit unvisited, each with the cell
    of it nearest the track."""
    short = tmp_path / "short.csv"
    short.write_text("\n".join((LOCAL / "track_1hz.csv").read_text().splitlines()[:201]) + "\n")
    d, res = review_json(tmp_path, short, "--bathy", SAMPLE, "--vehicle", "bluerov2",
                         "--cache-dir", cache, "-o", tmp_path / "short.html")
    assert d["progress"]["reached"] < NAV_ITEMS and d["progress"]["not_reached"][-1] == 31
    assert d["timing"]["end"].startswith("the log's end")
    c = d["coverage"]
    _check_coverage(c)
    assert min(c["unvisited_per_fit"]) > 0
    assert c["flown"]["m_c"] < c["planned"]["m_c"]
    rows = [r for f in c["fits"] for r in f["clusters"]]
    assert all(r["distance_m"] is not None and r["distance_m"] >= 0 for r in rows)
    assert c["nearest_unvisited"]["distance_m"] == min(r["distance_m"] for r in rows)
    assert "clusters not visited" in res.output and "nearest unvisited cluster cell" in res.output
    page = lxml.html.fromstring((tmp_path / "short.html").read_text())
    assert len(page.xpath('//path[@fill="#c62828"]')) >= len(rows)


def test_json_alone_prints_the_review_on_stdout():
    res = run(LOCAL / "track_1hz.csv", "--mission", MISSION, "--json")
    assert res.exit_code == 0, res.stderr
    d = json.loads(res.stdout)
    assert d["progress"]["reached"] == NAV_ITEMS
    assert "28 of 28" in res.stderr


# ---------------------------------------------------------------------- the dataflash log
def _count_cam(path, tmp_path) -> int:
    plain = tmp_path / "counted.BIN"
    with gzip.open(path, "rb") as src, open(plain, "wb") as dst:
        shutil.copyfileobj(src, dst)
    conn = mavutil.mavlink_connection(str(plain))
    n = 0
    while conn.recv_match(type="CAM") is not None:
        n += 1
    conn.close()
    return n


@pytest.mark.parametrize("which", ["full", "trimmed"])
def test_the_dataflash_log_gives_the_same_counts(tmp_path, which):
    log = _full("flight.BIN.gz") if which == "full" else LOCAL / "flight_trimmed.BIN.gz"
    d, _ = review_json(tmp_path, log)
    assert d["log"]["kind"] == "dataflash" and d["log"]["firmware"].startswith("ArduSub V4.1.2")
    assert d["progress"]["text"] == "28 of 28 NAV items"
    assert d["images"]["taken"] == IMAGES
    if which == "trimmed":
        assert _count_cam(log, tmp_path) == IMAGES
    # the surfacing has no message in a dataflash log: it ends at the surface
    assert d["timing"]["end"] == "item 31 reached (surfaced)"
    assert DURATION_S - SURFACED_EARLY_S < d["timing"]["duration_s"] < DURATION_S
    assert abs(d["timing"]["surfacing_started_s"] - LAND_START_S) < 0.1
    assert abs(d["track"]["xtrack_max_m"] - XTRACK_MAX_M) < 0.02
    assert abs(d["track"]["depth_error_max_m"] - DEPTH_ERROR_MAX_M) < 0.03
    assert d["energy"]["used_wh"] is None  # LOG_BITMASK 33030 logs no battery


# ---------------------------------------------------------------------- the navigation CSV
@pytest.mark.parametrize("which", ["full", "1hz"])
def test_the_track_csv_gives_the_same_cross_track_errors(tmp_path, which):
    log = _full("track.csv") if which == "full" else LOCAL / "track_1hz.csv"
    d, _ = review_json(tmp_path, log)
    assert d["log"]["kind"] == "navlog" and d["images"]["taken"] is None
    assert d["progress"]["text"] == "28 of 28 NAV items"
    assert [i["how"] for i in d["progress"]["items"][:-1]] == ["mission_current"] * 27
    assert d["timing"]["end"] == "item 31 reached (surfaced)"
    assert DURATION_S - SURFACED_EARLY_S - 1.0 < d["timing"]["duration_s"] < DURATION_S
    tol = 0.01 if which == "full" else 0.03  # 1 Hz misses some of the extremes
    assert abs(d["track"]["xtrack_max_m"] - XTRACK_MAX_M) < tol
    assert abs(d["track"]["depth_error_max_m"] - DEPTH_ERROR_MAX_M) < tol
    by_leg = [leg["xtrack_max_m"] for leg in d["legs"]]
    assert max(by_leg) == pytest.approx(d["track"]["xtrack_max_m"])
    if which == "full":
        # the same magnitudes as the telemetry log's, leg by leg
        tlog, _ = review_json(tmp_path, LOCAL / "flight_trimmed.tlog", name="tlog.json")
        assert by_leg == pytest.approx([leg["xtrack_max_m"] for leg in tlog["legs"]], abs=0.03)


def test_a_csv_of_positions_only_reaches_the_waypoints_by_position(tmp_path):
    """time_s, lat, lon, depth_m and nothing else: the items are reached where the vehicle
    comes within its waypoint radius."""
    lines = (LOCAL / "track_1hz.csv").read_text().splitlines()
    head = lines[0].split(",")
    cols = [head.index(c) for c in ("t_auto_s", "lat", "lon", "depth_m")]
    rows = ["time_s,lat,lon,depth_m"] + [",".join(r.split(",")[c] for c in cols)
                                         for r in lines[1:]]
    nav = tmp_path / "nav.csv"
    nav.write_text("\n".join(rows) + "\n")
    d, _ = review_json(tmp_path, nav, "--vehicle", "bluerov2")
    assert d["progress"]["reached"] == NAV_ITEMS
    assert {i["how"] for i in d["progress"]["items"]} == {"position"}
    assert d["track"]["xtrack_max_m"] < 0.5


def test_a_log_cut_short_reviews_what_was_flown(tmp_path):
    cut = tmp_path / "cut.tlog"
    cut.write_bytes((LOCAL / "flight_trimmed.tlog").read_bytes()[:200_000])
    d, _ = review_json(tmp_path, cut)
    reached = d["progress"]["reached"]
    assert 0 < reached < NAV_ITEMS and d["progress"]["not_reached"][-1] == 31
    assert d["timing"]["end"] == "the log's end, still in AUTO, before the last item"
    assert [leg["reached"] for leg in d["legs"]] == [True] * reached + [False] * (28 - reached)
    assert 0 < d["images"]["taken"] < IMAGES
    assert d["track"]["depth_error_max_m"] < 0.2  # the leg being flown when the log ends


# ---------------------------------------------------------------------- campaign's reader
def test_flown_track_for_campaign_prior():
    from auvmission.core.geo import to_lonlat
    from auvmission.review import flown_track, is_flight_log

    tracks = {}
    for name in ("flight_trimmed.tlog", "flight_trimmed.BIN.gz", "track_1hz.csv"):
        assert is_flight_log(LOCAL / name)
        xy = flown_track(LOCAL / name, "EPSG:32619")
        assert xy.ndim == 2 and xy.shape[1] == 2 and len(xy) > 100
        lon, lat = to_lonlat("EPSG:32619", xy[:, 0], xy[:, 1])
        assert np.allclose(lat, 42.2487, atol=0.002) and np.allclose(lon, -70.718, atol=0.003)
        tracks[name] = xy
    # a geographic CRS gives lon, lat (as campaign's reader of --prior tracks takes them)
    ll = flown_track(LOCAL / "track_1hz.csv", "EPSG:4326")
    assert np.allclose(ll, np.column_stack(to_lonlat("EPSG:32619", *tracks["track_1hz.csv"].T)),
                       atol=1e-7)
    length = {k: float(np.hypot(*np.diff(v, axis=0).T).sum()) for k, v in tracks.items()}
    assert all(980 < v < 1010 for v in length.values()), length
    assert not is_flight_log(MISSION)
    assert not is_flight_log(ROOT / "samples" / "duxbury_launch_points.csv")


# ---------------------------------------------------------------------- bad inputs
def _one_line_error(res, *words):
    assert res.exit_code == 2, (res.exit_code, res.output, res.stderr)
    assert "Traceback" not in res.output + res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    for w in words:
        assert w in lines[0], lines[0]


def test_bad_inputs_are_one_line_errors(tmp_path):
    bad = tmp_path / "garbage.tlog"
    bad.write_bytes(b"not a log at all\n" * 10)
    _one_line_error(run(bad, "--mission", MISSION), "not a MAVLink telemetry log")
    binary = tmp_path / "image.BIN"
    binary.write_bytes(SAMPLE.read_bytes()[:5000])
    _one_line_error(run(binary, "--mission", MISSION), "not an ArduPilot dataflash log")
    notgz = tmp_path / "flight.BIN.gz"
    notgz.write_bytes(gzip.compress(b"plain words, no dataflash"))
    _one_line_error(run(notgz, "--mission", MISSION), "not an ArduPilot dataflash log")
    cut = tmp_path / "cut.BIN.gz"
    cut.write_bytes((LOCAL / "flight_trimmed.BIN.gz").read_bytes()[:20])
    _one_line_error(run(cut, "--mission", MISSION), "gzip")
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    _one_line_error(run(empty, "--mission", MISSION), "empty")
    csv = tmp_path / "log.csv"
    csv.write_text("time_s,lat,lon\n0,42.2,-70.7\n")
    _one_line_error(run(csv, "--mission", MISSION), "depth_m")
    _one_line_error(run(tmp_path / "missing.tlog", "--mission", MISSION), "no such log file")
    log = LOCAL / "flight_trimmed.BIN.gz"
    _one_line_error(run(log, "--mission", MISSION, "--bathy", SAMPLE), "--bathy needs --vehicle")
    # a mission the vehicle did not fly: another file, one waypoint moved, a COLA2 mission
    other = ROOT / "tests" / "data" / "missions" / "pymavlink_saved.waypoints"
    _one_line_error(run(log, "--mission", other), "give the mission file that was uploaded")
    moved = tmp_path / "moved.waypoints"
    moved.write_text(MISSION.read_text().replace("42.248837661", "42.248937661"))
    _one_line_error(run(log, "--mission", moved), "item 5 is 11.1 m from its place")
    cola2 = ROOT / "tests" / "data" / "missions" / "cola2_v2_iquaview.xml"
    _one_line_error(run(log, "--mission", cola2), "not a MAVLink mission")
    _one_line_error(run(LOCAL / "track_1hz.csv", "--mission", other), "never comes within")
    manual = tmp_path / "manual.csv"
    manual.write_text((LOCAL / "track_1hz.csv").read_text().replace(",AUTO,", ",MANUAL,"))
    _one_line_error(run(manual, "--mission", MISSION), "never armed in AUTO")
    # outputs: never over an input, never over a file without --overwrite
    _one_line_error(run(log, "--mission", MISSION, "-o", MISSION), "same file")
    kept = tmp_path / "kept.html"
    kept.write_text("mine")
    _one_line_error(run(log, "--mission", MISSION, "-o", kept), "--overwrite")
    assert kept.read_text() == "mine"
