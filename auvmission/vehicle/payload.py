"""The imaging payload: camera footprint, trigger spacing, which legs are imaged, and what a dive
images (numbers of images, imaged length, imaged seafloor area).

A downward camera with fields of view ``a`` (along track) and ``c`` (across track) at an altitude
``h`` above a flat seabed images a rectangle of ``2 h tan(a / 2)`` by ``2 h tan(c / 2)``. For
consecutive images to overlap by ``p`` along track at the survey altitude, they are taken at most
``footprint_along * (1 - p)`` apart: the trigger spacing (a fixed ``trigger_distance_m`` of the
profile is used as it is; the profile loader refuses one the overlap does not allow, and a camera
whose image rate cannot keep up at cruise speed). Flying lower than the altitude at which that
spacing still gives the overlap leaves gaps between images; flying higher than the payload's
``max_altitude_m`` gives images that are too dark to use: between the two the footprint is valid.

Which legs are imaged: survey legs are, transits (and the dive and the surfacing) are not. A
mission records it per waypoint (``MissionWaypoint.imaging``, the leg that ends at it) where the
format carries it (plans turned into missions, CSV, GeoJSON, MAVLink camera commands read back);
for COLA2 files the payload's start and stop actions, run after a step, are read back from the
actions of each waypoint with the vehicle's profile (:func:`leg_imaging`).

Images along one run of consecutive imaged legs: one at its start (MAVLink ``param3 = 1``,
trigger now) and one every trigger spacing after it; the imaged seafloor area is the union of the
footprints of those images (shapely; on one leg they share a heading and overlap, so they form one
rectangle), so crossings are not counted twice.

What really triggers the camera is the profile's ``camera_control``
(:data:`~auvmission.vehicle.profile.CAMERA_CONTROLS`), and the numbers follow it:

* ``autopilot`` (ArduPilot's camera library): the trigger distance is taken as whole metres
  (``AP_Camera::set_trigger_distance(uint32_t)``; a written 0.9998 becomes 0, which switches
  distance triggering off and leaves only the one image taken at once). The spacing is the one
  the overlap needs rounded down to whole metres, so the overlap still holds; a file's own
  distances are counted as the firmware truncates them (:func:`firmware_trigger_distance_m`).
* ``interval``: the camera's own timer takes ``image_rate_hz`` images a second over the whole
  dive, transits included, whatever the mission says: along the track one every ``speed /
  rate`` metres (the footprints and the area); the validator, which knows the dive's duration,
  counts them in time (the stops at waypoints, the dive and the surfacing take images too).
* ``none``: no images.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.errors import VehicleError

#: Rounding slack (m) when counting images along a run.
_EPS_M = 1e-6


def footprint_m(payload, altitude_m: float) -> tuple[float, float]:
    """(along, across) size of one image on a flat seabed at ``altitude_m`` (m)."""
    h = float(altitude_m)
    return (2.0 * h * math.tan(math.radians(payload.fov_along_deg) / 2.0),
            2.0 * h * math.tan(math.radians(payload.fov_across_deg) / 2.0))


def overlap_spacing_m(payload, vehicle) -> float:
    """The profile's fixed trigger distance, else the widest spacing that keeps the overlap at
    the survey altitude (m)."""
    if payload.trigger_distance_m is not None:
        return float(payload.trigger_distance_m)
    along, _ = footprint_m(payload, vehicle.survey_altitude_m)
    return along * (1.0 - payload.overlap_pct / 100.0)


def firmware_trigger_distance_m(param1: float) -> float:
    """The trigger distance ArduPilot's camera library uses for a ``DO_SET_CAM_TRIGG_DIST``
    param1: float32 on the wire, converted to whole metres toward zero (0 switches distance
    triggering off)."""
    v = float(np.float32(param1))
    return float(math.trunc(v)) if math.isfinite(v) and v > 0 else 0.0


def trigger_spacing_m(payload, vehicle) -> float:
    """Distance between consecutive images as the vehicle really takes them (m): for the
    autopilot's camera library the overlap spacing rounded down to whole metres (the profile
    loader refuses one under 1 m), for the camera's own timer the distance flown at cruise speed
    between two images, else the overlap spacing."""
    d = overlap_spacing_m(payload, vehicle)
    control = getattr(payload, "camera_control", "actions")
    if control == "autopilot":
        whole = math.floor(d + 1e-9)
        if whole < 1:
            raise VehicleError(f"images {d:.4f} m apart cannot be commanded: the autopilot's camera "
                               "library triggers at whole metres (at least 1 m); lower the "
                               "payload's overlap_pct or raise the survey altitude")
        return float(whole)
    if control == "interval":
        return float(vehicle.cruise_speed_m_s) / float(payload.image_rate_hz)
    return d


def min_valid_altitude_m(payload, vehicle) -> float:
    """The lowest altitude at which the trigger spacing still gives the required overlap."""
    k = 2.0 * math.tan(math.radians(payload.fov_along_deg) / 2.0) * (1.0 - payload.overlap_pct / 100.0)
    return trigger_spacing_m(payload, vehicle) / k


def leg_spacing_m(mission, vehicle, imaged) -> np.ndarray | float:
    """The trigger spacing over each leg of ``mission`` (the leg that ends at waypoint k, k >= 1)
    as the vehicle will really take images: the camera's timer at each leg's speed, the file's
    own trigger distances as the autopilot's camera library truncates them (inf where that is
    0: only the image taken at once), else the profile's spacing for every leg."""
    payload = vehicle.payload
    control = getattr(payload, "camera_control", "actions")
    wps = mission.waypoints
    if control == "interval":
        speeds = np.array([w.speed_m_s if w.speed_m_s and math.isfinite(w.speed_m_s) and
                           w.speed_m_s > 0 else vehicle.cruise_speed_m_s for w in wps[1:]], float)
        return speeds / float(payload.image_rate_hz)
    written = [getattr(w, "trigger_distance_m", None) for w in wps[1:]]
    if control == "autopilot" and any(d is not None for d in written):
        out = np.full(len(written), np.inf)
        for k, d in enumerate(written):
            t = firmware_trigger_distance_m(d) if d is not None else 0.0
            if t > 0:
                out[k] = t
        return out
    return trigger_spacing_m(payload, vehicle)


