"""What no command expected: an exception that is a fault of auvmission is one line and exit 70
(never 1, `validate`'s "the mission fails"), its traceback only with --debug or
AUVMISSION_DEBUG=1; SIGTERM is exit 143 after the same clean-up as Ctrl-C (130); a file the
system refuses is exit 74; a closed standard output ends quietly (141)."""

from __future__ import annotations

import multiprocessing
import os
import signal
import socket
import subprocess
import sys
import time

import click
import pytest
from cli_helpers import CROP, ROOT, run

from auvmission.cli import common
from auvmission.cli.main import COMMANDS, cli


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def one_line(res, code, *fragments):
    """Exit ``code``, exactly one line on stderr holding every fragment, no traceback."""
    assert res.exit_code == code, res.output + res.stderr
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in res.output + res.stderr
    for f in fragments:
        assert f in err, err
    return err


def crash(*_, **__):
    raise ZeroDivisionError("float division by zero")


@pytest.fixture
def info_crashes(monkeypatch):
    """`info` meets a bug: the raster's reader raises something no one expected."""
    from auvmission.terrain.bathymetry import Bathymetry

    monkeypatch.setattr(Bathymetry, "open", crash)
    monkeypatch.delenv(common.DEBUG_ENV, raising=False)


def test_an_unexpected_error_is_one_line_and_exit_70(info_crashes):
    one_line(run("info", CROP), 70, "error: unexpected ZeroDivisionError: float division by "
             "zero", "`auvmission info`", "fault of auvmission",
             "report it with the command line and this message", "--debug")


def test_debug_prints_the_traceback_and_keeps_exit_70(info_crashes):
    res = run("--debug", "info", CROP)
    assert res.exit_code == 70, res.output + res.stderr
    assert "Traceback (most recent call last)" in res.stderr
    assert "ZeroDivisionError: float division by zero" in res.stderr
    # the traceback ends with the same line, less the hint to use --debug
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith("error: unexpected ZeroDivisionError") and "--debug" not in last


@pytest.mark.parametrize("value, shown", [("1", True), ("true", True), ("0", False),
                                          ("", False)])
def test_the_environment_variable_does_what_debug_does(info_crashes, value, shown):
    res = run_env({common.DEBUG_ENV: value}, "info", CROP)
    assert res.exit_code == 70, res.output + res.stderr
    assert ("Traceback" in res.stderr) is shown, res.stderr


def run_env(env, *args):
    from click.testing import CliRunner

    return CliRunner().invoke(cli, [str(a) for a in args], env=env)


def test_a_crash_in_validate_is_not_its_verdict(monkeypatch, tmp_path):
    """Exit 1 is "the mission fails": a bug while checking must not read as one."""
    from conftest import export_bluerov2_dive

    dive = export_bluerov2_dive(CROP, tmp_path)
    monkeypatch.setattr("auvmission.predive.validate.validate_file",
                        lambda *a, **k: (_ for _ in ()).throw(RuntimeError("boom\nsecond line")))
    res = run("validate", dive, "--bathy", CROP, "--vehicle", "bluerov2")
    one_line(res, 70, "unexpected RuntimeError: boom second line", "`auvmission validate`")
    assert "the mission" not in res.output  # no verdict printed


def test_a_long_message_is_shortened(monkeypatch):
    from auvmission.terrain.bathymetry import Bathymetry

    def long(*_, **__):
        raise ValueError("x" * 5000)

    monkeypatch.setattr(Bathymetry, "open", long)
    err = one_line(run("info", CROP), 70, "unexpected ValueError: xxx", "...")
    assert len(err) < common.MESSAGE_CHARS + 300


def test_a_library_exception_names_its_module(monkeypatch):
    from auvmission.terrain.bathymetry import Bathymetry

    class Odd(Exception):
        pass

    Odd.__module__ = "somelib.errors"
    monkeypatch.setattr(Bathymetry, "open", lambda *a, **k: (_ for _ in ()).throw(Odd("odd")))
    one_line(run("info", CROP), 70, "unexpected somelib.errors.")


def test_a_file_the_system_refuses_is_exit_74(monkeypatch):
    from auvmission.terrain.bathymetry import Bathymetry

    def refused(*_, **__):
        raise PermissionError(13, "Permission denied", "/data/site.tif")

    monkeypatch.setattr(Bathymetry, "open", refused)
    one_line(run("info", CROP), 74, "error: /data/site.tif: Permission denied", "permissions")


