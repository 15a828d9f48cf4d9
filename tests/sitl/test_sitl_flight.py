"""A BlueROV2 survey flown by the real autopilot: ArduSub 4.1.2 SITL built with the camera
library (``ARDUSUB_SITL_CAMERA``) flies a `bluerov2-camera` export in AUTO, and what it did is
held against the validator's prediction of the same file.

Asserted on the vehicle's own reports and its simulated clock (never on wall time): every NAV
item reached, the end of the dive within the recovery radius of the launch, the flown duration
within the prediction's window (the prediction never under the flown time, at most 10 % over
it), and the images it took within 5 % of the images predicted.
"""

from __future__ import annotations

import time

from auvmission.vehicle.profile import load_vehicle
from sitl_harness import LAUNCH, ML, distance_m, export_mission, is_nav, load_items, predict

VEHICLE = "bluerov2-camera"
#: The prediction's window on the flown duration: never under it (safety), at most 10 % over
#: it (honesty). A check of the real vehicle: not to be widened to make a flight pass.
DURATION_OVER_MAX = 0.10
#: The predicted images against the images taken (CAMERA_FEEDBACK), either way.
IMAGES_TOLERANCE = 0.05


def test_flight_against_prediction(ardusub_camera, sitl, tmp_path, record_property):
    dive = tmp_path / "dive.waypoints"
    export_wall_s = export_mission(VEHICLE, dive).wall_s
    totals = predict(dive, VEHICLE, tmp_path / "prediction.json")
    items = load_items(dive)
    home = (items[0].x, items[0].y)
    assert distance_m(*home, *LAUNCH) < 0.01
    nav = [w.seq for w in items[1:] if is_nav(w.command)]
    land = [w.seq for w in items[1:] if w.command == ML.MAV_CMD_NAV_LAND]  # ArduSub: surface
    assert land and land[-1] == nav[-1], "the dive must end with NAV_LAND (surfacing)"
    recovery_radius_m = load_vehicle(VEHICLE).waypoint_tolerance_m  # --recover-radius default

    proc = sitl.start(ardusub_camera, home)
    gcs = sitl.connect(proc)
    start_to_heartbeat_s = gcs.first_heartbeat_wall - proc.started_wall
    gcs.prepare()
    t0 = time.monotonic()
    count = gcs.upload(dive)
    upload_wall_s = time.monotonic() - t0
    assert count == len(items)
    gcs.arm()
    gcs.wait_ekf_position()
    # Caps only, so that a stuck vehicle fails with a message: the window is asserted below.
    sim_cap_s = 1.5 * totals["duration_s"] + 60.0
    flight = gcs.fly(land[-1], sim_cap_s=sim_cap_s, wall_cap_s=120.0 + 0.4 * sim_cap_s)

    flown_s = flight.duration_s
    predicted_s = totals["duration_s"]
    images = len(flight.camera_feedback)
    predicted_images = totals["images"]
    end = flight.position_at(flight.t_done_ms)
    end_off_m = distance_m(end[1], end[2], *LAUNCH)
    numbers = {"export_cli_wall_s": round(export_wall_s, 2),
               "sitl_start_to_heartbeat_wall_s": round(start_to_heartbeat_s, 3),
               "upload_wall_s": round(upload_wall_s, 3),
               "auto_sim_s": flight.t_auto_ms / 1000.0, "flown_sim_s": flown_s,
               "flight_wall_s": round(flight.wall_s, 1),
               "predicted_s": round(predicted_s, 1),
               "predicted_over_flown_pct": round(100.0 * (predicted_s / flown_s - 1.0), 2),
               "images": images, "predicted_images": predicted_images,
               "end_from_launch_m": round(end_off_m, 2), "end_depth_m": end[3],
               "sitl_instance": proc.instance}
    for k, v in numbers.items():
        record_property(k, v)
    print("SITL flight:", numbers)

    missed = [s for s in nav if not flight.reached_any(s)]
    assert not missed, (f"NAV items never reached: {missed} (MISSION_ITEM_REACHED "
                        f"{sorted(flight.reached)}, 'Reached command #N' "
                        f"{sorted(flight.reached_text)})")
    assert end_off_m <= recovery_radius_m, (
        f"the dive ended {end_off_m:.2f} m from the launch, outside the {recovery_radius_m:g} m "
        "recovery radius")
    assert end[3] < 0.5, f"NAV_LAND reached at {end[3]:.2f} m depth, not at the surface"

    assert predicted_s >= flown_s, (
        f"the validator predicts {predicted_s:.1f} s, under the {flown_s:.1f} s flown "
        f"(simulated, AUTO to surfaced): unsafe; {_parts(totals)}")
    assert predicted_s <= (1.0 + DURATION_OVER_MAX) * flown_s, (
        f"the validator predicts {predicted_s:.1f} s, {100 * (predicted_s / flown_s - 1):.1f} % "
        f"over the {flown_s:.1f} s flown (at most {100 * DURATION_OVER_MAX:g} %); "
        f"{_parts(totals)}")

    idx = [i for _, i, _, _ in flight.camera_feedback]
    assert idx == list(range(1, images + 1)), "CAMERA_FEEDBACK img_idx not 1..N: images missed"
    assert abs(images - predicted_images) <= IMAGES_TOLERANCE * predicted_images, (
        f"{images} images taken (CAMERA_FEEDBACK), {predicted_images} predicted")


def _parts(totals) -> str:
    """The prediction's parts, for a failure message."""
    return "prediction: " + ", ".join(
        f"{k[len('duration_'):-2]} {v:.1f} s" for k, v in totals.items()
        if k.startswith("duration_") and k.endswith("_s") and k != "duration_s")
