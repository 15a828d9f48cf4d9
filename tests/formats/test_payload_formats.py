"""The imaging payload in the dive files: COLA2 start/stop actions, MAVLink DO_SET_CAM_TRIGG_DIST,
the CSV and GeoJSON `imaged` flag; each written and read back over seeds, and checked with the
vehicles' own rules (COLA2's action schema, pymavlink's reader, the format lint)."""

import numpy as np
import pytest
from lxml import etree
from pymavlink import mavutil, mavwp

from auvmission import formats
from auvmission.core.errors import MissionFormatError
from auvmission.formats import lint
from auvmission.vehicle.payload import leg_imaging, trigger_spacing_m
from auvmission.vehicle.profile import load_vehicle

from mission_samples import DATA, assert_same_mission, random_mission

M = mavutil.mavlink
SEEDS = range(12)


def imaged_mission(seed, modes=("depth", "altitude")):
    """A random mission whose survey legs are imaged, with transits before, among and after."""
    m = random_mission(seed, n=10, modes=modes, extra_transits=True)
    for w in m.waypoints:
        w.imaging = w.kind == "survey"
    return m


def runs(flags):
    """(first, last) waypoint of each run of imaged legs."""
    out, k, f = [], 1, list(flags)
    while k < len(f):
        if f[k]:
            j = k
            while j + 1 < len(f) and f[j + 1]:
                j += 1
            out.append((k, j))
            k = j + 1
        else:
            k += 1
    return out


@pytest.mark.parametrize("seed", SEEDS)
def test_cola2_actions_start_and_stop_each_imaged_run(seed, sparus):
    m = imaged_mission(seed)
    text = formats.write_text(m, "cola2", sparus)
    root = etree.fromstring(text.encode())
    steps = root.findall("mission_step")
    start_ids = {a.id for a in sparus.payload.start_actions}
    stop_ids = {a.id for a in sparus.payload.stop_actions}
    seen = {}
    for n, step in enumerate(steps, start=1):  # step n reaches waypoint n (the start is no step)
        for act in step.iter("action"):
            kids = list(act)
            # COLA2's schema: action_id first, then parameters with non-empty params
            assert kids[0].tag == "action_id" and kids[0].text.strip()
            assert [k.tag for k in kids[1:]] in ([], ["parameters"])
            assert all((p.text or "").strip() for p in act.iter("param"))
            seen.setdefault(n, set()).add(kids[0].text)
    want = {}
    for a, b in runs(w.imaging for w in m.waypoints):
        want.setdefault(a - 1, set()).update(start_ids)  # on arrival at the run's first waypoint
        want.setdefault(b, set()).update(stop_ids)
    assert seen == {k: v for k, v in want.items() if k >= 1}
    # read back: the same mission, and the same imaged legs through the profile's actions
    back = formats.get("cola2").read_text(text, "dive.xml")
    assert_same_mission(m, back)
    assert list(leg_imaging(back, sparus)) == [bool(w.imaging) for w in m.waypoints]
    assert lint.lint_cola2(text.encode(), "cola2", "dive.xml") == []


def test_a_cola2_file_with_camera_actions_loads_as_before(sparus):
    """Actions change nothing in the waypoints a COLA2 file gives (the IQUAview sample too)."""
    m = imaged_mission(3)
    with_actions = formats.get("cola2").read_text(formats.write_text(m, "cola2", sparus), "a.xml")
    bare = formats.get("cola2").read_text(formats.write_text(m, "cola2", None), "b.xml")
    assert_same_mission(with_actions, bare)
    assert any(w.actions for w in with_actions.waypoints)
    assert not any(w.actions for w in bare.waypoints)
    sample = formats.read(DATA / "cola2_v2_iquaview.xml")
    assert sample.waypoints[2].actions == (("/sparus2/camera/start_recording", ("10",)),)


