"""Camera footprint, trigger spacing and imaged area; the payload and energy rules of the
validator on crafted missions and their clean twins; the dive-time model over seeds and on the
demo's BlueROV2 dive against its software-in-the-loop flight."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from auvmission.vehicle.payload import (
    footprint_m,
    imaging_summary,
    min_valid_altitude_m,
    plan_imaging,
    trigger_spacing_m,
)
from auvmission.planners.plan import SurveyPlan
from auvmission.predive.validate import validate

from test_validate import CRS, flat, mission, rules, site

ROOT = Path(__file__).resolve().parents[1]


# ------------------------------------------------------------------ geometry
def test_footprint_and_spacing_from_the_field_of_view(sparus, rov):
    p = sparus.payload
    along, across = footprint_m(p, 3.0)
    assert along == pytest.approx(6.0 * math.tan(math.radians(22.5)))
    assert across == pytest.approx(6.0 * math.tan(math.radians(30.0)))
    # the widest spacing that keeps 60 % overlap at the survey altitude
    assert trigger_spacing_m(p, sparus) == pytest.approx(0.4 * along)
    assert min_valid_altitude_m(p, sparus) == pytest.approx(sparus.survey_altitude_m)
    # a fixed trigger distance is used as it is; the images then overlap down to a lower altitude
    fixed = dataclasses.replace(p, image_rate_hz=None, trigger_distance_m=0.5)
    assert trigger_spacing_m(fixed, sparus) == 0.5
    assert min_valid_altitude_m(fixed, sparus) == pytest.approx(
        0.5 / (0.4 * 2 * math.tan(math.radians(22.5))))
    assert footprint_m(rov.payload, 2.0)[0] == pytest.approx(4.0 * math.tan(math.radians(32.0)))


def test_straight_run_images_and_area(sparus):
    p = sparus.payload
    xy = np.array([[0.0, 0.0], [100.0, 0.0], [250.0, 0.0], [300.0, 0.0]])
    s = imaging_summary(xy, [True, True, False], p, sparus)
    d = trigger_spacing_m(p, sparus)
    along, across = footprint_m(p, sparus.survey_altitude_m)
    assert s["images"] == int(np.floor(250.0 / d + 1e-9)) + 1
    assert s["imaged_length_m"] == pytest.approx(250.0)
    last = (s["images"] - 1) * d
    assert s["imaged_area_m2"] == pytest.approx(across * (last + along), rel=1e-9)
    # a path over its own track: the seafloor imaged twice counts once
    back = np.array([[0.0, 0.0], [100.0 * d, 0.0], [0.0, 0.0]])
    s2 = imaging_summary(back, [True, True], p, sparus)
    assert s2["imaged_length_m"] == pytest.approx(200.0 * d) and s2["images"] == 201
    assert s2["imaged_area_m2"] == pytest.approx(across * (100.0 * d + along), rel=1e-6)
    assert imaging_summary(xy, [False] * 3, p, sparus)["images"] == 0


@pytest.mark.parametrize("seed", range(25))
def test_plan_imaging_properties_over_seeds(seed, sparus):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 15))
    steps = rng.uniform(5, 120, n - 1)[:, None] * np.column_stack(
        [np.cos(a := rng.uniform(0, 2 * np.pi, n - 1)), np.sin(a)])
    xy = np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)]) + [358000.0, 4680000.0]
    kinds = list(rng.choice(["survey", "transit"], n - 1, p=[0.8, 0.2]))
    plan = SurveyPlan(xy, CRS, leg_kinds=kinds)
    s = plan_imaging(plan, sparus)
    d = trigger_spacing_m(sparus.payload, sparus)
    along, across = footprint_m(sparus.payload, sparus.survey_altitude_m)
    assert s["imaged_length_m"] == pytest.approx(plan.survey_length_m)
    # one image at the start of each run of survey legs, one every spacing after it
    L = np.hypot(*np.diff(xy, axis=0).T)
    want, k = 0, 0
    while k < len(kinds):
        if kinds[k] == "survey":
            j = k
            while j + 1 < len(kinds) and kinds[j + 1] == "survey":
                j += 1
            want += int(np.floor(L[k:j + 1].sum() / d + 1e-6)) + 1
            k = j + 1
        else:
            k += 1
    assert s["images"] == want
    assert s["leg_imaged"] == [k == "survey" for k in kinds]
    # the union of the footprints: never more than their sum, at least one strip's worth
    assert s["imaged_area_m2"] <= s["images"] * along * across + 1e-6
    if s["images"]:
        assert s["imaged_area_m2"] >= along * across - 1e-6


def test_no_payload_no_imaging(sparus):
    plain = dataclasses.replace(sparus, payload=None)
    assert plan_imaging(SurveyPlan(np.array([[0.0, 0.0], [10.0, 0.0]]), CRS), plain) is None


# ------------------------------------------------------------------ validator rules
def with_imaging(m, flags):
    for w, f in zip(m.waypoints, flags):
        w.imaging = f
    return m


def test_payload_switching(sparus):
    b = site(flat(30.0))
    pts = [(100, 200, "altitude", 3.0), (400, 200, "altitude", 3.0), (700, 200, "altitude", 3.0),
           (1000, 200, "altitude", 3.0)]
    clean = mission(pts, sparus)
    assert [w.kind for w in clean.waypoints] == ["start", "transit"] + ["survey"] * 3 + ["end"]
    rep = validate(clean, b, sparus)
    assert rep.findings == [], rep.to_text()
    # the camera off over the middle survey leg
    off = with_imaging(mission(pts, sparus), [False, False, True, False, True, False])
    f = [x for x in validate(off, b, sparus).findings if x.rule == "payload_switching"]
    assert len(f) == 1 and f[0].severity == "warning" and f[0].waypoint == 3
    assert f[0].along_track_m == pytest.approx(300.0, abs=0.5) and f[0].measured == pytest.approx(300.0)
    assert "off" in f[0].message
    # and on over a transit: the last leg made a transit, still imaged
    tr = mission(pts, sparus)
    tr.waypoints[4].kind = "transit"
    f = [x for x in validate(tr, b, sparus).findings if x.rule == "payload_switching"]
    assert len(f) == 1 and f[0].waypoint == 4 and "on over the transit" in f[0].message
    # a file that never switches the payload on: one warning over all the survey legs
    never = with_imaging(mission(pts, sparus), [None] * 6)
    f = [x for x in validate(never, b, sparus).findings if x.rule == "payload_switching"]
    assert len(f) == 1 and f[0].measured == pytest.approx(900.0)
    # no payload in the profile: nothing to check
    plain = dataclasses.replace(sparus, payload=None)
    assert "payload_switching" not in rules(validate(never, b, plain))


def test_imaging_altitude(sparus):
    b = site(flat(30.0))
    ok = mission([(100, 200, "altitude", 3.0), (700, 200, "altitude", 3.0)], sparus)
    assert "imaging_altitude" not in rules(validate(ok, b, sparus))
    # 2 m up: the images are 1 m apart but only 1.66 m long: less than the 60 % overlap
    low = mission([(100, 200, "altitude", 2.0), (700, 200, "altitude", 2.0)], sparus)
    f = [x for x in validate(low, b, sparus).findings if x.rule == "imaging_altitude"]
    assert len(f) == 1 and f[0].severity == "warning"
    assert f[0].measured == pytest.approx(2.0) and f[0].limit == pytest.approx(3.0)
    assert f[0].end_along_track_m - f[0].along_track_m == pytest.approx(600.0, abs=2.0)
    # 7 m up, over the payload's 6 m
    high = mission([(100, 200, "depth", 23.0), (700, 200, "depth", 23.0)], sparus)
    f = [x for x in validate(high, b, sparus).findings if x.rule == "imaging_altitude"]
    assert len(f) == 1 and f[0].measured == pytest.approx(7.0) and f[0].limit == 6.0
    # the same leg flown as a transit (not imaged): no finding
    tr = mission([(100, 200, "depth", 23.0), (700, 200, "depth", 23.0)], sparus)
    tr.waypoints[2].kind, tr.waypoints[2].imaging = "transit", False
    assert "imaging_altitude" not in rules(validate(tr, b, sparus))


# ------------------------------------------------------------------ duration
def _parts(t):
    return (t["duration_track_s"] + t["duration_climb_s"] + t["duration_vertical_s"]
            + t["duration_acceleration_s"] + t["duration_turns_s"])


@pytest.mark.parametrize("seed", range(15))
def test_duration_never_below_its_parts_over_seeds(seed, sparus, rov):
    rng = np.random.default_rng(seed)
    b = site(flat(30.0))
    n = int(rng.integers(2, 7))
    xs = np.sort(rng.uniform(100, 1900, n))
    ys = rng.uniform(50, 350, n)
    depths = rng.uniform(20.0, 27.0, n)
    pts = [(float(x), float(y), "depth", float(d)) for x, y, d in zip(xs, ys, depths)]
    for v in (sparus, rov):
        v = dataclasses.replace(v, max_leg_length_m=5000.0)
        m = mission(pts, v)
        t = validate(m, b, v).totals
        assert t["duration_s"] == pytest.approx(_parts(t))
        # never less than the track at cruise speed plus the dive and the surfacing at the
        # vertical speeds plus the start from rest and the stop
        floor_s = (t["horizontal_m"] / v.cruise_speed_m_s + depths[0] / v.descent_speed_m_s
                   + depths[-1] / v.ascent_speed_m_s + v.cruise_speed_m_s / v.acceleration_m_s2)
        assert t["duration_s"] >= floor_s - 1e-6
        assert t["duration_s"] >= t["distance_m"] / v.cruise_speed_m_s
        if v.stops_at_waypoints:
            # every one of the n - 1 moving legs starts from rest and brakes to rest
            assert t["duration_acceleration_s"] == pytest.approx(
                (n - 1) * v.cruise_speed_m_s / v.acceleration_m_s2)
        # a slower vertical speed never shortens the dive
        slow = dataclasses.replace(v, descent_speed_m_s=v.descent_speed_m_s / 2)
        assert validate(m, b, slow).totals["duration_s"] > t["duration_s"]


@pytest.fixture(scope="module")
def demo_dive(tmp_path_factory):
    """The demo's BlueROV2 dive (samples/demo.sh, steps 2 and 4), rebuilt with the same settings."""
    from click.testing import CliRunner

    from auvmission.cli.main import cli

    out = tmp_path_factory.mktemp("demo")
    plan = out / "plan.geojson"
    run = lambda *a: CliRunner().invoke(cli, [str(x) for x in a])  # noqa: E731
    r = run("plan", ROOT / "samples" / "duxbury_hull_5m.tif", "--vehicle", "sparus2", "--budget",
            2500, "--planner", "rrt", "--iterations", 3000, "--restarts", 3, "--seed", 0,
            "--launch", "42.243922,-70.705927", "--recover", "launch", "--avoid",
            ROOT / "samples" / "duxbury_no_go.geojson", "-o", plan)
    assert r.exit_code == 0, r.output
    dive = out / "dive_bluerov2.waypoints"
    r = run("export", plan, "--vehicle", "bluerov2", "-o", dive)
    assert r.exit_code == 0, r.output
    report = out / "report.json"
    r = run("validate", dive, "--bathy", ROOT / "samples" / "duxbury_hull_5m.tif", "--vehicle",
            "bluerov2", "--json", report)
    assert r.exit_code == 0, r.output
    return plan, r.output, report


