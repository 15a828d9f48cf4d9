"""Software-in-the-loop tests: our missions against the real ArduSub 4.1.2 (SITL binaries).

``ARDUSUB_SITL`` names the official build (camera library compiled out) and
``ARDUSUB_SITL_CAMERA`` the same source built with the camera library; ``.ci/run`` exports both
from ``../shared/sitl/`` when it is there. A test whose binary is not named is skipped, saying
which variable to set. Each test starts its own SITL in its ``tmp_path`` (SITL writes
``eeprom.bin`` and ``logs/`` into its working directory) and always stops it; on a failure the
tail of SITL's console log is added to the report (the whole log stays in ``tmp_path``).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from sitl_harness import ROOT, GroundStation, SitlProcess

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

    def start(self, binary, home) -> SitlProcess:
        proc = SitlProcess(binary, self.folder / f"sitl{len(self.processes)}", home,
                           sitl_defaults(Path(binary)))
        self.processes.append(proc)
        return proc.start()

    def connect(self, proc: SitlProcess) -> GroundStation:
        gcs = GroundStation(proc.port)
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
