"""Duration, energy and images through the real commands: the same numbers in `export`'s
summary, `validate`'s and its JSON report; a dive that would eat into the reserve is refused."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from click.testing import CliRunner

from auvmission.cli.main import cli

ROOT = Path(__file__).resolve().parents[2]
CROP = ROOT / "tests" / "data" / "duxbury_hull_5m_200x200.tif"


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def plan(tmp_path_factory):
    out = tmp_path_factory.mktemp("energy") / "plan.geojson"
    r = run("plan", CROP, "--vehicle", "bluerov2", "--budget", 600, "--iterations", 300,
            "--restarts", 1, "--seed", 3, "-o", out)
    assert r.exit_code == 0, r.output
    assert re.search(r"images\s+\d+ over 600 m imaged, \d+ m2 of seafloor", r.output), r.output
    return out


def test_export_and_validate_give_the_same_numbers(plan, tmp_path):
    dive = tmp_path / "dive.waypoints"
    r = run("export", plan, "--vehicle", "bluerov2", "-o", dive)
    assert r.exit_code == 0, r.output
    report = tmp_path / "r.json"
    v = run("validate", dive, "--bathy", CROP, "--vehicle", "bluerov2", "--json", report)
    assert v.exit_code == 0, v.output
    t = json.loads(report.read_text())["totals"]
    assert f"duration        {t['duration_s'] / 60:.1f} min" in r.output
    assert f"duration {t['duration_s'] / 60:.1f} min" in v.output
    assert f"energy          {t['energy_wh']:.0f} Wh of 266 Wh ({t['energy_used_pct']:.1f} %)" in r.output
    assert f"energy {t['energy_wh']:.0f} Wh of 266 Wh ({t['energy_used_pct']:.1f} %" in v.output
    assert f"{t['margin_wh']:.0f} Wh, {t['margin_pct']:.1f} % of the battery" in r.output
    assert f"margin {t['margin_wh']:.0f} Wh ({t['margin_pct']:.1f} %" in v.output
    assert f"images          {t['images']} over {t['imaged_length_m']:.0f} m" in r.output
    assert t["margin_pct"] == pytest.approx(75.0 - t["energy_used_pct"])


def test_a_dive_into_the_reserve_is_refused(plan, tmp_path):
    text = (ROOT / "vehicles" / "bluerov2.toml").read_text()
    small = tmp_path / "smallbattery.toml"
    small.write_text(re.sub(r"(?m)^battery_capacity_wh = .*$", "battery_capacity_wh = 20.0  # test",
                            text).replace('name = "bluerov2"', 'name = "smallbattery"'))
    dive = tmp_path / "dive.waypoints"
    r = run("export", plan, "--vehicle", small, "-o", dive)
    assert r.exit_code == 3 and not dive.exists(), r.output
    assert "energy_reserve" in r.output
    # written anyway with --force, then the validator fails it (exit 1) with the same rule
    assert run("export", plan, "--vehicle", small, "-o", dive, "--force").exit_code == 0
    report = tmp_path / "r.json"
    v = run("validate", dive, "--bathy", CROP, "--vehicle", small, "--json", report)
    assert v.exit_code == 1
    rep = json.loads(report.read_text())
    f = [x for x in rep["findings"] if x["rule"] == "energy_reserve"]
    assert len(f) == 1 and f[0]["severity"] == "error" and f[0]["limit"] == pytest.approx(75.0)
    assert rep["totals"]["margin_wh"] < 0 and "INTO the reserve" in v.output
