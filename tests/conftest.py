from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session", autouse=True)
def _own_site_cache(tmp_path_factory):
    """The commands' site cache in a folder of the test session, never the user's (a test that
    gives its own --cache-dir or sets AUVMISSION_CACHE still does)."""
    import os

    old = os.environ.get("AUVMISSION_CACHE")
    os.environ["AUVMISSION_CACHE"] = str(tmp_path_factory.mktemp("site-cache"))
    yield
    if old is None:
        os.environ.pop("AUVMISSION_CACHE", None)
    else:
        os.environ["AUVMISSION_CACHE"] = old
ROOT = Path(__file__).resolve().parent.parent
CROP = DATA / "duxbury_hull_5m_200x200.tif"
SAMPLE = ROOT / "samples" / "duxbury_hull_5m.tif"


@pytest.fixture(scope="module")
def sparus():
    """The shipped Sparus II profile."""
    from auvmission.vehicle.profile import load_vehicle

    return load_vehicle("sparus2")


@pytest.fixture(scope="module")
def rov():
    """The shipped BlueROV2 profile."""
    from auvmission.vehicle.profile import load_vehicle

    return load_vehicle("bluerov2")


@pytest.fixture(scope="module")
def rov_camera():
    """The shipped BlueROV2 profile for ArduSub built with the camera library (the mission
    triggers the camera by distance)."""
    from auvmission.vehicle.profile import load_vehicle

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

    from auvmission.terrain.bathymetry import Bathymetry
    from auvmission.cli.main import cli
    from auvmission.planners.plan import SurveyPlan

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


# ---------------------------------------------------------------------- software in the loop
# The fixtures of tests/sitl: our missions against the real ArduSub 4.1.2 (SITL binaries).
# ``ARDUSUB_SITL`` names the official build (camera library compiled out) and
# ``ARDUSUB_SITL_CAMERA`` the same source built with the camera library; ``.ci/run`` exports both
# from ``../shared/sitl/`` when it is there. A test whose binary is not named is skipped, saying
# which variable to set. Each test starts its own SITL in its ``tmp_path`` (SITL writes
# ``eeprom.bin`` and ``logs/`` into its working directory) and always stops it; on a failure the
# tail of SITL's console log is added to the report (the whole log stays in ``tmp_path``).
# They live here, not in a conftest of their own: the tests import helpers from this conftest
# by name, and a second conftest module would shadow it.
import os  # noqa: E402


def _harness():
    """tests/sitl/sitl_harness (pymavlink, subprocesses), imported when a SITL test runs."""
    import sys

    folder = str(Path(__file__).parent / "sitl")
    if folder not in sys.path:
        sys.path.insert(0, folder)
    import sitl_harness

    return sitl_harness

BINARIES = {
    "ARDUSUB_SITL": "the official ArduSub 4.1.2 SITL build, e.g. ../shared/sitl/ardusub",
    "ARDUSUB_SITL_CAMERA": "ArduSub 4.1.2 SITL built with the camera library, e.g. "
                           "../shared/sitl/ardusub-camera",
}


def sitl_binary(var) -> Path:
    """The binary ``var`` names (absolute; relative to where pytest started), or a skip."""
    value = os.environ.get(var, "").strip()
    if not value:
        pytest.skip(f"{var} is not set (the path of {BINARIES[var]}): software-in-the-loop "
                    "test not run; .ci/run sets it when ../shared/sitl has the binary")
    # absolute, not resolved: sub.parm is looked for next to the name given, even a link
    path = Path(os.path.abspath(os.path.expanduser(value)))
    if not path.is_file() or not os.access(path, os.X_OK):
        pytest.fail(f"{var}={value}: not an executable file")
    return path


def sitl_defaults(binary: Path) -> Path:
    """The autotest defaults (``sub.parm``): next to the binary, else in ../shared/sitl/."""
    for p in (binary.parent / "sub.parm", ROOT.parent / "shared" / "sitl" / "sub.parm"):
        if p.is_file():
            return p
    pytest.fail(f"no sub.parm next to {binary} (nor in ../shared/sitl/): SITL is started with "
                "--defaults sub.parm, the autotest suite's Tools/autotest/default_params/sub.parm")


@pytest.fixture(scope="session")
def ardusub() -> Path:
    return sitl_binary("ARDUSUB_SITL")


@pytest.fixture(scope="session")
def ardusub_camera() -> Path:
    return sitl_binary("ARDUSUB_SITL_CAMERA")


class SitlRun:
    """The SITL processes and ground stations of one test, all stopped at its end."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.processes = []
        self.stations = []

    def start(self, binary, home):
        proc = _harness().SitlProcess(binary, self.folder / f"sitl{len(self.processes)}", home,
                           sitl_defaults(Path(binary)))
        self.processes.append(proc)
        return proc.start()

    def connect(self, proc):
        gcs = _harness().GroundStation(proc.port)
        self.stations.append(gcs)
        return gcs

    def close(self):
        for gcs in self.stations:
            gcs.close()
        for proc in self.processes:
            proc.stop()


@pytest.fixture
def sitl(request, tmp_path):
    run = SitlRun(tmp_path)
    request.node._sitl_run = run
    yield run
    run.close()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    run = getattr(item, "_sitl_run", None)
    if run is not None and rep.failed:
        for proc in run.processes:
            rep.sections.append((f"SITL log tail ({proc.log_path})", proc.log_tail(40)))