def leg_imaging(mission, vehicle) -> np.ndarray:
    """Whether the payload is on over the leg that ends at each waypoint (index 0: False).

    A camera on its own timer is on over every leg, one nobody triggers over none; else the
    mission's own ``imaging`` flags where it has them; else the payload's start and stop
    actions among the waypoints' actions (run on arrival, COLA2); else off everywhere.
    """
    wps = mission.waypoints
    control = getattr(getattr(vehicle, "payload", None), "camera_control", "actions")
    if control in ("interval", "none"):
        # the camera's own timer runs the whole dive; a camera nobody triggers takes nothing
        out = np.full(len(wps), control == "interval")
        if len(wps):
            out[0] = False
        return out
    flags = [w.imaging for w in wps]
    if any(f is not None for f in flags):
        out = np.array([bool(f) for f in flags])
        out[0] = False
        return out
    payload = getattr(vehicle, "payload", None)
    out = np.zeros(len(wps), dtype=bool)
    if payload is None or not (payload.start_actions or payload.stop_actions):
        return out
    start = {a.id for a in payload.start_actions}
    stop = {a.id for a in payload.stop_actions}
    on = False
    for k, w in enumerate(wps):
        out[k] = on and k > 0
        ids = {a[0] for a in (w.actions or ())}
        if ids & stop:
            on = False
        if ids & start:
            on = True
    return out