def test_demo_bluerov2_dive_duration_within_the_flown_window(demo_dive):
    """ArduSub 4.1.2 in software-in-the-loop flew this dive in 43.75 min (AUTO to surfaced); the
    estimate must not be lower, and at most 10 % higher (43.75 - 48.1 min)."""
    import json

    _, text, report = demo_dive
    t = json.loads(report.read_text())["totals"]
    minutes = t["duration_s"] / 60.0
    assert 43.75 <= minutes <= 43.75 * 1.10, minutes
    # the summary and the JSON report give the same numbers
    assert f"duration {minutes:.1f} min" in text
    assert f"margin {t['margin_wh']:.0f} Wh" in text and t["margin_wh"] > 0
    assert f"{t['images']} images over {t['imaged_length_m']:.0f} m" in text
    assert t["energy_wh"] == pytest.approx((133.0 * t["duration_s"] + 30.0 * t["imaging_s"]) / 3600)


# ------------------------------------------------------------------ how the camera is triggered
def test_the_firmware_takes_the_trigger_distance_in_whole_metres():
    """ArduPilot's camera library: float32 on the wire, then whole metres toward zero
    (AP_Camera::set_trigger_distance(uint32_t)); seen in SITL: 0.999791 -> no triggering, 1.0 ->
    one image a metre."""
    from auvmission.vehicle.payload import firmware_trigger_distance_m as taken

    assert taken(0.999791) == 0.0 and taken(1.0) == 1.0 and taken(1.999) == 1.0
    assert taken(2.0) == 2.0 and taken(0.0) == 0.0 and taken(-3.0) == 0.0
    assert taken(2.99999999) == 3.0  # float32 of it is 3.0
    assert taken(float("nan")) == 0.0


