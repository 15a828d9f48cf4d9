"""``auvmission plan`` end to end through the real command group."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from auvmission.cli.main import cli
from auvmission.planners.plan import SurveyPlan
from auvmission.terrain.synthetic import make_site


@pytest.fixture(scope="module")
def site_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("site")
    return make_site(rows=80, cols=80, seed=0).save(folder)


def _run(args):
    return CliRunner().invoke(cli, ["plan", *map(str, args)])


def test_plan_writes_geojson_and_prints_summary(site_files, tmp_path):
    bathy, habitat = site_files
    out = tmp_path / "plan.geojson"
    res = _run([bathy, "--vehicle", "bluerov2", "--budget", 400, "--planner", "rrt",
                "--iterations", 200, "--restarts", 2, "--seed", 3, "--habitat", habitat,
                "--param", "k_nearest=20", "-o", out])
    assert res.exit_code == 0, res.output
    for key in ("length", "M_PD", "M_K", "M_C", "M_H", "waypoints", "time"):
        assert key in res.output
    assert "held-out over 5 fits" in res.output and "in-sample" in res.output
    obj = json.loads(out.read_text())
    geom = obj["features"][0]["geometry"]
    assert geom["type"] == "LineString" and len(geom["coordinates"]) >= 2
    props = obj["features"][0]["properties"]
    assert props["planner"] == "rrt" and props["seed"] == 3 and props["budget_m"] == 400
    assert props["vehicle"] == "bluerov2" and len(props["bathymetry_sha256"]) == 64
    assert props["params"]["k_nearest"] == 20 and "m_k" in props["metrics"]
    assert props["metrics"]["held_out"]["n_fits"] == 5
    plan = SurveyPlan.load(out)
    assert plan.length_m <= 400 + 1e-2  # the file keeps coordinates to 0.1 mm
    # an existing output is kept without --overwrite
    res2 = _run([bathy, "--budget", 400, "--iterations", 10, "-o", out])
    assert res2.exit_code == 2 and "overwrite" in res2.output


@pytest.mark.parametrize("extra, needle", [
    (["--budget", "5"], "cannot resolve"),
    (["--budget", "40", "--expansion", "60"], "shorter than one expansion"),
    (["--budget", "400", "--start", "1,2"], "outside the raster"),
    (["--budget", "400", "--start", "abc"], "two numbers"),
    (["--budget", "400", "--planner", "nope"], "choose one of"),
    (["--budget", "400", "--param", "nonsense=1"], "no parameter"),
    (["--budget", "400", "--param", "novalue"], "key=value"),
    (["--budget", "400", "--vehicle", "submarine9"], "submarine9"),
])
def test_bad_input_exits_2_with_one_line(site_files, tmp_path, extra, needle):
    bathy, _ = site_files
    res = _run([bathy, *extra, "--iterations", 10, "-o", tmp_path / "p.geojson"])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.strip().splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and needle in lines[0], res.output
    assert "Traceback" not in res.output
    assert not (tmp_path / "p.geojson").exists()


def test_missing_raster(tmp_path):
    res = _run([tmp_path / "none.tif", "--budget", 400, "-o", tmp_path / "p.geojson"])
    assert res.exit_code == 2 and "no such file" in res.output


def test_help_lists_every_planner_parameter():
    res = CliRunner().invoke(cli, ["plan", "--help"])
    assert res.exit_code == 0
    out = res.output
    assert "Planner parameters (--param KEY=VALUE)" in out
    for needle in ("k_nearest: nearest tree nodes", "whole number in [1, inf), default 50",
                   "c_uct:", "shapes:", "one of gain, value, rate", "time_limit_s:"):
        assert needle in out, needle


def test_a_parameter_out_of_its_range_names_the_declaration(site_files, tmp_path):
    bathy, _ = site_files
    res = _run([bathy, "--budget", 400, "--iterations", 10, "--param", "k_nearest=0",
                "-o", tmp_path / "p.geojson"])
    assert res.exit_code == 2
    assert "rrt: k_nearest = 0: it takes a whole number in [1, inf), default 50" in res.output


def test_help_names_every_registered_planner():
    from auvmission.planners import planner_names

    res = CliRunner().invoke(cli, ["plan", "--help"])
    assert res.exit_code == 0
    line = " ".join(res.output.split("--planner TEXT", 1)[1].split("--features")[0].split())
    assert line.startswith("rrt, ")  # the default first
    for name in planner_names():
        assert name in line, line


PLANNING_COMMANDS = ("plan", "export", "campaign", "evaluate")


def test_shared_options_are_declared_once_in_common():
    """An option two of the planning commands take (the same flag for the same parameter) is
    declared in cli/common.py, not in the commands' own files; each command keeps its own
    requiredness and defaults. (export's --crs, the CRS of a CSV's columns, is another option
    than the raster's --crs of the others, which export spells --bathy-crs.)"""
    import importlib
    import re
    from pathlib import Path

    commands = {n: getattr(importlib.import_module(f"auvmission.cli.{n}"), n)
                for n in PLANNING_COMMANDS}
    options = {n: {(o, p.name) for p in c.params for o in p.opts if o.startswith("-")}
               for n, c in commands.items()}
    cli_dir = Path(importlib.import_module("auvmission.cli").__file__).parent
    for n in PLANNING_COMMANDS:
        own = set(re.findall(r'click\.option\(\s*"(-[^"]+)"', (cli_dir / f"{n}.py").read_text()))
        others = set().union(*(f for m, f in options.items() if m != n))
        shared = sorted(o for o, name in options[n] & others if o in own)
        assert not shared, f"{n}.py declares {shared}: declare them in common.py"
    budget = {n: next(p for p in c.params if p.name == "budget") for n, c in commands.items()}
    assert {n: b.required for n, b in budget.items()} == {
        "plan": True, "export": False, "campaign": True, "evaluate": False}
    for n, c in commands.items():
        opts = {p.name: p for p in c.params}
        assert opts["restarts"].default == 3 and opts["seed"].default == 0
        assert opts["output"].required
        if n != "evaluate":
            assert opts["planner"].default == "rrt"


@pytest.fixture(scope="module")
def centre(site_files):
    """(lat, lon) and (E, N) of the synthetic site's centre."""
    from auvmission.terrain.bathymetry import Bathymetry

    b = Bathymetry.open(site_files[0])
    x0, y0, x1, y1 = b.bounds
    x, y = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    lon, lat = b.xy_to_lonlat([x], [y])
    return (round(float(lat[0]), 6), round(float(lon[0]), 6)), (round(x, 1), round(y, 1))


@pytest.mark.parametrize("flag, given, needle", [
    # read as E,N (95 is no latitude): far outside the raster, and as degrees nowhere near it
    ("--launch", lambda ll, en: "95,-70.7", "did you mean LAT,LON? The raster lies at about"),
    # LON,LAT: read as LAT,LON it is far off, exchanged it is on the raster
    ("--launch", lambda ll, en: f"{ll[1]},{ll[0]}", "did you mean LAT,LON {lat},{lon}"),
    ("--start-latlon", lambda ll, en: f"{ll[1]},{ll[0]}", "did you mean LAT,LON {lat},{lon}"),
    # degrees given to the E,N option
    ("--start", lambda ll, en: f"{ll[0]},{ll[1]}", "did you mean LAT,LON {lat},{lon}?"),
    # N,E
    ("--start", lambda ll, en: f"{en[1]},{en[0]}", "did you mean E,N {e},{n}"),
])
def test_a_misread_point_is_refused_with_the_reading_that_fits(site_files, tmp_path, centre,
                                                              flag, given, needle):
    (lat, lon), (e, n) = centre
    res = _run([site_files[0], "--budget", "400", flag, given((lat, lon), (e, n)),
                "--iterations", 10, "-o", tmp_path / "p.geojson"])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.strip().splitlines() if ln.startswith("error:")]
    want = needle.format(lat=f"{lat:.10g}", lon=f"{lon:.10g}", e=f"{e:.10g}", n=f"{n:.10g}")
    assert len(lines) == 1 and want in lines[0] and "outside the raster" in lines[0], res.output
    assert "Traceback" not in res.output


def test_a_point_read_right_is_not_second_guessed(site_files, tmp_path, centre):
    (lat, lon), _ = centre
    res = _run([site_files[0], "--vehicle", "bluerov2", "--budget", 400, "--planner", "templates",
                "--launch", f"{lat},{lon}", "--iterations", 20, "--restarts", 1,
                "-o", tmp_path / "p.geojson"])
    assert res.exit_code == 0, res.output
