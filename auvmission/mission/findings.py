"""Findings of the pre-dive checks: severities, the rule table, one finding, the report.

A leaf module: the validator's replay (:mod:`auvmission.predive.validate`) and the vehicle-software
format rules (:mod:`auvmission.formats.lint`) both produce :class:`Finding` objects with a rule
id from :data:`RULES`; a :class:`Report` gathers them with the totals of the replay. The rules,
their severities and texts are the rulebook's (:mod:`auvmission.limits`): a new rule is one row
there.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

import numpy as np

from ..vehicle import energy, payload
from ..core.io import jsonable
from ..limits import ERROR, RULES, WARNING

__all__ = ["ERROR", "RULES", "WARNING", "Finding", "Report"]  # RULES: the rulebook's


@dataclass
class Finding:
    rule: str
    severity: str
    message: str
    measured: float | None = None
    limit: float | None = None
    waypoint: int | None = None  # index of the waypoint the leg ends at (or the waypoint itself)
    lat: float | None = None
    lon: float | None = None
    easting: float | None = None
    northing: float | None = None
    along_track_m: float | None = None
    end_along_track_m: float | None = None
    #: the vehicle's own number for that waypoint or item (MAVLink mission item, COLA2 step)
    item: int | None = None
    #: the water level (m above the raster's vertical datum) the finding was replayed at, for
    #: the rules the water level moves (the seafloor's clearance, the depths); None: any level
    water_level_m: float | None = None

    def to_dict(self):
        d = {k: jsonable(v) for k, v in asdict(self).items()}
        if d.get("water_level_m") is None:
            d.pop("water_level_m", None)
        return d



@dataclass
class Report:
    findings: list
    totals: dict
    mission_name: str = ""
    vehicle: str = ""
    source: str | None = None
    profile: object = field(default=None, repr=False)  # validate.Profile, the replayed track
    #: what the track was checked against (``FieldGeometry.checked``: the operating area and
    #: the no-go zones, their files, SHA-256 and the track's clearance), or None: not recorded
    field: dict | None = None  # (the name shadows dataclasses.field below it in this body)
    #: the water level during the dive and ``(LOW, HIGH)`` of it (m above the raster's vertical
    #: datum) the replay was made for; None: the datum, no tide given
    water_level_m: float | None = None
    tide_range_m: tuple | None = None

    @property
    def errors(self):
        return [f for f in self.findings if f.severity == ERROR]

    @property
    def warnings(self):
        return [f for f in self.findings if f.severity == WARNING]

    @property
    def passed(self) -> bool:
        return not self.errors

    @property
    def verdict(self) -> str:
        return "PASS" if self.passed else "FAIL"

    def rules_fired(self) -> set:
        return {f.rule for f in self.findings}

    def to_dict(self) -> dict:
        return {
            "verdict": self.verdict,
            "mission": self.mission_name,
            "vehicle": self.vehicle,
            "source": self.source,
            "errors": len(self.errors),
            "warnings": len(self.warnings),
            "totals": {k: jsonable(v) for k, v in self.totals.items()},
            "findings": [f.to_dict() for f in self.findings],
            **({} if self.field is None else {"field": jsonable(self.field)}),
            **self._water_dict(),
        }

    def _water_dict(self) -> dict:
        """``water_level_m``, ``tide_range_m`` (HIGH - LOW) and the range's ends, where given."""
        if self.water_level_m is None and self.tide_range_m is None:
            return {}
        w = 0.0 if self.water_level_m is None else float(self.water_level_m)
        lo, hi = (w, w) if self.tide_range_m is None else map(float, self.tide_range_m)
        return {"water_level_m": w, "tide_range_m": hi - lo, "tide_low_m": lo,
                "tide_high_m": hi}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1)

    def to_text(self, field: bool = True) -> str:
        """The report as text; ``field``: with what the track was checked against last
        (:func:`field_lines`)."""
        lines = [f"{self.verdict}: {len(self.errors)} error(s), {len(self.warnings)} warning(s)"
                 f" - {self.mission_name or 'mission'} for {self.vehicle}"]
        if self.findings:
            # "item": the vehicle's number (QGroundControl's, the autopilot's, the file's);
            # "wp": the waypoint's index in the replayed track, 0 the start
            hdr = (f"{'severity':8} {'rule':26} {'item':>4} {'wp':>4} {'along m':>9} {'lat':>12} "
                   f"{'lon':>13}  detail")
            lines += ["", hdr, "-" * len(hdr)]
            for f in self.findings:
                item = "" if f.item is None else str(f.item)
                wp = "" if f.waypoint is None else str(f.waypoint)
                at = "" if f.along_track_m is None else f"{f.along_track_m:9.1f}"
                lat = "" if f.lat is None else f"{f.lat:12.7f}"
                lon = "" if f.lon is None else f"{f.lon:13.7f}"
                lines.append(f"{f.severity:8} {f.rule:26} {item:>4} {wp:>4} {at:>9} {lat:>12} "
                             f"{lon:>13}  {f.message}")
        t = self.totals
        lines += [
            "",
            f"distance {t['distance_m']:.0f} m, duration {t['duration_s'] / 60:.1f} min",
        ]
        water = self._water_dict()
        if water:
            lines.append(water_words(water["water_level_m"], water["tide_low_m"],
                                     water["tide_high_m"]))
        if "energy_used_pct" in t:
            lines.append(energy.describe(t))
        if "images" in t:
            lines.append(payload.describe(t))
        ends = []
        if "launch_distance_m" in t:
            ends.append(f"start {t['launch_distance_m']:.1f} m from the launch (within "
                        f"{t['launch_tolerance_m']:g} m)")
        if "recovery_distance_m" in t:
            ends.append(f"end {t['recovery_distance_m']:.1f} m from the recovery point (radius "
                        f"{t['recovery_radius_m']:g} m), the vehicle surfacing within "
                        f"{t['recovery_surfacing_within_m']:.1f} m of it (drift radius "
                        f"{t['recovery_drift_radius_m']:.1f} m)")
        if ends:
            lines.append("; ".join(ends))
        lines += [
            f"minimum altitude {_fmt(t['min_altitude_m'])} m at {_fmt(t['min_altitude_along_m'], 0)} m "
            f"along track, maximum depth {_fmt(t['max_depth_m'])} m",
            f"maximum rise {_fmt(t['max_rise_pct'])} %, maximum descent {_fmt(t['max_descent_pct'])} %",
        ]
        if field and self.field is not None:
            lines += field_lines(self.field)
        return "\n".join(lines)


