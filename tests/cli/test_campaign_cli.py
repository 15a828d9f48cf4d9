"""``auvmission campaign`` end to end on the Duxbury crop."""

from __future__ import annotations

import json

import numpy as np
import pytest
from lxml import etree

from auvmission import formats
from auvmission.terrain.bathymetry import Bathymetry
from auvmission.planners.plan import SurveyPlan

from cli_helpers import CROP, assert_clean_error, run

FAST = ("--budget", 600, "--iterations", 60, "--restarts", 1, "--planner", "rrt")


@pytest.fixture(scope="module")
def bathy():
    return Bathymetry.open(CROP)


@pytest.fixture(scope="module")
def launches(bathy):
    """Two launch points (lat, lon) in open water of the crop."""
    pts = []
    for e, n in ((356700.0, 4679000.0), (357100.0, 4678700.0)):
        lon, lat = bathy.xy_to_lonlat([e], [n])
        pts.append(f"{float(lat[0]):.7f},{float(lon[0]):.7f}")
    return pts


@pytest.fixture(scope="module")
def done(tmp_path_factory, launches):
    out = tmp_path_factory.mktemp("camp") / "campaign"
    res = run("campaign", CROP, "--vehicle", "sparus2", "--dives", 2, *FAST,
              "--launch", launches[0], "--launch", launches[1], "-o", out)
    return res, out


