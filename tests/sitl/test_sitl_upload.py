"""The mission link against the real autopilot: `auvmission upload`, `download` and `validate`
of a BlueROV2 dive, with the official ArduSub 4.1.2 SITL build (``ARDUSUB_SITL``)."""

from __future__ import annotations

from sitl_harness import LAUNCH, SAMPLE, cli, distance_m, export_mission, load_items


def test_upload_download_validate(ardusub, sitl, tmp_path, record_property):
    dive = tmp_path / "dive.waypoints"
    export_wall_s = export_mission("bluerov2", dive).wall_s
    sent = load_items(dive)

    proc = sitl.start(ardusub, LAUNCH)
    gcs = sitl.connect(proc)
    start_to_heartbeat_s = gcs.first_heartbeat_wall - proc.started_wall
    # The vehicle's home set first: before it, item 0 of a download is 0, 0, 0.
    home = gcs.prepare()
    home_set_sim_s = gcs.now_ms / 1000.0
    assert distance_m(home.latitude * 1e-7, home.longitude * 1e-7, *LAUNCH) < 0.1

    # Our ground station keeps serial 0; the commands talk to the vehicle on serial 1 (TCP port
    # + 2), as a second ground station on the same vehicle. The station is pumped meanwhile.
    url = f"tcp:127.0.0.1:{proc.port + 2}"
    up = cli("upload", dive, "--connect", url, "--bathy", SAMPLE, "--vehicle", "bluerov2",
             gcs=gcs, timeout_s=120)
    assert up.returncode == 0, up
    assert f"uploaded {len(sent)} items" in up.stdout, up
    assert "read them back: identical" in up.stdout, up

    held_path = tmp_path / "held.waypoints"
    down = cli("download", "--connect", url, "-o", held_path, gcs=gcs, timeout_s=120)
    assert down.returncode == 0, down
    held = load_items(held_path)
    assert len(held) == len(sent)
    assert [w.command for w in held] == [w.command for w in sent]
    # item 0 is the vehicle's own home, at the launch
    assert distance_m(held[0].x, held[0].y, *LAUNCH) < 0.1

    check = cli("validate", held_path, "--bathy", SAMPLE, "--vehicle", "bluerov2", timeout_s=120)
    assert check.returncode == 0, check
    assert check.stdout.startswith("PASS"), check

    numbers = {"export_cli_wall_s": round(export_wall_s, 2),
               "sitl_start_to_heartbeat_wall_s": round(start_to_heartbeat_s, 3),
               "sitl_start_to_listening_wall_s": round(proc.listening_s, 3),
               "home_set_sim_s": home_set_sim_s,
               "upload_cli_wall_s": round(up.wall_s, 2),
               "download_cli_wall_s": round(down.wall_s, 2),
               "validate_cli_wall_s": round(check.wall_s, 2),
               "items": len(sent), "sitl_instance": proc.instance}
    for k, v in numbers.items():
        record_property(k, v)
    print("SITL upload:", numbers)