def _camera_file(tmp_path, rov_camera, param1):
    """A BlueROV2 dive over flat 30 m water written for the camera library, with param1 of the
    camera's start command replaced (as a hand edit would)."""
    from auvmission import formats

    pts = [(100, 200, "depth", 28.0), (400, 200, "depth", 28.0), (400, 300, "depth", 28.0)]
    m = mission(pts, rov_camera)
    for w in m.waypoints:
        w.imaging = w.kind == "survey"
    text = formats.write_text(m, "mavlink", rov_camera)
    lines = text.splitlines()
    starts = [i for i, ln in enumerate(lines) if ln.split("\t")[3:4] == ["206"]
              and float(ln.split("\t")[4]) > 0]
    assert len(starts) == 1
    f = lines[starts[0]].split("\t")
    assert float(f[4]) == 1.0  # the writer's whole metres
    f[4] = f"{param1:.6f}"
    lines[starts[0]] = "\t".join(f)
    p = tmp_path / f"cam_{param1:g}.waypoints"
    p.write_text("\n".join(lines) + "\n")
    return p


@pytest.mark.parametrize("param1, per_m", [(1.0, 1.0), (2.0, 0.5), (2.7, 0.5), (0.999791, 0.0)])
def test_images_are_counted_as_the_firmware_takes_them(tmp_path, rov_camera, param1, per_m):
    from auvmission.predive.validate import validate_file

    b = site(flat(30.0))
    p = _camera_file(tmp_path, rov_camera, param1)
    rep = validate_file(p, b, rov_camera)
    t = rep.totals
    imaged = 300.0 + 100.0  # the two survey legs
    assert t["imaged_length_m"] == pytest.approx(imaged, abs=1e-3)  # written to 1e-9 degrees
    imaged = t["imaged_length_m"]
    # one image at once (param3 1), then one every whole metre the firmware reads
    assert t["images"] == int(np.floor(imaged * per_m + 1e-9)) + 1, t["images"]
    warned = [f for f in rep.findings if f.rule == "camera_trigger"]
    if param1 in (1.0, 2.0):
        assert warned == []
    else:
        assert len(warned) == 1 and warned[0].severity == "warning"
        assert ("taken as 0" in warned[0].message) == (per_m == 0.0), warned[0].message
    assert rep.passed