def test_campaign_writes_every_file_and_exits_0(done, launches):
    res, out = done
    assert res.exit_code == 0, res.output
    names = sorted(p.name for p in out.iterdir())
    assert names == ["campaign.json", "campaign.md", "campaign.png", "dive1.geojson",
                     "dive1.xml", "dive2.geojson", "dive2.xml"]
    rec = json.loads((out / "campaign.json").read_text())
    assert [r["after"] for r in rec["table"]] == ["dive 1", "dive 2"]
    t1, t2 = rec["table"]
    assert t2["n_samples"] > t1["n_samples"]
    # the union never covers less than one of its parts
    assert t2["m_k"] <= t1["m_k"] + 1e-9 and t2["m_c"] >= t1["m_c"]
    assert t2["m_k_held_out"] <= t1["m_k_held_out"] + 1e-9
    assert "| dive 2 |" in (out / "campaign.md").read_text()
    # the summary says where each dive starts (each its own --launch)
    for k, (d, given) in enumerate(zip(rec["dives"], launches), start=1):
        lat, lon = (float(v) for v in given.split(","))
        assert d["launch"]["chosen"] == "--launch"
        assert abs(d["launch"]["lat"] - lat) < 1e-6 and abs(d["launch"]["lon"] - lon) < 1e-6
        assert f"dive {k}: " in res.output and f"from {d['launch']['lat']:.6f}," in res.output
    for k in (1, 2):
        plan = SurveyPlan.load(out / f"dive{k}.geojson")
        assert plan.metrics["campaign"]["dive"] == k and plan.length_m <= 600 + 1e-6
        assert "held_out" in plan.metrics
        root = etree.parse(str(out / f"dive{k}.xml")).getroot()  # COLA2 XML, real parser
        assert root.tag == "mission"
        assert len(formats.read(out / f"dive{k}.xml").waypoints) >= 2
    assert (out / "campaign.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_dive_plans_work_with_export_validate_and_plot(done, tmp_path, launches, bathy):
    _, out = done
    plan2 = out / "dive2.geojson"
    lat, lon = (float(v) for v in launches[1].split(","))
    x, y = bathy.lonlat_to_xy(lon, lat)
    np.testing.assert_allclose(SurveyPlan.load(plan2).waypoints[0],
                               [float(np.ravel(x)[0]), float(np.ravel(y)[0])], atol=1e-3)
    r = run("export", plan2, "--vehicle", "bluerov2", "-o", tmp_path / "d2.waypoints")
    assert r.exit_code == 0, r.output
    r = run("validate", out / "dive2.xml", "--bathy", CROP, "--vehicle", "sparus2")
    assert r.exit_code == 0, r.output
    r = run("plot", plan2, "-o", tmp_path / "d2.png")
    assert r.exit_code == 0, r.output


def test_prior_labels_and_candidates(done, tmp_path, launches, bathy):
    _, out = done
    cands = tmp_path / "cands.csv"
    cands.write_text("lat,lon\n" + "\n".join(launches) + "\n")
    pts = formats.read(out / "dive1.xml").lonlat()
    labels = tmp_path / "labels.csv"
    labels.write_text("lat,lon,class\n" + "".join(
        f"{la},{lo},{'rock' if i % 3 else 'sand'}\n" for i, (lo, la) in enumerate(pts)))
    out2 = tmp_path / "next"
    res = run("campaign", CROP, "--vehicle", "sparus2", "--dives", 1, *FAST,
              "--launch-candidates", cands, "--prior", out / "dive1.xml",
              "--prior", out / "dive2.geojson", "--labels", labels,
              "--uncertainty-weight", 1.5, "-o", out2)
    assert res.exit_code == 0, res.output
    rec = json.loads((out2 / "campaign.json").read_text())
    assert [r["after"] for r in rec["table"]] == ["prior tracks", "dive 1"]
    assert rec["prior_samples"] > 0 and rec["labels"]["classes"] == ["rock", "sand"]
    assert len(rec["labels"]["centre_weights"]) == 10
    assert min(rec["labels"]["centre_weights"]) >= 1.0
    d = rec["dives"][0]
    assert d["launch_candidate"] in (1, 2) and len(d["candidates_tried"]) == 2
    best = min(c["objective"] for c in d["candidates_tried"])
    assert [c["objective"] for c in d["candidates_tried"]
            if c["candidate"] == d["launch_candidate"]] == [best]


def test_existing_output_is_kept_without_overwrite(done):
    _, out = done
    before = (out / "campaign.json").read_bytes()
    res = run("campaign", CROP, "--vehicle", "sparus2", "--dives", 2, *FAST, "-o", out)
    assert_clean_error(res, "already exists", "--overwrite")
    assert (out / "campaign.json").read_bytes() == before


@pytest.mark.parametrize("extra,fragments", [
    (("--launch", "42.3,-70.6", "--launch", "42.3,-70.6", "--launch", "42.3,-70.6"),
     ("3 --launch points for 2 dives",)),
    (("--launch", "42.3,-70.6", "--launch-candidates", "x.csv"), ("not both",)),
    (("--prior", "missing.xml"), ("--prior", "no such file")),
    (("--uncertainty-weight", "2"), ("--labels",)),
    (("--dives", "0"), ("--dives 0",)),
])
def test_bad_inputs_are_one_line(tmp_path, extra, fragments):
    args = ["campaign", CROP, "--vehicle", "sparus2", *FAST, "-o", tmp_path / "o"]
    if "--dives" not in extra:
        args += ["--dives", 2]
    res = run(*args, *extra)
    assert_clean_error(res, *fragments)
    assert not (tmp_path / "o").exists()


def test_prior_off_the_raster_and_bad_labels_are_one_line(tmp_path):
    off = tmp_path / "nav.csv"
    off.write_text("latitude,longitude\n10.0,10.0\n10.01,10.01\n")
    res = run("campaign", CROP, "--vehicle", "sparus2", "--dives", 1, *FAST, "--prior", off,
              "-o", tmp_path / "o")
    assert_clean_error(res, "off the raster")
    lab = tmp_path / "lab.csv"
    lab.write_text("lat,lon\n42.3,-70.6\n")
    res = run("campaign", CROP, "--vehicle", "sparus2", "--dives", 1, *FAST, "--labels", lab,
              "-o", tmp_path / "o")
    assert_clean_error(res, "no class column")
    assert not (tmp_path / "o").exists()


def test_a_flown_dives_log_as_prior_sends_the_next_dive_elsewhere(tmp_path):
    """`campaign --prior` reads an ArduSub telemetry log (the flown dive of
    tests/data/flights): the track flown under water counts as collected, and the next dive from
    the same launch goes where that dive did not (a dive planned without the prior from there
    runs along it: 45 % of its track within 20 m of the flown one, 29 m on average)."""
    from scipy.spatial import cKDTree

    from auvmission.review import flown_track
    from cli_helpers import ROOT

    log = ROOT / "tests" / "data" / "flights" / "flight_trimmed.tlog"
    SAMPLE = ROOT / "samples" / "duxbury_hull_5m.tif"
    out = tmp_path / "next"
    res = run("campaign", SAMPLE, "--vehicle", "bluerov2", "--dives", 1, "--budget", 500,
              "--iterations", 200, "--restarts", 1, "--planner", "rrt",
              "--launch", "42.24943814,-70.71768805", "--recover", "launch", "--prior", log,
              "-o", out)
    assert res.exit_code == 0, res.output
    rec = json.loads((out / "campaign.json").read_text())
    assert rec["prior_samples"] > 1000 and rec["table"][0]["after"] == "prior tracks"
    crs = Bathymetry.open(SAMPLE).crs
    flown = cKDTree(np.asarray(flown_track(log, crs)))
    wp = np.asarray(SurveyPlan.load(out / "dive1.geojson").waypoints)
    pts = np.vstack([np.linspace(a, b, 20) for a, b in zip(wp[:-1], wp[1:])])
    d, _ = flown.query(pts)
    assert d.mean() > 60.0 and (d < 20.0).mean() < 0.25, (d.mean(), (d < 20.0).mean())