def test_an_os_error_naming_no_file_is_a_fault(monkeypatch):
    from auvmission.terrain.bathymetry import Bathymetry

    monkeypatch.setattr(Bathymetry, "open",
                        lambda *a, **k: (_ for _ in ()).throw(OSError("nothing was written")))
    one_line(run("info", CROP), 70, "unexpected OSError: nothing was written")


def test_ctrl_c_keeps_130(monkeypatch):
    from auvmission.terrain.bathymetry import Bathymetry

    monkeypatch.setattr(Bathymetry, "open",
                        lambda *a, **k: (_ for _ in ()).throw(KeyboardInterrupt()))
    res = run("info", CROP)
    assert res.exit_code == 130, res.output + res.stderr
    assert res.stderr.strip() == "interrupted; no file was left half-written"


def test_sigterm_is_143_and_the_handler_is_put_back(monkeypatch):
    from auvmission.terrain.bathymetry import Bathymetry

    def killed(*_, **__):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # the handler raises in here
        raise AssertionError("SIGTERM was not delivered")

    before = signal.getsignal(signal.SIGTERM)
    monkeypatch.setattr(Bathymetry, "open", killed)
    res = run("info", CROP)
    assert res.exit_code == 143, res.output + res.stderr
    assert res.stderr.strip() == "terminated (SIGTERM); no file was left half-written"
    assert signal.getsignal(signal.SIGTERM) is before


def _sleep():
    time.sleep(30)


@pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods(),
                    reason="no fork on this system")
def test_a_forked_worker_still_dies_of_sigterm():
    """A worker forked while the handler is in place (the evaluation's pool) inherits it: it
    must die of SIGTERM as a worker should, not raise into its task and carry on."""
    with common.sigterm_interrupts():
        p = multiprocessing.get_context("fork").Process(target=_sleep)
        p.start()
        time.sleep(0.5)
        p.terminate()  # SIGTERM
        p.join(10)
    assert p.exitcode == -signal.SIGTERM


def test_an_error_outside_the_commands_is_caught_too(monkeypatch):
    """The group's own last resort: a command whose module fails to import."""
    import importlib

    real = importlib.import_module

    def broken(name, *a, **k):
        if name.endswith(".cli.info"):
            raise RuntimeError("half-installed")
        return real(name, *a, **k)

    monkeypatch.setattr("auvmission.cli.main.importlib.import_module", broken)
    one_line(run("info", CROP), 70, "unexpected RuntimeError: half-installed")


def test_usage_errors_stay_clicks():
    res = run("info")
    assert res.exit_code == 2 and "Missing argument" in res.stderr
    assert "unexpected" not in res.stderr


def _commands(group, ctx):
    for name in group.list_commands(ctx):
        cmd = group.get_command(ctx, name)
        yield name, cmd
        if isinstance(cmd, click.Group):
            yield from ((f"{name} {n}", c) for n, c in _commands(cmd, ctx))


def test_every_command_handles_its_errors():
    ctx = click.Context(cli)
    found = dict(_commands(cli, ctx))
    assert {n for n, _ in COMMANDS} <= set(found)
    assert "vehicles show" in found
    unwrapped = [n for n, c in found.items() if not getattr(c.callback, "handles_errors", False)]
    assert unwrapped == []


# ------------------------------------------------------------------ real processes
def test_sigterm_while_waiting_for_the_vehicle(tmp_path):
    """`download` waiting for a heartbeat, stopped by `kill`: exit 143, one line, no file."""
    out = tmp_path / "held.waypoints"
    port = free_udp_port()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop(common.DEBUG_ENV, None)
    p = subprocess.Popen([sys.executable, "-m", "auvmission.cli", "download", "--connect",
                          f"udpin:127.0.0.1:{port}", "-o", str(out), "--timeout", "60"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                         cwd=ROOT)
    try:
        line = p.stdout.readline()  # printed once the link is open
        assert "waiting for a heartbeat" in line, line
        time.sleep(0.3)
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 143, err
    assert err.strip() == "terminated (SIGTERM); no file was left half-written", err
    assert not out.exists()


def test_a_closed_standard_output_ends_quietly():
    """`auvmission vehicles | head -0`: exit 141, nothing on stderr (no traceback, no
    "fault of auvmission")."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.Popen([sys.executable, "-m", "auvmission.cli", "vehicles"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=ROOT)
    p.stdout.close()  # the reader goes away before anything is written
    err = p.stderr.read().decode()
    p.wait(timeout=60)
    assert p.returncode == 141, err
    assert err == "", err
