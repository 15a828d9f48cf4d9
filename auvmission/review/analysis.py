"""The review of a flown dive (:class:`~.logs.FlownDive`) against its mission, the validator's
prediction and the feature space.

Definitions
-----------
* **NAV items**: the mission's waypoints after the home (line 0 of a ``.waypoints``): M of them,
  numbered as the vehicle numbers its items (``MissionWaypoint.item``; the waypoint's index for a
  format without such numbers). Leg k runs from NAV item k - 1 (the home for the first) to NAV
  item k.
* **Reached**: the vehicle said so after the AUTO start: MISSION_ITEM_REACHED, or the text
  "Reached command #N". ArduSub reports a waypoint followed by DO items under the number of the
  first of those (MISSION_ITEM_REACHED 2 for waypoint 1 when item 2 is DO_CHANGE_SPEED), so a
  number is credited to the NAV item at or before it. A navigation CSV with ``mission_current``
  reaches item a when the current item moves on from a. A final surfacing item (NAV_LAND) the
  log does not report (a dataflash log has no message for it) is reached at the first position
  at the surface (depth at most :data:`~.logs.SURFACE_M`) after it started (after the item before
  it was reached). A log without any progress information (a CSV of positions) reaches each item
  in turn where the vehicle comes within the waypoint radius of it horizontally and
  :data:`VERTICAL_REACH_M` in depth.
* **Flown duration**: from the AUTO start (the first switch into AUTO, armed; the origin of every
  time of the review) to the moment the last NAV item was reached; when it was not, to the end
  of that AUTO period (the vehicle left AUTO or disarmed) or, still in AUTO, to the log's last
  position. ``end`` says which.
* **Leg samples**: the positions in AUTO from the AUTO start to the end of the flown duration,
  each assigned to the leg being flown: between the moments two consecutive reached NAV items
  were reached, to the one leg between them, or, where items in between were not reached, to
  the nearest of those legs; after the last item reached, to the leg to the next one.
* **Cross-track error**: the horizontal distance of a leg's sample from the straight line through
  the leg's two NAV items; for a vertical leg (shorter than :data:`VERTICAL_LEG_M` horizontally:
  the dive in place, the surfacing) the horizontal distance from the waypoint. **Depth error**:
  the sample's depth less the commanded depth at its place along the leg (linear between the
  two NAV items' depths, as ArduSub's waypoint controller moves its target), on legs between two
  depth-mode items that are not vertical. Maxima and 95th percentiles of the absolute values, per
  leg and over all leg samples (with the 99th).
* **Images**: the camera's own reports (CAMERA_FEEDBACK, CAM) from the AUTO start to the end of
  the AUTO period. **Planned images**: counted as the validator counts them
  (:func:`auvmission.vehicle.payload.imaging_summary`) for the vehicle profile
  (``profile``), and from the mission's own camera commands as ArduPilot's camera library takes
  them (whole metres; ``mission_commands``), which is what a log's camera reports are compared
  with when the mission has such commands.
* **Energy used**: the log's consumed energy at the end of the flown duration less that at the
  AUTO start, against the validator's prediction for the mission.
* **Coverage** (with the bathymetry): the held-out M_K and M_C
  (:mod:`auvmission.featurespace.heldout`) of the flown track (its positions in AUTO under
  water, projected to the raster's CRS) and, for comparison, of the mission's planned track; per
  held-out fit, the mixture clusters no flown sample falls in and, for each, the cell of that
  cluster nearest the flown track.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import formats
from .. import pipeline
from ..core.errors import FeatureError, InputError
from ..core.geo import from_lonlat, to_lonlat
from ..core.io import jsonable
from ..featurespace.heldout import summarise
from ..featurespace.metrics import path_points
from ..featurespace.space import FeatureSpace
from ..predive.validate import validate, validate_file
from ..vehicle.payload import (firmware_trigger_distance_m, imaging_summary, leg_imaging,
                               leg_spacing_m)
from .logs import SURFACE_M, FlownDive

#: A leg shorter than this horizontally (m) is vertical: the dive in place, the surfacing.
VERTICAL_LEG_M = 1.0
#: A log without progress information reaches a waypoint within this depth of it (m).
VERTICAL_REACH_M = 0.5
#: The vehicle's stored mission matches the file within these (m): the vehicle keeps positions
#: to 1e-7 degrees and depths to whole centimetres, truncated.
MATCH_HORIZONTAL_M = 1.0
MATCH_DEPTH_M = 0.05
#: A track that never comes this near (m) any of the mission's waypoints flew another mission.
FAR_M = 200.0
#: MAVLink commands that are NAV items (as the MAVLink reader reads them).
NAV_COMMANDS = (16, 17, 18, 19, 21)
#: Cells labelled in the first block when looking for the nearest cell of a cluster.
LABEL_BLOCK = 20_000


@dataclass
class Review:
    """The review's numbers (``data``, what ``--json`` writes) and the arrays its figures draw."""

    data: dict
    crs: str  # of the xy arrays below
    track_xy: np.ndarray  # the positions in AUTO, (n, 2)
    track_t: np.ndarray  # seconds since the AUTO start
    track_depth: np.ndarray
    track_leg: np.ndarray  # leg of each sample (0: not a leg sample)
    track_commanded: np.ndarray  # the commanded depth at each sample's place (NaN: none)
    mission_xy: np.ndarray
    mission_depth: np.ndarray
    images_xy: np.ndarray
    images_t: np.ndarray
    reached_t: np.ndarray  # per NAV item, seconds since the AUTO start (NaN: not reached)
    unvisited_xy: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    bathymetry: object = None

    def to_dict(self) -> dict:
        return jsonable(self.data)

    def summary_lines(self) -> list:
        """The review in a few lines, for the terminal."""
        d = self.data
        p, t, tr = d["progress"], d["timing"], d["track"]
        lines = [f"review of {d['log']['path']} ({d['log']['kind']}) against "
                 f"{d['mission']['path']}",
                 f"waypoints: {p['text']}" + (f" (not reached: items "
                                              f"{', '.join(str(i) for i in p['not_reached'])})"
                                              if p["not_reached"] else ""),
                 f"flown duration: {t['duration_s']:.1f} s ({t['duration_s'] / 60:.2f} min), "
                 f"AUTO -> {t['end']}"]
        if t.get("surfacing_started_s") is not None:
            lines.append(f"surfacing started at {t['surfacing_started_s']:.1f} s"
                         + (f", at the surface at {t['surfaced_s']:.1f} s"
                            if t.get("surfaced_s") is not None else ""))
        lines.append(f"track: {tr['horizontal_m']:.0f} m horizontally, max depth "
                     f"{_m(tr['max_depth_m'])}; cross-track error max "
                     f"{_m(tr['xtrack_max_m'])}, p95 {_m(tr['xtrack_p95_m'])}; depth error max "
                     f"{_m(tr['depth_error_max_m'])}, p95 {_m(tr['depth_error_p95_m'])}")
        im = d["images"]
        if im["taken"] is None:
            lines.append("images: the log has no camera events")
        else:
            planned = im.get("planned")
            lines.append(f"images: {im['taken']} taken"
                         + (f" of {planned} planned ({im['planned_from']})" if planned is not None
                            else "")
                         + (f", first at {im['first_s']:.1f} s, last at {im['last_s']:.1f} s"
                            if im["taken"] else ""))
        e = d["energy"]
        if e["used_wh"] is not None or e["used_mah"] is not None:
            words = [f"{e['used_wh']:.1f} Wh" if e["used_wh"] is not None else None,
                     f"{e['used_mah']:.0f} mAh" if e["used_mah"] is not None else None]
            line = "energy used: " + ", ".join(w for w in words if w)
            if e.get("predicted_wh") is not None:
                line += f" (validator's prediction {e['predicted_wh']:.1f} Wh)"
            lines.append(line)
        pr = d.get("prediction")
        if pr:
            lines.append(f"validator: {pr['verdict']}, predicted {pr['duration_s']:.1f} s "
                         f"(flown {t['duration_s'] / pr['duration_s'] * 100:.1f} % of it)"
                         if pr.get("duration_s") else f"validator: {pr['verdict']}")
        c = d.get("coverage")
        if c:
            pl = c.get("planned") or {}
            lines.append(f"coverage (held-out, {c['n_fits']} fits): M_K {c['flown']['m_k']:.2f} "
                         f"+- {c['flown']['m_k_std']:.2f}"
                         + (f" (planned {pl['m_k']:.2f})" if pl else "")
                         + f", M_C {c['flown']['m_c']:.2f} +- {c['flown']['m_c_std']:.2f}"
                         + (f" (planned {pl['m_c']:.2f})" if pl else "")
                         + f"; clusters not visited: {c['unvisited_mean']:.1f} per fit "
                         f"({', '.join(str(n) for n in c['unvisited_per_fit'])})")
            near = c.get("nearest_unvisited")
            if near:
                lines.append(f"nearest unvisited cluster cell: {near['distance_m']:.0f} m from "
                             f"the track at {near['lat']:.6f}, {near['lon']:.6f} (fit "
                             f"{near['fit']}, cluster {near['cluster']})")
        for n in d.get("notes", []):
            lines.append(f"note: {n}")
        return lines


