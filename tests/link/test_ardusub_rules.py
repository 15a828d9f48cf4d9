"""Each thing ArduSub 4.1.2 does to an uploaded mission, pinned to a value read back from the
real firmware (``../shared/sitl/README.md``, "What ArduSub 4.1.2 does to an uploaded mission"),
for both ``compare.ardusub_normalised`` and what the test vehicle (``ardusub_responder``) stores
and sends back: the two are written separately, so each checks the other against the firmware."""

from __future__ import annotations

import numpy as np
import pytest
from ardusub_responder import ArduSubResponder, free_udp_port
from pymavlink import mavutil

from auvmission.link.compare import ardusub_normalised, ardusub_z, differences
from auvmission.link.items import Item
from auvmission.link.protocol import Link

ML = mavutil.mavlink
LAT, LON = 42.2494381, -70.7176880

#: (uploaded z, z read back) from the ArduSub 4.1.2 SITL build. The first four are in the SITL
#: README (the last two from the flown mission); -4.35, 1.15 and -0.29 tell float32 arithmetic
#: (the firmware's ``packet.z * 100.0f``) from double (which would give -4.34, 1.14 and -0.28),
#: -0.001 is truncated to 0, and -20.0 is kept.
FIRMWARE_Z = [(-18.469999, -18.46), (-18.47, -18.46), (-17.379999, -17.37),
              (-19.959999, -19.95), (-4.35, -4.35), (1.15, 1.15), (-0.29, -0.29), (-0.001, 0.0),
              (-20.0, -20.0)]


def firmware_mission():
    """Home, a NAV_WAYPOINT (param2 2) per z above, the two DO_ items in frame 3, NAV_LAND."""
    items = [Item(0, ML.MAV_FRAME_GLOBAL, ML.MAV_CMD_NAV_WAYPOINT, (0.0,) * 4, 42.25, -70.72,
                  5.0, current=1)]
    for z, _ in FIRMWARE_Z:
        items.append(Item(len(items), ML.MAV_FRAME_GLOBAL_RELATIVE_ALT, ML.MAV_CMD_NAV_WAYPOINT,
                          (0.0, 2.0, 0.0, 0.0), LAT, LON, z))
    items.append(Item(len(items), ML.MAV_FRAME_GLOBAL_RELATIVE_ALT, ML.MAV_CMD_DO_CHANGE_SPEED,
                      (1.0, 0.8, -1.0, 0.0), 0.0, 0.0, 0.0))
    items.append(Item(len(items), ML.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                      ML.MAV_CMD_DO_SET_CAM_TRIGG_DIST, (0.999791, 0.0, 1.0, 0.0), 0.0, 0.0, 0.0))
    items.append(Item(len(items), ML.MAV_FRAME_GLOBAL_RELATIVE_ALT, ML.MAV_CMD_NAV_LAND,
                      (0.0,) * 4, LAT, LON, 0.0))
    return items


@pytest.mark.parametrize("z, back", FIRMWARE_Z)
def test_z_is_truncated_to_whole_centimetres_in_float32(z, back):
    it = Item(1, 3, ML.MAV_CMD_NAV_WAYPOINT, (0.0, 2.0, 0.0, 0.0), LAT, LON, z)
    assert ardusub_z(z) == back  # the shortest decimal of the wire's float32, exactly
    assert ardusub_normalised(it).z == back


def test_normalised_items_are_what_the_firmware_gave_back():
    items = firmware_mission()
    wp, speed, cam, land = items[1], items[-3], items[-2], items[-1]
    assert ardusub_normalised(wp).params == (0.0, 0.0, 0.0, 0.0)  # param2 2 reads back 0
    assert ardusub_normalised(wp).frame == ML.MAV_FRAME_GLOBAL_RELATIVE_ALT
    assert ardusub_normalised(speed).frame == 0 and ardusub_normalised(cam).frame == 0  # sent 3
    assert ardusub_normalised(speed).params == speed.params
    assert ardusub_normalised(land).params == (0.0, 0.0, 0.0, 1.0)  # param4 0 reads back 1
    assert ardusub_normalised(land).frame == ML.MAV_FRAME_GLOBAL_RELATIVE_ALT


@pytest.mark.parametrize("own_home", [(42.24943814, -70.71768805, -0.07), (0.0, 0.0, 0.0)],
                         ids=["home-set", "before-gps-home"])
def test_the_test_vehicle_keeps_what_the_firmware_keeps(own_home):
    items = firmware_mission()
    port = free_udp_port()
    with ArduSubResponder(port, home=own_home) as veh:
        with Link(f"udpin:127.0.0.1:{port}", heartbeat_timeout_s=5) as link:
            link.upload(items)
            held = link.download()
    n = len(FIRMWARE_Z)
    for seq, (_, back) in enumerate(FIRMWARE_Z, start=1):
        assert np.float32(veh.held_z(seq)) == np.float32(back), seq
        assert held[seq].z == back
        assert veh.stored[seq]["params"][1] == 0.0
    assert veh.stored[n + 1]["frame"] == 0 and veh.stored[n + 2]["frame"] == 0
    assert veh.stored[n + 3]["params"][3] == 1.0 and held[n + 3].params[3] == 1.0
    # item 0 is the vehicle's own home, never the file's line 0
    assert (held[0].lat, held[0].lon) == (pytest.approx(own_home[0], abs=1e-7),
                                          pytest.approx(own_home[1], abs=1e-7))
    assert held[0].z == pytest.approx(own_home[2], abs=1e-6)
    # the responder and ardusub_normalised agree, item by item, exactly
    for a, b in zip(items[1:], held[1:]):
        want = ardusub_normalised(a)
        assert (b.command, b.frame, b.z) == (want.command, want.frame, want.z)
        assert np.array_equal(np.float32(b.params), np.float32(want.params))
    assert differences(items, held, ardusub=True) == []
    assert differences(items, held, ardusub=False)  # each rule is a change, strictly
