"""``auvmission vehicles`` end to end through the real command group."""

from __future__ import annotations

from click.testing import CliRunner

from auvmission.cli.main import cli
from auvmission.vehicle.profile import load_vehicle


def test_vehicles_lists_profiles():
    res = CliRunner().invoke(cli, ["vehicles"])
    assert res.exit_code == 0, res.output
    lines = res.output.strip().splitlines()
    names = [ln.split(":")[0] for ln in lines]
    assert {"sparus2", "bluerov2", "generic"} <= set(names)
    assert any("cola2" in ln for ln in lines if ln.startswith("sparus2"))


def test_vehicles_show_prints_every_field_with_units():
    res = CliRunner().invoke(cli, ["vehicles", "show", "sparus2"])
    assert res.exit_code == 0, res.output
    out = res.output
    for key in ("cruise_speed_m_s", "max_turn_rate_deg_s", "min_turn_radius_m", "survey_altitude_m",
                "min_safe_altitude_m", "min_operating_depth_m", "max_depth_m", "max_rise_pct",
                "max_descent_pct", "endurance_m", "reserve_pct", "usable_endurance_m",
                "waypoint_tolerance_m", "max_leg_length_m", "default_format", "altitude_mode",
                "terrain_frame"):
        assert key in out
    assert "[m/s]" in out and "[deg/s]" in out
    assert "750" in out and "cola2" in out


def test_vehicles_show_a_path(tmp_path):
    text = open(load_vehicle("generic").source).read().replace('name = "generic"', 'name = "mine"')
    p = tmp_path / "mine.toml"
    p.write_text(text)
    res = CliRunner().invoke(cli, ["vehicles", "show", str(p)])
    assert res.exit_code == 0, res.output
    assert "mine" in res.output and str(p) in res.output


def test_vehicles_show_unknown_is_one_line_error():
    res = CliRunner().invoke(cli, ["vehicles", "show", "nautilus"])
    assert res.exit_code == 2
    assert "Traceback" not in res.output
    err = res.stderr if hasattr(res, "stderr") else res.output
    assert "unknown vehicle 'nautilus'" in err and "sparus2" in err


def test_vehicles_show_bad_profile(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("cruise_speed = 1.0\n")
    res = CliRunner().invoke(cli, ["vehicles", "show", str(p)])
    assert res.exit_code == 2
    assert "cruise_speed" in res.output + getattr(res, "stderr", "")