def imaging_summary(xy, imaged, payload, vehicle, altitude_m: float | None = None,
                    spacing_m=None) -> dict:
    """Images, imaged length and imaged seafloor area of a track.

    ``xy``: (n, 2) waypoints in metres; ``imaged``: n - 1 flags, one per leg. The footprint is
    taken at ``altitude_m`` (default: the survey altitude). ``spacing_m``: the trigger spacing,
    one for every leg or one per leg (inf: no image after the one at the start of a run;
    default: :func:`trigger_spacing_m`).
    """
    import shapely

    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    imaged = np.asarray(imaged, dtype=bool).reshape(-1)
    h = float(vehicle.survey_altitude_m if altitude_m is None else altitude_m)
    along, across = footprint_m(payload, h)
    spacing = trigger_spacing_m(payload, vehicle) if spacing_m is None else spacing_m
    per_leg = np.ndim(spacing) > 0
    if per_leg:
        spacing = np.asarray(spacing, dtype=float).reshape(-1)
    seg = np.diff(xy, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1]) if len(xy) > 1 else np.zeros(0)
    moving = imaged & (length > 0)
    centres, legs_of = [], []
    n_runs = 0
    k = 0
    n = len(length)
    while k < n:
        if not moving[k]:
            k += 1
            continue
        j = k
        while j + 1 < n and (moving[j + 1] or (imaged[j + 1] and length[j + 1] == 0)):
            j += 1
        n_runs += 1
        run = np.arange(k, j + 1)
        run = run[length[run] > 0]
        if per_leg:
            # in units of images: each leg holds length / spacing of them; one at every whole
            # number from the run's start (none after the first where the spacing is inf)
            w = length[run] / spacing[run]
            cum = np.concatenate([[0.0], np.cumsum(w)])
            at = np.arange(0.0, np.floor(cum[-1] + _EPS_M) + 0.5, 1.0)
            leg = np.clip(np.searchsorted(cum, at, side="right") - 1, 0, len(run) - 1)
            f = np.where(w[leg] > 0, (at - cum[leg]) / np.where(w[leg] > 0, w[leg], 1.0), 0.0)
            f = np.clip(f, 0.0, 1.0)
        else:
            cum = np.concatenate([[0.0], np.cumsum(length[run])])
            at = np.arange(0.0, cum[-1] + _EPS_M, spacing)
            leg = np.clip(np.searchsorted(cum, at, side="right") - 1, 0, len(run) - 1)
            f = (at - cum[leg]) / length[run][leg]
        centres.append(xy[run][leg] + seg[run][leg] * f[:, None])
        legs_of.append(run[leg])
        k = j + 1
    if per_leg:
        on_legs = spacing[moving] if moving.any() else spacing
        finite = on_legs[np.isfinite(on_legs)]
        shown = float(finite.min()) if finite.size else float("inf")
    else:
        shown = float(spacing)
    out = {
        "footprint_along_m": along,
        "footprint_across_m": across,
        "trigger_spacing_m": shown,
        "camera_control": getattr(payload, "camera_control", "actions"),
        "imaged_runs": n_runs,
        "imaged_length_m": float(length[moving].sum()),
        "images": 0,
        "imaged_area_m2": 0.0,
    }
    if not centres:
        return out
    c = np.concatenate(centres)
    on = np.concatenate(legs_of)
    # the images of one leg share its heading and overlap (the spacing is at most the footprint),
    # so their union is one rectangle from the first image's back to the last one's front
    keys, first = np.unique(on, return_index=True)
    last = np.append(first[1:], len(on)) - 1
    u = seg[keys] / length[keys][:, None]  # along track
    v = np.column_stack([-u[:, 1], u[:, 0]])  # across track
    back = c[first] - u * along / 2
    front = c[last] + u * along / 2
    corners = np.stack([back - v * across / 2, front - v * across / 2, front + v * across / 2,
                        back + v * across / 2], axis=1)
    out["images"] = int(len(c))
    out["imaged_area_m2"] = float(shapely.union_all(shapely.polygons(corners)).area)
    return out


def plan_imaging(plan, vehicle) -> dict | None:
    """What a plan images with ``vehicle``'s payload (survey legs imaged); None without one."""
    payload = getattr(vehicle, "payload", None)
    if payload is None or plan.waypoints is None or len(plan.waypoints) < 2:
        return None
    kinds = plan.leg_kinds or ["survey"] * (len(plan.waypoints) - 1)
    control = getattr(payload, "camera_control", "actions")
    if control in ("interval", "none"):  # the camera's own timer, or nobody triggers it
        imaged = np.full(len(kinds), control == "interval")
    else:
        imaged = np.array([k == "survey" for k in kinds])
    out = imaging_summary(plan.waypoints, imaged, payload, vehicle)
    out["leg_imaged"] = [bool(v) for v in imaged]
    return out


#: How each camera control takes its images, for the summaries.
_HOW = {
    "autopilot": "by the autopilot's camera library",
    "interval": "by the camera's own timer, the whole dive",
}


def camera_words(summary: dict) -> str:
    """How often and by what the images are taken: "one every 1.00 m, by the autopilot's camera
    library"."""
    control = summary.get("camera_control", "actions")
    if control == "none":
        return "the profile's camera is not triggered: camera_control none"
    d = summary["trigger_spacing_m"]
    every = (f"one every {d:.2f} m" if d is not None and math.isfinite(d) else
             "distance triggering off: one image at each start")
    how = _HOW.get(control)
    return every + (f", {how}" if how else "")


def describe(summary: dict) -> str:
    """One line for the CLI summaries."""
    if summary.get("camera_control", "actions") == "none":
        return f"no images ({camera_words(summary)})"
    return (f"{summary['images']} images over {summary['imaged_length_m']:.0f} m, "
            f"{summary['imaged_area_m2']:.0f} m2 of seafloor (footprint "
            f"{summary['footprint_along_m']:.2f} x {summary['footprint_across_m']:.2f} m, "
            f"{camera_words(summary)})")
