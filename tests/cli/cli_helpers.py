"""What every end-to-end CLI test needs: run a command, and check a clean one-line error."""

from __future__ import annotations

from pathlib import Path

from click.testing import CliRunner

from auvmission.cli.main import cli

ROOT = Path(__file__).resolve().parents[2]
CROP = ROOT / "tests" / "data" / "duxbury_hull_5m_200x200.tif"


def run(*args):
    """``auvmission ARGS...`` through the real command group (stderr kept apart)."""
    return CliRunner().invoke(cli, [str(a) for a in args])


def assert_clean_error(res, *fragments, code: int = 2):
    """Exit code ``code``, one line on stderr starting with 'error:', no traceback."""
    assert res.exit_code == code, res.output
    err = res.stderr.strip()
    assert err.startswith("error: ") and len(err.splitlines()) == 1, err
    assert "Traceback" not in res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)
    for f in fragments:
        assert f in err, err
