"""Interruptions are clean: Ctrl-C (SIGINT) and `kill` (SIGTERM) sent to each long command while
it works end it with 130 / 143 and one line, no traceback, no temporary file or folder left in
the output's folder, no worker process left running, and no output that was not whole.

Each command is started with work enough for a minute and signalled once it has spent a few
seconds of CPU past its start-up (read from /proc, so the point does not depend on the machine's
load); all of them run at once, so the file costs about as long as the slowest."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cli_helpers import CROP, ROOT

from auvmission.cli import common

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")

#: CPU seconds past start-up (the imports take about 1.5 s) at which the signal is sent
WORKING_CPU_S = 3.5
#: the longest a command may take to start working, and to stop once signalled (s)
START_TIMEOUT_S = 120
STOP_TIMEOUT_S = 60

#: name -> the command's arguments, OUT standing for its output folder
COMMANDS = {
    "plan": ["plan", str(CROP), "--planner", "mcts", "--budget", "1500", "--iterations",
             "800000", "--restarts", "1", "-o", "OUT/plan.geojson"],
    "export": ["export", str(CROP), "--vehicle", "bluerov2", "--budget", "1500", "--planner",
               "rrt", "--iterations", "250000", "--restarts", "1", "-o", "OUT/dive.waypoints"],
    "features": ["features", str(CROP), "--kind", "encoded", "--train", "-o", "OUT/f.tif"],
    "campaign": ["campaign", str(CROP), "--dives", "3", "--budget", "1500", "--planner", "rrt",
                 "--iterations", "250000", "--restarts", "1", "-o", "OUT/camp"],
    "evaluate": ["evaluate", str(CROP), "--budget", "1500", "--planners", "rrt", "--runs", "4",
                 "--iterations", "250000", "--jobs", "2", "-o", "OUT/ev"],
}
#: Known gaps (case -> what happens): kept visible, not asserted away.
KNOWN = {
    ("evaluate", "SIGINT"): "evaluate prints its interruption line but its process may then end "
                            "killed by SIGINT (exit -2) while its pool shuts down",
}
CASES = [(name, sig) for name in COMMANDS for sig in ("SIGINT", "SIGTERM")]
#: Seconds after which a signal is sent again to a command still running: Python drops a
#: KeyboardInterrupt raised inside importlib's module-lock callback (a known gap, seen on a
#: clean clone while numba compiled its kernels), as a user pressing Ctrl-C again would.
RESEND_S = 15


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process (0 once it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _processes_naming(text: str) -> list:
    """Processes whose command line holds ``text`` (the case's own folder)."""
    out = []
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            cmd = (p / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if text in cmd:
            out.append(f"{p.name}: {cmd[:120]}")
    return out


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory):
    """Every case started at once, each signalled when it works; -> case -> (rc, stderr, dir)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    env.pop(common.DEBUG_ENV, None)
    running = {}
    for name, sig in CASES:
        out = tmp_path_factory.mktemp(f"{name}-{sig}")
        args = [a.replace("OUT", str(out)) for a in COMMANDS[name]]
        p = subprocess.Popen([sys.executable, "-m", "auvmission.cli", *args], cwd=out,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                             env=env, start_new_session=True)
        running[name, sig] = (p, out)
    results = {}
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        waiting = dict(running)
        while waiting and time.monotonic() < deadline:
            for case, (p, out) in list(waiting.items()):
                if p.poll() is not None or _cpu_s(p.pid) >= WORKING_CPU_S:
                    if p.poll() is None:
                        p.send_signal(getattr(signal, case[1]))
                    del waiting[case]
            time.sleep(0.05)
        for case, (p, out) in running.items():
            try:
                try:
                    _, err = p.communicate(timeout=RESEND_S)
                except subprocess.TimeoutExpired:
                    p.send_signal(getattr(signal, case[1]))
                    _, err = p.communicate(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                p.kill()
                _, err = p.communicate()
                err += "\n(killed: it did not stop)"
            time.sleep(0.2)  # workers that outlive their parent would still be listed here
            results[case] = (p.returncode, err, out, _processes_naming(str(out)))
    finally:
        for p, _ in running.values():
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
    return results


@pytest.mark.parametrize("name,sig", [
    pytest.param(n, s, id=f"{n}-{s}",
                 marks=[pytest.mark.xfail(reason=KNOWN[n, s], strict=False)] if (n, s) in KNOWN
                 else []) for n, s in CASES])
def test_an_interrupted_command_ends_clean(interrupted, name, sig):
    rc, err, out, orphans = interrupted[name, sig]
    code, what = {"SIGINT": (130, "interrupted"), "SIGTERM": (143, "terminated (SIGTERM)")}[sig]
    assert rc == code, f"exit {rc}, expected {code} (was it still working?):\n{err}"
    assert "Traceback" not in err, err
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert lines and lines[-1].startswith(what), err
    assert not [ln for ln in lines if ln.startswith("error:")], err
    assert orphans == [], f"processes left running: {orphans}"
    left = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
    debris = [p for p in left if Path(p).name.startswith(".") or ".part" in p]
    assert debris == [], f"temporary files or folders left: {debris} (all: {left})"
    # true about what was kept: a line saying nothing was written leaves no file
    if "nothing" in lines[-1]:
        files = [p for p in left if (out / p).is_file()]
        assert files == [], f"{lines[-1]!r} but files were left: {files}"