def test_a_camera_on_its_own_timer_images_the_whole_dive_in_time(rov):
    """The stock BlueROV2: the official ArduSub 4.1 build has no camera library, the camera's
    own timer takes image_rate_hz stills from the dive to the surfacing, transits included."""
    from auvmission import formats

    b = site(flat(30.0))
    pts = [(100, 200, "depth", 28.0), (400, 200, "depth", 28.0), (400, 300, "depth", 28.0)]
    m = mission(pts, rov)
    m.waypoints[2].kind = "transit"  # the 300 m leg
    for w in m.waypoints:
        w.imaging = w.kind == "survey"
    assert "\t206\t" not in formats.write_text(m, "mavlink", rov)  # no camera command
    rep = validate(m, b, rov)
    t = rep.totals
    assert rov.payload.camera_control == "interval"
    assert t["images"] == int(np.floor(t["duration_s"] * rov.payload.image_rate_hz)) + 1
    assert t["imaging_s"] == pytest.approx(t["duration_s"])
    # the transit is imaged all the same; nothing to switch, nothing to warn of
    assert t["imaged_length_m"] == pytest.approx(400.0, abs=1e-3)
    assert "payload_switching" not in rules(rep)
    assert "own timer" in rep.to_text()


def test_a_camera_nobody_triggers_takes_no_images(rov):
    b = site(flat(30.0))
    none = dataclasses.replace(rov, payload=dataclasses.replace(rov.payload,
                                                                camera_control="none"))
    m = mission([(100, 200, "depth", 28.0), (400, 200, "depth", 28.0)], none)
    rep = validate(m, b, none)
    assert rep.totals["images"] == 0 and rep.totals["imaged_length_m"] == 0
    assert not {"payload_switching", "imaging_altitude"} & rules(rep)
    assert "no images" in rep.to_text()
