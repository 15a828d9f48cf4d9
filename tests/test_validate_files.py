"""Mission files written by hand or by other tools validate; format rules fire where they should."""

import numpy as np
import pytest
from affine import Affine
from pymavlink import mavutil, mavwp

from auvmission import formats
from auvmission.terrain.bathymetry import Bathymetry
from auvmission.core.geo import from_lonlat, utm_crs_for_lonlat
from auvmission.predive.validate import validate_file
from auvmission.vehicle.profile import load_vehicle

from pathlib import Path

DATA = Path(__file__).parent / "data" / "missions"

M = mavutil.mavlink


def flat_site_under(mission, depth=40.0, margin=300.0, cell=5.0):
    ll = mission.lonlat()
    crs = utm_crs_for_lonlat(*ll.mean(axis=0))
    x, y = from_lonlat(crs, ll[:, 0], ll[:, 1])
    x0, y1 = x.min() - margin, y.max() + margin
    cols = int((x.max() + margin - x0) / cell) + 1
    rows = int((y1 - (y.min() - margin)) / cell) + 1
    return Bathymetry.from_array(np.full((rows, cols), depth), Affine(cell, 0, x0, 0, -cell, y1),
                                 crs)


def rules(rep):
    return {f.rule for f in rep.findings if f.severity == "error"}


def _save_with_pymavlink(path, items):
    wl = mavwp.MAVWPLoader()
    for seq, (frame, cmd, p, lat, lon, z) in enumerate(items):
        wl.add(M.MAVLink_mission_item_message(1, 1, seq, frame, cmd, 1 if seq == 0 else 0, 1,
                                              *p, lat, lon, z))
    wl.save(str(path))
    return path


LAT, LON = 41.6712, 2.8012
SURVEY = [(M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, (0, 0, 0, 0), LAT, LON, 0),
          (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_CMD_NAV_WAYPOINT, (0, 2, 0, 0), LAT, LON, -12),
          (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_CMD_NAV_WAYPOINT, (0, 2, 0, 0), LAT + 0.001, LON, -12),
          (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_CMD_NAV_WAYPOINT, (0, 2, 0, 0), LAT + 0.001,
           LON + 0.0015, -14),
          (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_CMD_NAV_LAND, (0, 0, 0, 0), LAT + 0.001,
           LON + 0.0015, 0)]


def test_pymavlink_saved_file_validates(tmp_path):
    p = _save_with_pymavlink(tmp_path / "survey.waypoints", SURVEY)
    m = formats.read(p)
    rep = validate_file(p, flat_site_under(m), load_vehicle("bluerov2"))
    assert rep.passed, rep.to_text()
    assert rep.totals["horizontal_m"] == pytest.approx(111 + 125, rel=0.05)


def test_rtl_item_for_ardusub_is_a_format_error_at_its_line(tmp_path):
    items = SURVEY[:3] + [(M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
                           (0, 0, 0, 0), 0, 0, 0)] + SURVEY[3:]
    p = _save_with_pymavlink(tmp_path / "rtl.waypoints", items)
    m = formats.read(p)
    rep = validate_file(p, flat_site_under(m), load_vehicle("bluerov2"))
    assert not rep.passed
    f = next(f for f in rep.findings if f.rule == "format")
    assert "RETURN_TO_LAUNCH" in f.message and "line 5" in f.message and f.item == 3
    assert f.waypoint is None  # the vehicle skips it: no waypoint of the replay
    # the clean twin
    clean = _save_with_pymavlink(tmp_path / "clean.waypoints", SURVEY)
    assert "format" not in rules(validate_file(clean, flat_site_under(m), load_vehicle("bluerov2")))


def test_z_zero_and_terrain_frame_rules(tmp_path):
    zero = list(SURVEY)
    zero[2] = zero[2][:5] + (0,)
    p = _save_with_pymavlink(tmp_path / "z0.waypoints", zero)
    m = formats.read(p)
    rep = validate_file(p, flat_site_under(m), load_vehicle("bluerov2"))
    assert any("z = 0" in f.message for f in rep.findings if f.rule == "format")
    terr = list(SURVEY)
    terr[2] = (M.MAV_FRAME_GLOBAL_TERRAIN_ALT,) + terr[2][1:5] + (3,)
    p = _save_with_pymavlink(tmp_path / "t.waypoints", terr)
    rep = validate_file(p, flat_site_under(formats.read(p)), load_vehicle("bluerov2"))
    assert any("frame 10" in f.message for f in rep.findings if f.rule == "format")


