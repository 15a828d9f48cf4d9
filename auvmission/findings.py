"""Findings of the pre-dive checks: severities, the rule table, one finding, the report.

A leaf module: the validator's replay (:mod:`auvmission.validate`) and the vehicle-software
format rules (:mod:`auvmission.formats.lint`) both produce :class:`Finding` objects with a rule
id from :data:`RULES`; a :class:`Report` gathers them with the totals of the replay. A new rule
is one row in :data:`RULES`.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

import numpy as np

from . import energy, payload
from .io import jsonable

ERROR = "error"
WARNING = "warning"

RULES = {
    "seafloor_unknown": (ERROR, "seafloor unknown under the track (outside the raster or nodata)"),
    "grounding": (ERROR, "the vehicle reaches the seafloor (altitude at or below 0)"),
    "altitude_below_min": (ERROR, "altitude below the vehicle's minimum safe altitude"),
    "depth_beyond_rating": (ERROR, "vehicle depth beyond its rated depth"),
    "shallower_than_operating": (WARNING, "vehicle shallower than its minimum operating depth"),
    "rise_too_steep": (ERROR, "profile rises more steeply than the vehicle can climb"),
    "descent_too_steep": (ERROR, "profile descends more steeply than the vehicle can dive"),
    "turn": (WARNING, "turn the vehicle cannot make within the waypoint tolerance"),
    "leg_too_long": (ERROR, "leg longer than the vehicle's software accepts"),
    "energy_reserve": (ERROR, "the dive's energy eats into the battery's reserve"),
    "format": (ERROR, "file breaks a rule the vehicle's software enforces"),
    "ignored_item": (WARNING, "item the vehicle's software accepts but silently ignores"),
    "zero_length_leg": (WARNING, "zero-length leg"),
    "duplicate_waypoint": (WARNING, "duplicate waypoint"),
    "outside_operating_area": (ERROR, "the track leaves the operating area"),
    "inside_no_go_zone": (ERROR, "the track comes within a no-go zone's buffer"),
    "unsafe_within_drift": (ERROR, "within the navigation-drift radius of the track the seafloor "
                                   "is unknown or too shallow, or a zone or the area's boundary "
                                   "is that close"),
    "payload_switching": (WARNING, "the imaging payload is off over a survey leg or on over a "
                                   "transit"),
    "camera_trigger": (WARNING, "a camera command the vehicle's firmware cannot run, or reads "
                                "as a different trigger distance"),
    "imaging_altitude": (WARNING, "over an imaged leg the altitude leaves the band where the "
                                  "images overlap and are usable"),
    "launch_position": (ERROR, "the mission does not start at the launch (farther than the "
                               "vehicle's initial position error)"),
    "recovery_position": (ERROR, "the mission does not end within the recovery radius, the "
                                 "navigation drift at the end included where the radius leaves "
                                 "room for it"),
}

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

    def to_dict(self):
        return {k: jsonable(v) for k, v in asdict(self).items()}



@dataclass
class Report:
    findings: list
    totals: dict
    mission_name: str = ""
    vehicle: str = ""
    source: str | None = None
    profile: object = field(default=None, repr=False)  # validate.Profile, the replayed track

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
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1)

    def to_text(self) -> str:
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
        return "\n".join(lines)



def _fmt(v, nd=1):
    return "n/a" if v is None or not np.isfinite(v) else f"{v:.{nd}f}"
