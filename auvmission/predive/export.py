"""Plan -> mission -> validation gate -> dive file."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import formats
from ..core.errors import ValidationFailed
from ..formats import lint
from ..core.geo import to_lonlat
from ..core.io import atomic_write, check_output
from ..mission.model import Mission, water_levels
from .validate import validate


@dataclass
class ExportResult:
    mission: Mission
    report: object  # validate.Report
    fmt: str
    path: str | None
    written: bool


def lint_text(text: str, fmt: str, vehicle) -> list:
    """Format-rule findings for text about to be written (the rules ``fmt`` declares)."""
    return lint.lint_text(text, fmt, vehicle, "output")


def export_plan(plan, vehicle, bathymetry, path, fmt=None, vertical_mode=None, force=False,
                overwrite=False, field=None, water_level_m: float = 0.0, tide_range_m=None,
                **writer_opts) -> ExportResult:
    """Turn ``plan`` into ``vehicle``'s mission, replay it, and write it to ``path``.

    ``water_level_m``: the sea surface's height above the raster's vertical datum during the
    dive, for which the depth legs are computed; ``tide_range_m``: (LOW, HIGH) of it, over which
    the gate replays the mission (:func:`~auvmission.predive.validate.validate`).

    ``field``: the operating area and no-go zones the gate checks (default: the plan's own); a
    QGroundControl ``.plan`` also carries them as its geofence. The gate also checks the dive's
    ends against the launch and the recovery point the plan was made with (``launch``,
    ``recover``, ``recover_radius_m`` of a :class:`~auvmission.planners.plan.SurveyPlan`); a ``.plan``
    carries the recovery point as its rally point.
    The mission is written only when the validator passes it (warnings allowed) or ``force``;
    otherwise :class:`ValidationFailed` (exit code 3) carries the report. Nothing is written
    unless everything before the write succeeded, and the write is atomic.
    """
    check_output(path, overwrite)
    name = formats.format_for(path, fmt, vehicle)
    entry = formats.get(name)
    if vertical_mode is None and entry.needs_terrain_frame \
            and not getattr(vehicle, "terrain_frame", False):
        # The default is altitude where the vehicle's software has it, but in a MAVLink file
        # altitude legs need frame 10: without it, this format is flown in depth mode.
        vertical_mode = "depth"
    water_levels(water_level_m, tide_range_m)  # refused before any work
    mission = Mission.from_plan(plan, vehicle, bathymetry, vertical_mode=vertical_mode,
                                water_level_m=water_level_m)
    formats.check_vehicle_can_take(mission, name, vehicle)
    if field is None and hasattr(plan, "field_geometry"):
        field = plan.field_geometry()
    if "field" in entry.options and field is not None and not field.empty:
        writer_opts = {"field": field, **writer_opts}  # a .plan carries them as its geofence
    # the plan's launch and recovery, in the bathymetry's CRS (the plan's: Mission.from_plan
    # refuses any other)
    launch, recover = getattr(plan, "launch", None), getattr(plan, "recover", None)
    if "recover" in entry.options and recover is not None:
        lon, lat = to_lonlat(bathymetry.crs, np.array([recover[0]]), np.array([recover[1]]))
        writer_opts = {"recover": (float(lat[0]), float(lon[0])), **writer_opts}  # its rally point
    text = formats.write_text(mission, name, vehicle, **writer_opts)
    findings = lint_text(text, name, vehicle) if entry.vehicle_loads else []
    # Replay what the vehicle will actually load: the file's own numbers, read back.
    reread = entry.read_text(text, str(path))
    report = validate(reread, bathymetry, vehicle, format_findings=findings, source=str(path),
                      field=field, launch=launch, recover=recover,
                      recover_radius_m=getattr(plan, "recover_radius_m", None),
                      water_level_m=water_level_m, tide_range_m=tide_range_m)
    if not report.passed and not force:
        raise ValidationFailed(
            f"the mission failed validation ({len(report.errors)} error(s)); nothing was written "
            "(use --force to write it anyway)", report=report)

    with atomic_write(path, overwrite) as fh:
        fh.write(text)
    return ExportResult(mission, report, name, str(path), True)


def is_plan_file(path) -> bool:
    return str(path).lower().endswith((".geojson", ".json"))