def test_committed_hand_files_validate():
    # The hand-edited pymavlink file has a '#' comment line: pymavlink loads it, QGroundControl
    # does not, and the validator says so at its line.
    p = DATA / "pymavlink_saved.waypoints"
    rep = validate_file(p, flat_site_under(formats.read(p)), load_vehicle("bluerov2"))
    assert rules(rep) == {"format"}
    assert all("comment" in f.message for f in rep.errors)
    for name, vehicle in (("cola2_v1_mission.xml", "sparus2"), ("cola2_v2_iquaview.xml", "sparus2"),
                          ("qgroundcontrol.plan", "bluerov2"), ("handwritten.csv", "generic")):
        p = DATA / name
        m = formats.read(p)
        rep = validate_file(p, flat_site_under(m), load_vehicle(vehicle))
        assert rep.passed, f"{name}: {rep.to_text()}"


def test_cola2_comment_and_version_rules(tmp_path):
    text = (DATA / "cola2_v2_iquaview.xml").read_text()
    bad = text.replace("<version>2.0</version>", "<!-- made by hand --><version>2.000000</version>")
    p = tmp_path / "bad.xml"
    p.write_text(bad)
    try:
        m = formats.read(p)
    except Exception:  # the reader may refuse it outright; the lint is checked directly then
        m = None
    from auvmission.formats import lint

    msgs = [f.message for f in lint.lint_cola2(bad.encode(), "cola2", "bad.xml")]
    assert any("comment" in s for s in msgs) and any("2.000000" in s for s in msgs)
    assert m is None or m.waypoints


def test_findings_number_waypoints_as_the_vehicle_does(tmp_path, rov_camera, sparus):
    """MAVLink: the mission item sequence (home 0, the DO_ items counted), as QGroundControl,
    ArduSub's STATUSTEXT and the .waypoints file number them; COLA2: the mission step. The
    replay's own waypoint index stays beside it."""
    from auvmission.mission.model import Mission

    # a survey with a speed change and camera commands between the waypoints
    pts = [(42.2400 + 0.0009 * k, -70.7000 + 0.0012 * (k % 2), 12.0) for k in range(8)]
    recs = [dict(lat=pts[0][0], lon=pts[0][1], mode="surface", kind="start")]
    recs += [dict(lat=a, lon=b, mode="depth", depth_m=d, kind="transit" if k == 0 else "survey",
                  speed_m_s=0.8 if k < 4 else 0.6) for k, (a, b, d) in enumerate(pts)]
    recs.append(dict(lat=pts[-1][0], lon=pts[-1][1], mode="surface", kind="end"))
    for r in recs:
        r.setdefault("speed_m_s", 0.8)
        r["tolerance_m"] = 2.0
        r["imaging"] = r["kind"] == "survey"
    m = Mission.from_lonlat(recs)
    text = formats.write_text(m, "mavlink", rov_camera)
    lines = text.splitlines()
    target = 6  # the replay's waypoint 6
    navs = [ln.split("\t") for ln in lines[2:] if ln.split("\t")[3] == "16"]  # after the home
    seq = int(navs[target - 1][0])  # waypoint 1 is the first NAV_WAYPOINT
    assert seq > target  # DO_ items come before it
    for i, ln in enumerate(lines):
        f = ln.split("\t")
        if f[0] == str(seq):
            f[8] = f"{float(f[8]) + 0.004:.9f}"  # 445 m north: longer legs than ArduSub's 300 m
            lines[i] = "\t".join(f)
    p = tmp_path / "far.waypoints"
    p.write_text("\n".join(lines) + "\n")
    b = flat_site_under(formats.read(p))
    rep = validate_file(p, b, rov_camera)
    long = [f for f in rep.findings if f.rule == "leg_too_long"]
    assert [f.waypoint for f in long] == [target, target + 1], long
    # each finding's item is that waypoint's NAV_WAYPOINT, as pymavlink's own loader reads it
    wl = mavwp.MAVWPLoader()
    wl.load(str(p))
    nxt = int(navs[target][0])
    assert [f.item for f in long] == [seq, nxt]
    assert all(wl.wp(f.item).command == 16 for f in long)
    assert f"leg to item {seq} is" in long[0].message
    row = next(r for r in rep.to_text().splitlines() if "leg_too_long" in r)
    assert row.split()[2:4] == [str(seq), str(target)]
    assert {d["item"] for d in rep.to_dict()["findings"] if d["rule"] == "leg_too_long"} == {seq, nxt}
    # a duplicate waypoint is named by its item in the message too
    dup = formats.read(p)
    assert [w.item for w in dup.waypoints][:2] == [0, 1]

    # COLA2: findings name the mission step
    m2 = Mission.from_lonlat([{**r, "mode": r["mode"]} for r in recs])
    xml = tmp_path / "dive.xml"
    xml.write_text(formats.write_text(m2, "cola2", sparus))
    back = formats.read(xml)
    steps = [w.item for w in back.waypoints]
    assert steps[0] is None and steps[1:] == sorted(steps[1:]) and steps[-1] >= len(pts)
    low2 = validate_file(xml, flat_site_under(back, depth=12.5), sparus)
    f = next(f for f in low2.findings if f.rule == "altitude_below_min")
    assert f.item == steps[f.waypoint] and f.item is not None