def _m(v) -> str:
    return "n/a" if v is None else f"{v:.2f} m"


def _stats(values) -> dict:
    v = np.abs(np.asarray(values, dtype=float))
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"max": None, "p95": None, "p99": None}
    return {"max": float(v.max()), "p95": float(np.percentile(v, 95)),
            "p99": float(np.percentile(v, 99))}


# ---------------------------------------------------------------------------- matching
def _is_mavlink(mission) -> bool:
    """Whether ``mission`` was read from a format of MAVLink mission items (one a MAVLink link
    uploads: its item numbers are those an ArduPilot log reports)."""
    entry = formats.of(mission)
    return entry is not None and bool(entry.uploadable)


def _check_vehicle_mission(dive: FlownDive, mission, mission_label: str, notes: list) -> None:
    """Refuse a mission file other than the one the vehicle held; note what differs harmlessly
    (DO items' parameters the review reads: the camera trigger distance)."""
    vm = dive.vehicle_mission
    if not vm or not _is_mavlink(mission):
        return
    fix = "give the mission file that was uploaded for this dive (--mission)"
    wps = mission.waypoints
    last = max(w.item for w in wps[1:])
    count = dive.vehicle_mission_count or (max(vm) + 1)
    if count < last + 1:
        raise InputError(f"{dive.source}: the vehicle held {count} mission items, fewer than the "
                         f"{last + 1} of {mission_label}; {fix}")
    for w in wps[1:]:
        v = vm.get(w.item)
        if v is None:
            continue  # not in the download the log holds
        cmd, _, lat, lon, z, _ = v
        if cmd not in NAV_COMMANDS:
            raise InputError(f"{dive.source}: item {w.item} is command {cmd} on the vehicle but a "
                             f"waypoint in {mission_label}; {fix}")
        x, y = from_lonlat(mission.crs, [lon], [lat])
        d = float(np.hypot(float(x[0]) - w.x, float(y[0]) - w.y))
        if d > MATCH_HORIZONTAL_M:
            raise InputError(f"{dive.source}: item {w.item} is {d:.1f} m from its place in "
                             f"{mission_label} ({lat:.7f}, {lon:.7f} on the vehicle, "
                             f"{w.lat:.7f}, {w.lon:.7f} in the file); {fix}")
        if w.mode == "depth" and abs(-z - w.depth_m) > MATCH_DEPTH_M:
            raise InputError(f"{dive.source}: item {w.item} is at {-z:.2f} m on the vehicle, "
                             f"{w.depth_m:.2f} m in {mission_label}; {fix}")
    if count > last + 1:
        notes.append(f"the vehicle held {count} items, {count - last - 1} after the last NAV item "
                     f"of {mission_label}")
    held = sorted({round(v[5], 6) for v in vm.values() if v[0] == 206 and v[5] > 0})
    written = sorted({round(w.trigger_distance_m, 6) for w in wps
                      if w.trigger_distance_m is not None and w.trigger_distance_m > 0})
    if held and written and held != written:
        notes.append(f"camera trigger distance {', '.join(f'{d:g}' for d in held)} m on the "
                     f"vehicle, {', '.join(f'{d:g}' for d in written)} m in {mission_label}: the "
                     "images planned from the file's commands differ from what was flown")


