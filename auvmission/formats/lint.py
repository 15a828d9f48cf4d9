"""Format rules the vehicles' own software enforces (``FORMATS.md``), checked on the raw file.

The readers are lenient so that any file can be replayed; the rules say where a file breaks a
rule that would make the vehicle refuse it, ignore part of it, or fly it differently. Each
format's module declares its rules (the ``lint`` of its registry entry: for instance
:func:`~auvmission.formats.mavlink.lint_waypoints`, :func:`~auvmission.formats.cola2.lint_cola2`);
this module runs those of a format given by name. Each problem becomes a validator finding with
rule id ``format`` (or a warning of its own rule, such as ``ignored_item``).
"""

from __future__ import annotations

from pathlib import Path

from . import get
from ._common import format_finding
from .cola2 import lint_cola2  # noqa: F401
from .mavlink import (ARDUSUB_CAMERA, ARDUSUB_FRAMES, ARDUSUB_OK, ARDUSUB_REJECTS,  # noqa: F401
                      NAV_WITH_POSITION, lint_plan, lint_waypoints)


def lint_file(path, fmt: str, vehicle=None) -> list:
    """Findings for the raw file at ``path`` read as format ``fmt``."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        return [format_finding(f"{p}: cannot be read ({exc})")]
    return lint_bytes(raw, fmt, vehicle, str(p))


def lint_bytes(raw: bytes, fmt: str, vehicle=None, source="mission") -> list:
    """Findings for the bytes ``raw`` of a file in format ``fmt`` (none for a format without
    rules); ``source`` names the file in the messages."""
    rules = get(fmt).lint
    return [] if rules is None else rules(raw, vehicle, source)


def lint_text(text: str, fmt: str, vehicle=None, source="output") -> list:
    """Findings for ``text`` about to be written as format ``fmt``, as :func:`lint_bytes`."""
    return lint_bytes(text.encode("utf-8"), fmt, vehicle, source)
