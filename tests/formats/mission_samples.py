"""Missions for the format tests, built directly from waypoints (no planner, no bathymetry)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from auvmission.core.geo import to_lonlat
from auvmission.mission.model import Mission, MissionWaypoint

DATA = Path(__file__).resolve().parents[1] / "data" / "missions"
CRS = "EPSG:32619"


def random_mission(seed: int, n: int = 8, modes=("depth", "altitude"), leg_m=(20.0, 280.0),
                   mid_surface: bool = False, extra_transits: bool = False) -> Mission:
    """start, a transit (the descent), survey legs, an end: the structure every format carries.

    Speeds (0.01 m/s steps, as people set them) and tolerances vary per waypoint; the start copies the first waypoint's and a
    surfacing copies the tolerance of the waypoint before it (what a MAVLink file can say).
    ``extra_transits`` makes some later waypoints transits (goto), which only formats that store
    kinds (COLA2, CSV, GeoJSON, KML) carry.
    """
    rng = np.random.default_rng(seed)
    xy = [np.array([500_000.0 + rng.uniform(-2000, 2000), 4_600_000.0 + rng.uniform(-2000, 2000)])]
    for _ in range(n - 1):
        ang = rng.uniform(0, 2 * math.pi)
        xy.append(xy[-1] + rng.uniform(*leg_m) * np.array([math.cos(ang), math.sin(ang)]))
    xy = np.array(xy)
    lon, lat = to_lonlat(CRS, xy[:, 0], xy[:, 1])
    wps = []
    for i in range(n):
        mode = str(rng.choice(modes))
        kind = "transit" if i == 0 else "survey"
        if mid_surface and i == n // 2:
            mode, kind = "surface", "transit"
        if extra_transits and i > 1 and rng.uniform() < 0.3 and mode != "surface":
            kind = "transit"
        tol = round(float(rng.uniform(1.0, 5.0)), 1)
        if mode == "surface":
            tol = wps[-1].tolerance_m
        wps.append(MissionWaypoint(
            lat=float(lat[i]), lon=float(lon[i]), x=float(xy[i, 0]), y=float(xy[i, 1]), mode=mode,
            depth_m=float(rng.uniform(2.0, 150.0)) if mode == "depth" else None,
            altitude_m=float(rng.uniform(1.0, 10.0)) if mode == "altitude" else None,
            speed_m_s=round(float(rng.uniform(0.3, 2.0)), 2), tolerance_m=tol, kind=kind))
    first, last = wps[0], wps[-1]
    start = MissionWaypoint(first.lat, first.lon, first.x, first.y, "surface", 0.0, None,
                            first.speed_m_s, first.tolerance_m, "start")
    end = MissionWaypoint(last.lat, last.lon, last.x, last.y, "surface", 0.0, None,
                          round(float(rng.uniform(0.3, 2.0)), 2), last.tolerance_m, "end")
    return Mission([start] + wps + [end], CRS, vehicle=None, name=f"random{seed}").update_timing()


def assert_same_mission(a: Mission, b: Mission, kinds: bool = True, xy: bool = True):
    """Same waypoints within 1e-7 degrees and 1 mm (and 1e-3 in speeds, tolerances, times).

    ``xy=False``: ``b`` is in another CRS, so x/y are not compared and distances only roughly.
    """
    assert len(a.waypoints) == len(b.waypoints), (len(a.waypoints), len(b.waypoints))
    for i, (u, v) in enumerate(zip(a.waypoints, b.waypoints)):
        assert abs(u.lat - v.lat) < 1e-7 and abs(u.lon - v.lon) < 1e-7, i
        if xy:
            assert abs(u.x - v.x) < 1e-3 and abs(u.y - v.y) < 1e-3, (i, u.x - v.x, u.y - v.y)
        assert u.mode == v.mode, (i, u.mode, v.mode)
        if kinds:
            assert u.kind == v.kind, (i, u.kind, v.kind)
        for f in ("depth_m", "altitude_m"):
            p, q = getattr(u, f), getattr(v, f)
            assert (p is None) == (q is None), (i, f, p, q)
            if p is not None:
                assert abs(p - q) < 1e-3, (i, f, p, q)
        for f in ("speed_m_s", "tolerance_m", "along_track_m", "eta_s"):
            p, q = getattr(u, f), getattr(v, f)
            # distances are measured in the mission's CRS: another projection scales them
            tol = 1e-3 if xy or f in ("speed_m_s", "tolerance_m") else 5e-3 * max(abs(p), 1.0)
            assert abs(p - q) < tol, (i, f, p, q)