def level_words(level_m: float) -> str:
    """``0.40 m above the datum`` / ``1.50 m below the datum``."""
    v = float(level_m)
    if abs(v) < 5e-3:
        return "0.00 m above the datum"
    return f"{abs(v):.2f} m {'above' if v > 0 else 'below'} the datum"


def water_words(w, lo, hi) -> str:
    """The report's line on the water level: ``water level 0.40 m above the datum (tide 1.50 m
    below .. 2.00 m above the datum)``."""
    text = f"water level {level_words(w)}"
    if hi - lo > 5e-4:
        text += f" (replayed from the lowest water, {level_words(lo)}, to the highest, " \
                f"{level_words(hi)})"
    return text


def _file(source, sha256) -> str:
    """``(zones.geojson, sha256 0123456789ab...)``: a file and the start of its hash."""
    return (f"({source or 'no file'}, "
            f"{'sha256 ' + sha256[:12] + '...' if sha256 else 'sha256 unknown'})")


def field_lines(rec) -> list:
    """What a track was checked against (the ``field`` record of a :class:`Report`, as
    ``FieldGeometry.checked`` makes it), one line each::

        checked against:
          operating area (area.geojson, sha256 0123456789ab...): track at least 42.3 m inside
            its boundary
          no-go zone 'mooring' (zones.geojson, sha256 ...): track 42.3 m from its 10 m buffer

    or ``checked against: no operating area or no-go zones given``."""
    items = field_items(rec)
    if len(items) == 1 and items[0] == NO_FIELD:
        return [f"checked against: {NO_FIELD}"]
    return ["checked against:"] + [f"  {it}" for it in items]


#: What :func:`field_items` says of a track checked against no area and no zone.
NO_FIELD = "no operating area or no-go zones given"


def field_items(rec) -> list:
    """The items of :func:`field_lines`: one per area and zone, or :data:`NO_FIELD`."""
    rec = rec or {}
    area, zones = rec.get("area"), rec.get("zones") or []
    if area is None and not zones:
        return [NO_FIELD]
    out = []
    if area is not None:
        c = area.get("clearance_m")
        where = ("track not replayed" if c is None else
                 f"track at least {c:.1f} m inside its boundary" if c >= 0 else
                 f"track leaves it by up to {-c:.1f} m")
        out.append(f"operating area {_file(area.get('source'), area.get('sha256'))}: {where}")
    for z in zones:
        c, b = z.get("clearance_m"), z.get("buffer_m") or 0.0
        where = ("track not replayed" if c is None else
                 f"track {c:.1f} m from its {b:g} m buffer" if c >= 0 else
                 f"track {-c:.1f} m inside its {b:g} m buffer" + (" (inside the zone)"
                                                                  if -c > b else ""))
        out.append(f"no-go zone {z.get('name')!r} {_file(z.get('source'), z.get('sha256'))}: "
                   f"{where}")
    return out



def _fmt(v, nd=1):
    return "n/a" if v is None or not np.isfinite(v) else f"{v:.{nd}f}"