@pytest.mark.parametrize("seed", SEEDS)
def test_mavlink_camera_items_round_trip_and_pymavlink_reads_them(seed, rov_camera, rov,
                                                                  tmp_path):
    m = imaged_mission(seed, modes=("depth",))
    text = formats.write_text(m, "mavlink", rov_camera)
    p = tmp_path / "dive.waypoints"
    p.write_text(text)
    loader = mavwp.MAVWPLoader()
    loader.load(str(p))
    items = [loader.wp(i) for i in range(loader.count())]
    cams = [(i, it) for i, it in enumerate(items) if it.command == M.MAV_CMD_DO_SET_CAM_TRIGG_DIST]
    n_runs = len(runs(w.imaging for w in m.waypoints))
    assert len(cams) == 2 * n_runs
    d = trigger_spacing_m(rov_camera.payload, rov_camera)
    assert d == 1.0  # whole metres, as the camera library reads it
    for k, (i, it) in enumerate(cams):
        assert it.frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT  # ArduSub skips other frames
        prev_nav = [x for x in items[:i] if x.command in (M.MAV_CMD_NAV_WAYPOINT,)]
        assert prev_nav and items[i - 1].command in (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_DO_CHANGE_SPEED)
        if k % 2 == 0:
            assert it.param1 == pytest.approx(d, abs=1e-6) and it.param3 == 1
        else:
            assert it.param1 == 0
    back = formats.get("mavlink").read_text(text, "dive.waypoints")
    assert_same_mission(m, back, kinds=False)
    assert [w.imaging for w in back.waypoints] == [bool(w.imaging) for w in m.waypoints]
    # the legs before the camera first starts and after it last stops are read as transits
    flags = [bool(w.imaging) for w in m.waypoints]
    on = [i for i, f in enumerate(flags) if f]
    for i, (u, v) in enumerate(zip(m.waypoints, back.waypoints)):
        if v.kind in ("survey", "transit") and u.mode != "surface" and i > 1:
            assert (v.kind == "survey") == (on[0] <= i <= on[-1]), i
    assert lint.lint_waypoints(text, rov_camera, "dive") == []
    # a vehicle whose firmware does not run the command (the official build: the camera on its
    # own timer), or without a camera: the validator warns that it does nothing
    plain = rov.__class__(**{**vars(rov), "payload": None})
    for veh in (rov, plain):
        found = lint.lint_waypoints(text, veh, "d")
        assert found and {f.rule for f in found} == {"camera_trigger"}, found
        assert all(f.severity == "warning" and "does nothing" in f.message for f in found)
    # the official BlueROV2 profile gets no camera command at all
    assert "\t206\t" not in formats.write_text(m, "mavlink", rov)


@pytest.mark.parametrize("fmt", ["csv", "geojson"])
@pytest.mark.parametrize("seed", range(6))
def test_csv_and_geojson_carry_the_imaged_legs(fmt, seed):
    m = imaged_mission(seed)
    back = formats.get(fmt).read_text(formats.write_text(m, fmt, None), f"m.{fmt}")
    assert_same_mission(m, back)
    assert [w.imaging for w in back.waypoints] == [w.imaging for w in m.waypoints]


def test_csv_imaged_column_is_checked():
    m = imaged_mission(0)
    text = formats.write_text(m, "csv", None)
    bad = text.replace(",true\n", ",maybe\n", 1)
    with pytest.raises(MissionFormatError, match=r"line \d+: imaged 'maybe'"):
        formats.get("csv").read_text(bad, "bad.csv")
    # a CSV without the column: not known
    head, *rows = text.splitlines()
    cut = "\n".join([head.rsplit(",", 1)[0]] + [r.rsplit(",", 1)[0] for r in rows]) + "\n"
    assert all(w.imaging is None for w in formats.get("csv").read_text(cut, "old.csv").waypoints)
    assert np.array_equal(leg_imaging(formats.get("csv").read_text(cut, "old.csv"), None),
                          np.zeros(len(m.waypoints), dtype=bool))
