from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data"
ROOT = Path(__file__).resolve().parent.parent
CROP = DATA / "duxbury_hull_5m_200x200.tif"
SAMPLE = ROOT / "samples" / "duxbury_hull_5m.tif"


@pytest.fixture(scope="module")
def sparus():
    """The shipped Sparus II profile."""
    from auvmission.vehicle import load_vehicle

    return load_vehicle("sparus2")


@pytest.fixture(scope="module")
def rov():
    """The shipped BlueROV2 profile."""
    from auvmission.vehicle import load_vehicle

    return load_vehicle("bluerov2")


@pytest.fixture(scope="module")
def rov_camera():
    """The shipped BlueROV2 profile for ArduSub built with the camera library (the mission
    triggers the camera by distance)."""
    from auvmission.vehicle import load_vehicle

    return load_vehicle("bluerov2-camera")


@pytest.fixture(scope="session")
def crop_path():
    if not CROP.exists():
        pytest.fail(f"{CROP} missing from the test data")
    return CROP


def export_bluerov2_dive(crop_path, folder, *extra):
    """A demo-style BlueROV2 dive: `auvmission export` of a five-waypoint survey over the crop
    (``extra``: more export options); returns the .waypoints path."""
    import numpy as np
    from click.testing import CliRunner

    from auvmission.bathymetry import Bathymetry
    from auvmission.cli.main import cli
    from auvmission.plan import SurveyPlan

    b = Bathymetry.open(crop_path)
    x0, y0, _, _ = b.bounds
    pts = [(300, 300), (400, 320), (460, 420), (380, 500), (300, 440)]
    plan = SurveyPlan(np.array([[x0 + a, y0 + c] for a, c in pts], float), b.crs,
                      vehicle="bluerov2", bathymetry_sha256=b.sha256)
    plan.save(folder / "plan.geojson", overwrite=True)
    out = folder / "dive.waypoints"
    res = CliRunner().invoke(cli, [str(a) for a in ("export", folder / "plan.geojson", "--bathy",
                                                    crop_path, "--vehicle", "bluerov2", "-o",
                                                    out, *extra)])
    assert res.exit_code == 0, res.output
    return out