def _check_near(dive, mission, track_xy, mission_label):
    """Refuse a log whose track never comes near the mission (a log of another dive)."""
    wp = mission.xy()
    if not len(track_xy):
        return
    step = max(1, len(track_xy) // 2000)
    t = track_xy[::step]
    d = np.hypot(t[:, None, 0] - wp[None, :, 0], t[:, None, 1] - wp[None, :, 1]).min()
    if d > FAR_M:
        raise InputError(f"{dive.source}: the flown track never comes within {FAR_M:.0f} m of a "
                         f"waypoint of {mission_label} (nearest {d:.0f} m): a log of another "
                         "dive? give the mission it flew")


# ---------------------------------------------------------------------------- progress
def _credit(seq: int, nav_items: list) -> int | None:
    """The NAV item a reported item number stands for: the NAV item at or before it."""
    best = None
    for k, item in enumerate(nav_items):
        if item <= seq:
            best = k
    return best


def _reach_times(dive: FlownDive, mission, nav_items, t0, t_stop, track_xy, radius_m):
    """Per NAV item (index into ``nav_items``): (time or NaN, how)."""
    m = len(nav_items)
    times = np.full(m, np.nan)
    how = [None] * m
    events = [(t, seq, h) for t, seq, h in dive.reached if t >= t0 - 1e-6]
    if dive.item is not None:
        ok = dive.in_auto(dive.t_s) & (dive.t_s >= t0) & (dive.item >= 0)
        idx = np.flatnonzero(ok)
        for a, b in zip(idx[:-1], idx[1:]):
            if dive.item[b] > dive.item[a]:
                events.append((float(dive.t_s[b]), int(dive.item[a]), "mission_current"))
    for t, seq, h in sorted(events):
        k = _credit(seq, nav_items)
        if k is None or t > t_stop:
            continue
        if not np.isfinite(times[k]) or t < times[k]:
            times[k], how[k] = t, h
    wps = mission.waypoints[1:]
    if not events:
        _reach_by_position(dive, wps, t0, t_stop, track_xy, radius_m, times, how)
        return times, how
    # a final surfacing the log does not report: the first position at the surface after it
    # started (after the item before it was reached)
    last = m - 1
    if not np.isfinite(times[last]) and wps[last].mode == "surface":
        after = times[last - 1] if last > 0 and np.isfinite(times[last - 1]) else None
        starts = [t for t, seq, _ in dive.started if seq == nav_items[last] and t >= t0]
        begin = max([v for v in (after, starts[0] if starts else None) if v is not None],
                    default=None)
        if begin is not None:
            sel = np.flatnonzero((dive.t_s > begin) & (dive.t_s <= t_stop)
                                 & (dive.depth_m <= SURFACE_M))
            if sel.size:
                times[last], how[last] = float(dive.t_s[sel[0]]), "surfaced"
    return times, how


def _reach_by_position(dive, wps, t0, t_stop, track_xy, radius_m, times, how):
    """Reach each item in turn: once the vehicle is within its radius (module notes), at the
    nearest it comes before it draws away again (ArduSub stops at its waypoints)."""

    def closeness(i, k):
        w = wps[k]
        dh = math.hypot(track_xy[i, 0] - w.x, track_xy[i, 1] - w.y)
        dz = dive.depth_m[i] - w.depth_m if w.mode in ("depth", "surface") else 0.0
        up = dive.depth_m[i] <= SURFACE_M if w.mode == "surface" else abs(dz) <= VERTICAL_REACH_M
        return dh <= radius_m[k] and up, math.hypot(dh, dz)

    sel = np.flatnonzero((dive.t_s >= t0) & (dive.t_s <= t_stop) & dive.in_auto(dive.t_s))
    k, best = 0, None  # best: (distance, sample) since the vehicle came within the radius
    for i in sel:
        if k >= len(wps):
            break
        inside, d = closeness(i, k)
        if best is not None and (d > best[0] + 1e-3 or not inside):
            times[k], how[k] = float(dive.t_s[best[1]]), "position"
            k, best = k + 1, None
            if k >= len(wps):
                break
            inside, d = closeness(i, k)
        if inside and (best is None or d <= best[0] + 1e-3):
            best = (d, i)
    if best is not None and k < len(wps):
        times[k], how[k] = float(dive.t_s[best[1]]), "position"


def _segment_distance(p, a, b):
    """Horizontal distance of points ``p`` (n, 2) from the segment a-b."""
    u = b - a
    L2 = float(u @ u)
    if L2 == 0:
        return np.hypot(*(p - a).T)
    f = np.clip(((p - a) @ u) / L2, 0.0, 1.0)
    return np.hypot(*(p - (a + f[:, None] * u)).T)


def _assign_legs(t, xy, bounds, wxy):
    """Leg (1..M) of each sample at times ``t``: ``bounds`` = [(t_from, t_to, first_leg,
    last_leg)] blocks (module notes)."""
    leg = np.zeros(len(t), dtype=int)
    for t_from, t_to, lo, hi in bounds:
        sel = np.flatnonzero((t > t_from) & (t <= t_to))
        if not sel.size or hi < lo:
            continue
        if lo == hi:
            leg[sel] = lo
            continue
        d = np.column_stack([_segment_distance(xy[sel], wxy[k - 1], wxy[k])
                             for k in range(lo, hi + 1)])
        leg[sel] = lo + np.argmin(d, axis=1)
    return leg


# ---------------------------------------------------------------------------- the review
def review(dive: FlownDive, mission, vehicle=None, bathymetry=None, mission_path=None,
           seed: int = 0, cache=None, coverage: bool = True) -> Review:
    """Review ``dive`` against ``mission`` (module notes). ``vehicle``: the profile (planned
    images, the waypoint radius); with ``bathymetry`` too, the validator's prediction (of
    ``mission_path``'s file when given, its format rules included) and the coverage
    (``coverage``) on the held-out fits of ``seed`` (the plan's seed: its feature space's, which
    no fit uses), from ``cache`` (a :class:`~auvmission.core.cache.SiteCache`) when it holds
    them."""
    label = str(mission_path) if mission_path is not None else (mission.name or "the mission")
    notes = list(dive.notes)
    wps = mission.waypoints
    if len(wps) < 2:
        raise InputError(f"{label}: the mission has no waypoint after its start; nothing to "
                         "review")
    if not dive.auto:
        raise InputError(f"{dive.source}: the vehicle was never armed in AUTO in this log; a "
                         "review needs the log of a mission flown in AUTO")
    if dive.kind != "navlog" and not _is_mavlink(mission):
        raise InputError(f"{dive.source} is an ArduPilot log, whose item numbers are MAVLink "
                         f"mission items, but {label} is not a MAVLink mission; give the "
                         ".waypoints or .plan file that was uploaded")
    _check_vehicle_mission(dive, mission, label, notes)

    t0, period_end = dive.auto[0]
    if len(dive.auto) > 1:
        notes.append(f"the vehicle was in AUTO {len(dive.auto)} times; the review covers the "
                     "first period")
    t_stop = period_end if period_end is not None else dive.end_s
    crs = mission.crs
    all_xy = dive.xy(crs)
    in_auto = dive.in_auto(dive.t_s)
    _check_near(dive, mission, all_xy[in_auto], label)

    items = [w.item if w.item is not None else k for k, w in enumerate(wps)]
    nav_items = items[1:]
    m = len(nav_items)
    wxy = mission.xy()
    entry = formats.of(mission)
    default_r = float(getattr(vehicle, "waypoint_tolerance_m", 2.0) or 2.0)
    radius = [default_r if (entry is not None and not entry.per_waypoint_tolerance)
              or not (w.tolerance_m and math.isfinite(w.tolerance_m)) else float(w.tolerance_m)
              for w in wps[1:]]
    times, how = _reach_times(dive, mission, nav_items, t0, t_stop, all_xy, radius)
    n_reached = int(np.isfinite(times).sum())

    # the flown duration
    if np.isfinite(times[-1]):
        t_end = float(times[-1])
        end = (f"item {nav_items[-1]} reached ({how[-1]})")
    elif period_end is not None:
        t_end, end = float(period_end), "the vehicle left AUTO before the last item"
    else:
        t_end, end = dive.end_s, "the log's end, still in AUTO, before the last item"
    duration = t_end - t0

    # the leg samples
    sel = np.flatnonzero(in_auto & (dive.t_s >= t0) & (dive.t_s <= t_end + 1e-9))
    st, sxy, sd = dive.t_s[sel], all_xy[sel], dive.depth_m[sel]
    bounds, prev_t, prev_k = [], None, 0
    for k in range(m):
        if np.isfinite(times[k]) and (prev_t is None or times[k] >= prev_t):
            bounds.append((prev_t if prev_t is not None else t0 - 1e-9, times[k], prev_k + 1,
                           k + 1))
            prev_t, prev_k = times[k], k + 1
    if prev_k < m:  # after the last item reached: the leg to the next one
        bounds.append((prev_t if prev_t is not None else t0 - 1e-9, t_end + 1e-9, prev_k + 1,
                       prev_k + 1))
    leg = _assign_legs(st, sxy, bounds, wxy)

    depths = mission.depths()
    commanded = np.full(len(st), np.nan)
    xt_all, de_all, legs = [], [], []
    for k in range(1, m + 1):
        a, b = wxy[k - 1], wxy[k]
        u = b - a
        length = float(np.hypot(*u))
        on = leg == k
        p = sxy[on]
        vertical = length < VERTICAL_LEG_M
        if vertical:
            xt = np.hypot(*(p - b).T) if len(p) else np.zeros(0)
            de = np.zeros(0)
            commanded[on] = depths[k]
        else:
            xt = np.abs(u[0] * (p[:, 1] - a[1]) - u[1] * (p[:, 0] - a[0])) / length
            if wps[k - 1].mode in ("depth", "surface") and wps[k].mode == "depth" \
                    and np.isfinite(depths[k - 1]) and np.isfinite(depths[k]):
                f = np.clip(((p - a) @ u) / length ** 2, 0.0, 1.0)
                commanded[on] = depths[k - 1] + f * (depths[k] - depths[k - 1])
                de = sd[on] - commanded[on]
            else:
                de = np.zeros(0)
        xt_all.append(xt)
        de_all.append(de)
        t_from = t0 if k == 1 else times[k - 2]
        xs, ds = _stats(xt), _stats(de)
        legs.append({
            "leg": k, "from_item": items[k - 1], "to_item": items[k], "kind": wps[k].kind,
            "mode": wps[k].mode, "vertical": vertical, "length_m": length,
            "commanded_depth_m": None if not np.isfinite(depths[k]) else float(depths[k]),
            "reached": bool(np.isfinite(times[k - 1])), "how": how[k - 1],
            "reached_s": float(times[k - 1] - t0) if np.isfinite(times[k - 1]) else None,
            "time_s": float(times[k - 1] - t_from) if np.isfinite(times[k - 1])
            and np.isfinite(t_from) else None,
            "samples": int(on.sum()), "xtrack_max_m": xs["max"], "xtrack_p95_m": xs["p95"],
            "depth_error_max_m": ds["max"], "depth_error_p95_m": ds["p95"], "images": 0,
        })
    xs = _stats(np.concatenate(xt_all) if xt_all else [])
    ds = _stats(np.concatenate(de_all) if de_all else [])
    horiz = float(np.hypot(*np.diff(sxy, axis=0).T).sum()) if len(sxy) > 1 else 0.0

    # surfacing
    surf_start = surfaced = None
    if wps[-1].mode == "surface":
        starts = [t for t, seq, _ in dive.started if seq == nav_items[-1] and t >= t0]
        if starts:
            surf_start = starts[0]
            up = np.flatnonzero((dive.t_s > surf_start) & (dive.depth_m <= SURFACE_M))
            surfaced = float(dive.t_s[up[0]]) if up.size else None

    # images
    taken = None
    images = {"taken": None, "in_log": None, "planned": None, "planned_from": None,
              "planned_profile": None, "planned_mission_commands": None}
    img_xy = np.empty((0, 2))
    img_t = np.empty(0)
    if dive.has_camera_events:
        im = dive.images
        stop_images = period_end if period_end is not None else math.inf
        keep = (im[:, 0] >= t0) & (im[:, 0] <= stop_images)
        im_auto = im[keep]
        taken = int(len(im_auto))
        if taken:
            x, y = from_lonlat(crs, im_auto[:, 2], im_auto[:, 1])
            img_xy = np.column_stack([np.asarray(x, float), np.asarray(y, float)])
            img_t = im_auto[:, 0] - t0
            gaps = np.hypot(*np.diff(img_xy, axis=0).T) if taken > 1 else np.zeros(0)
            if len(st):
                near = np.clip(np.searchsorted(st, im_auto[:, 0]), 0, len(st) - 1)
                for k in leg[near]:
                    if k > 0:
                        legs[int(k) - 1]["images"] += 1
        images.update({
            "taken": taken, "in_log": int(len(im)),
            "first_s": float(img_t[0]) if taken else None,
            "last_s": float(img_t[-1]) if taken else None,
            "max_gap_m": float(gaps.max()) if taken > 1 else None,
            "median_gap_m": float(np.median(gaps)) if taken > 1 else None,
            "positions": [[float(a), float(b)] for a, b in im_auto[:, 1:3]],
        })
    if vehicle is not None and getattr(vehicle, "payload", None) is not None:
        images.update(_planned_images(mission, vehicle))

    # energy
    energy = {"used_wh": None, "used_mah": None, "source": dive.battery_source,
              "predicted_wh": None}
    if dive.battery is not None and len(dive.battery):
        b = dive.battery
        for col, key in ((1, "used_mah"), (2, "used_wh")):
            ok = np.isfinite(b[:, col])
            if ok.sum() >= 2 and b[ok, 0][0] <= t0 + 5.0:
                v = np.interp([t0, t_end], b[ok, 0], b[ok, col])
                energy[key] = float(v[1] - v[0])

    data = {
        "log": {"path": dive.source, "kind": dive.kind, "clock": dive.clock,
                "firmware": dive.firmware, "samples": int(len(dive.t_s)),
                "auto_start_log_s": t0, "auto_periods": [[a, b] for a, b in dive.auto]},
        "mission": {"path": label, "name": mission.name, "format": getattr(entry, "name", None),
                    "nav_items": m, "items": items, "crs": crs,
                    "length_m": float(mission.length_m)},
        "progress": {"nav_items": m, "reached": n_reached, "text": f"{n_reached} of {m} NAV items",
                     "not_reached": [nav_items[k] for k in range(m) if not np.isfinite(times[k])],
                     "items": [{"item": nav_items[k], "reached": bool(np.isfinite(times[k])),
                                "reached_s": float(times[k] - t0) if np.isfinite(times[k])
                                else None, "how": how[k]} for k in range(m)]},
        "timing": {"duration_s": duration, "end": end, "auto_start_s": 0.0,
                   "end_log_s": t_end,
                   "surfacing_started_s": None if surf_start is None else surf_start - t0,
                   "surfaced_s": None if surfaced is None else surfaced - t0},
        "track": {"horizontal_m": horiz, "samples": int(len(sel)),
                  "max_depth_m": float(sd.max()) if len(sd) else None,
                  "xtrack_max_m": xs["max"], "xtrack_p95_m": xs["p95"], "xtrack_p99_m": xs["p99"],
                  "depth_error_max_m": ds["max"], "depth_error_p95_m": ds["p95"],
                  "depth_error_p99_m": ds["p99"]},
        "legs": legs,
        "images": images,
        "energy": energy,
        "prediction": None,
        "coverage": None,
        "notes": notes,
    }
    rev = Review(data=data, crs=crs, track_xy=sxy, track_t=st - t0, track_depth=sd,
                 track_leg=leg, track_commanded=commanded, mission_xy=wxy, mission_depth=depths,
                 images_xy=img_xy, images_t=img_t, reached_t=times - t0)
    if bathymetry is not None:
        rev.bathymetry = bathymetry
        if vehicle is None:
            raise InputError("the validator's prediction and the coverage need the vehicle "
                             "profile besides the bathymetry: add --vehicle")
        _predict(rev, mission, vehicle, bathymetry, mission_path)
        if coverage:
            _coverage(rev, dive, t0, t_end, bathymetry, seed, cache)
    return rev


def _planned_images(mission, vehicle) -> dict:
    """The images planned for ``mission``: as the validator counts them for the profile, and
    from the mission's own camera commands as the camera library takes them."""
    xy = mission.xy()
    out = {}
    imaged = leg_imaging(mission, vehicle)
    prof = imaging_summary(xy, imaged[1:], vehicle.payload, vehicle,
                           spacing_m=leg_spacing_m(mission, vehicle, imaged))
    out["planned_profile"] = int(prof["images"])
    control = vehicle.payload.camera_control
    if control == "interval":
        # the camera's own timer counts in time: the validator's count over its replayed
        # duration replaces this one when the bathymetry is given
        out["planned_profile"] = None
    written = [w.trigger_distance_m for w in mission.waypoints[1:]]
    if any(d is not None for d in written):
        flags = np.array([bool(w.imaging) for w in mission.waypoints])
        spacing = np.array([firmware_trigger_distance_m(d) if d is not None else 0.0
                            for d in written], dtype=float)
        spacing = np.where(spacing > 0, spacing, np.inf)
        cmd = imaging_summary(xy, flags[1:], vehicle.payload, vehicle, spacing_m=spacing)
        out["planned_mission_commands"] = int(cmd["images"])
        out["planned"], out["planned_from"] = int(cmd["images"]), "the mission's camera commands"
    elif out["planned_profile"] is not None:
        out["planned"], out["planned_from"] = out["planned_profile"], f"profile {vehicle.name}"
    out["camera_control"] = control
    return out


def _predict(rev: Review, mission, vehicle, bathymetry, mission_path) -> None:
    if mission_path is not None:
        rep = validate_file(mission_path, bathymetry, vehicle, mission=mission)
    else:
        rep = validate(mission, bathymetry, vehicle)
    tot = rep.totals
    d = rev.data
    d["prediction"] = {"verdict": rep.verdict, "errors": len(rep.errors),
                       "warnings": len(rep.warnings), "duration_s": tot.get("duration_s"),
                       "energy_wh": tot.get("energy_wh"), "horizontal_m": tot.get("horizontal_m"),
                       "images": tot.get("images"), "vehicle": vehicle.name}
    d["energy"]["predicted_wh"] = tot.get("energy_wh")
    if d["energy"]["used_wh"] is not None and tot.get("energy_wh"):
        d["energy"]["used_pct_of_predicted"] = 100.0 * d["energy"]["used_wh"] / tot["energy_wh"]
    if tot.get("duration_s"):
        d["timing"]["predicted_s"] = tot["duration_s"]
        d["timing"]["flown_pct_of_predicted"] = 100.0 * d["timing"]["duration_s"] / \
            tot["duration_s"]
    im = d["images"]
    if tot.get("images") is not None:
        im["planned_profile"] = int(tot["images"])
        if im.get("planned") is None:
            im["planned"] = int(tot["images"])
            im["planned_from"] = f"validator, profile {vehicle.name}"


@dataclass
class SiteSpace:
    """What the held-out fits of a site are made from: the raster, its features and the
    plan's feature space, whose seed they never use (the parts of a SurveyProblem
    :func:`auvmission.pipeline.cached_held_out_fits` reads)."""

    bathymetry: object
    features: object
    space: object


def _nearest_unvisited(per_fit, fits, feats, track, spacing, crs):
    """Replace each fit's list of unvisited clusters by one record per cluster with the cell
    of that cluster nearest the flown track (searched outwards from the track, in blocks of
    cells that double in size); returns the nearest of all, and the cells' (x, y)."""
    from scipy.spatial import cKDTree

    if not any(f["clusters"] for f in per_fit):
        return None, []
    # the track thinned to about a point per half cell: distances good to a quarter cell
    keep, last = [0], track[0]
    for i in range(1, len(track)):
        if np.hypot(*(track[i] - last)) >= spacing / 2:
            keep.append(i)
            last = track[i]
    cells_z, cells_xy = feats.valid_cells()
    dist, _ = cKDTree(track[keep]).query(cells_xy)
    order = np.argsort(dist, kind="stable")
    best, out_xy = None, []
    for f, sp in zip(per_fit, fits.spaces_):
        missing, found = list(f["clusters"]), {}
        start, size = 0, LABEL_BLOCK
        while start < len(order) and len(found) < len(missing):
            block = order[start:start + size]
            lab = sp.labels(cells_z[block])
            for c in missing:
                if c not in found:
                    hit = np.flatnonzero(lab == c)
                    if hit.size:
                        found[c] = int(block[hit[0]])
            start, size = start + size, size * 2
        rows = []
        for c in missing:
            if c not in found:  # no cell is labelled with it
                rows.append({"cluster": c, "distance_m": None, "lat": None, "lon": None})
                continue
            cx, cy = cells_xy[found[c]]
            clon, clat = to_lonlat(crs, [cx], [cy])
            r = {"cluster": c, "distance_m": float(dist[found[c]]), "lat": float(clat[0]),
                 "lon": float(clon[0]), "easting": float(cx), "northing": float(cy)}
            rows.append(r)
            out_xy.append((cx, cy))
            if best is None or r["distance_m"] < best["distance_m"]:
                best = {**r, "fit": f["fit"]}
        f["clusters"] = rows
    return best, out_xy


def _coverage(rev: Review, dive: FlownDive, t0, t_end, bathymetry, seed, cache) -> None:
    keep = dive.in_auto(dive.t_s) & (dive.t_s >= t0) & (dive.t_s <= t_end + 1e-9) & (dive.depth_m > SURFACE_M)
    if not keep.any():
        rev.data["notes"].append("no position under water in AUTO: no coverage")
        return
    x, y = from_lonlat(bathymetry.crs, dive.lon[keep], dive.lat[keep])
    track = np.column_stack([np.asarray(x, float), np.asarray(y, float)])
    feats = pipeline.cached_geometric_features(bathymetry, cache)
    # the held-out fits read only the space's settings (its seed, never one of theirs, and its
    # number of clusters): the plan's space need not be fitted again
    space = FeatureSpace(random_state=int(seed))
    fits = pipeline.cached_held_out_fits(SiteSpace(bathymetry, feats, space), seed=seed,
                                         cache=cache)
    spacing = float(bathymetry.cell_size)
    try:
        flown = fits.score(track, feats, spacing)
    except FeatureError:
        rev.data["notes"].append("the flown track lies on no cell with features: no coverage")
        return
    lon, lat = to_lonlat(rev.crs, rev.mission_xy[:, 0], rev.mission_xy[:, 1])
    mx, my = from_lonlat(bathymetry.crs, lon, lat)
    try:
        planned = fits.score(np.column_stack([mx, my]), feats, spacing)
    except FeatureError:
        planned = None
    pts = path_points(track, spacing)
    z = feats.sample(pts[:, 0], pts[:, 1])
    z = z[np.isfinite(z).all(axis=1)]
    per_fit = []
    for f, sp in enumerate(fits.spaces_, start=1):
        visited = set(int(v) for v in np.unique(sp.labels(z)) if v >= 0)
        per_fit.append({"fit": f, "seed": int(fits.seeds_[f - 1]), "n_clusters": sp.n_clusters_,
                        "visited": len(visited), "unvisited": sp.n_clusters_ - len(visited),
                        "clusters": sorted(set(range(sp.n_clusters_)) - visited)})
    best, nearest_xy = _nearest_unvisited(per_fit, fits, feats, track, spacing, bathymetry.crs)
    if nearest_xy:
        xy = np.array(nearest_xy, dtype=float)
        lon_u, lat_u = to_lonlat(bathymetry.crs, xy[:, 0], xy[:, 1])
        ux, uy = from_lonlat(rev.crs, lon_u, lat_u)
        rev.unvisited_xy = np.column_stack([ux, uy])
    rev.bathymetry = bathymetry
    rev.data["coverage"] = {
        "n_fits": len(fits.spaces_), "settings": fits.settings(), "space_seed": int(seed),
        "raster": str(getattr(bathymetry, "source", "") or ""),
        "raster_sha256": getattr(bathymetry, "sha256", None), "spacing_m": spacing,
        "flown": {**summarise(flown), "per_fit": flown},
        "planned": {**summarise(planned), "per_fit": planned} if planned is not None else None,
        "unvisited_mean": float(np.mean([p["unvisited"] for p in per_fit])),
        "unvisited_per_fit": [p["unvisited"] for p in per_fit],
        "nearest_unvisited": best,
        "fits": per_fit,
    }
