"""SurveyPlan: the planner's output, saved as RFC 7946 GeoJSON so it opens in QGIS as it is."""

from __future__ import annotations

import datetime as _dt
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__
from ..terrain.bathymetry import Bathymetry
from ..core.errors import InputError
from ..mission.model import water_levels
from ..motion.field import FieldGeometry
from ..core.geo import crs_to_string, from_lonlat, parse_crs, to_lonlat, utm_crs_for_lonlat
from ..core.io import atomic_write, jsonable, sha256_file


@dataclass
class SurveyPlan:
    waypoints: np.ndarray  # (n, 2) projected x, y in metres
    crs: str
    planner: str = "manual"
    params: dict = field(default_factory=dict)
    seed: int | None = None
    budget_m: float | None = None
    vehicle: str | None = None
    bathymetry_sha256: str | None = None
    metrics: dict = field(default_factory=dict)
    created: str = field(
        default_factory=lambda: _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    )
    status: str = "ok"
    #: where the bathymetry was when the plan was made (absolute), how its values were read
    #: ("elevation" / "depth") and the CRS named for a raster without one; see
    #: :func:`plan_bathymetry`
    bathymetry_path: str | None = None
    bathymetry_values: str | None = None
    bathymetry_crs: str | None = None
    #: the band read from a raster of several bands (``--band``); None: its only band
    bathymetry_band: int | None = None
    #: the bathymetry's path relative to the plan file's folder, as read from a saved plan
    bathymetry_relative: str | None = None
    #: sentences on what the bathymetry cannot resolve (see ``resolution.check_resolution``)
    warnings: list = field(default_factory=list)
    #: "survey" or "transit" per leg (None: every leg a survey leg)
    leg_kinds: list | None = None
    #: projected (x, y) of the launch and of the recovery point (None: not given)
    launch: list | None = None
    recover: list | None = None
    recover_radius_m: float | None = None
    #: the operating area and no-go zones (``FieldGeometry.to_record``), or None
    field_record: dict | None = None
    #: the water level (m above the raster's vertical datum) the depth legs are planned for,
    #: and the lowest and highest water [LOW, HIGH] planned over (None: the level alone)
    water_level_m: float = 0.0
    tide_range_m: list | None = None

    def __post_init__(self):
        wp = np.asarray(self.waypoints, dtype=float)
        if wp.ndim != 2 or wp.shape[1] != 2:
            raise InputError("plan waypoints must be an (n, 2) array of projected x, y")
        if not np.isfinite(wp).all():
            raise InputError("plan waypoints contain non-finite coordinates")
        self.waypoints = wp
        self.crs = crs_to_string(self.crs)
        if self.leg_kinds is not None and len(self.leg_kinds) != max(len(wp) - 1, 0):
            raise InputError(f"the plan has {len(wp) - 1} legs but {len(self.leg_kinds)} leg "
                             "kinds")

    @property
    def survey_length_m(self) -> float:
        """Length of the survey legs (the whole plan when no leg is a transit)."""
        if not self.leg_kinds:
            return self.length_m
        d = np.hypot(*np.diff(self.waypoints, axis=0).T)
        return float(d[np.asarray(self.leg_kinds) == "survey"].sum())

    @property
    def transit_length_m(self) -> float:
        return self.length_m - self.survey_length_m

    def field_geometry(self):
        """The plan's operating area and no-go zones (None when it has neither)."""
        if not self.field_record:
            return None
        fg = FieldGeometry.from_record(self.field_record, parse_crs(self.crs))
        return None if fg.empty else fg

    @property
    def length_m(self) -> float:
        if len(self.waypoints) < 2:
            return 0.0
        return float(np.hypot(*np.diff(self.waypoints, axis=0).T).sum())

    def lonlat(self) -> np.ndarray:
        lon, lat = to_lonlat(self.crs, self.waypoints[:, 0], self.waypoints[:, 1])
        return np.column_stack([lon, lat])

    # ------------------------------------------------------------------ GeoJSON
    def _bathymetry_record(self, folder=None):
        """The ``bathymetry`` property: where the raster is (absolute, and relative to
        ``folder``, the plan file's), its SHA-256 and how it was read."""
        if not (self.bathymetry_path or self.bathymetry_sha256):
            return None
        rel = self.bathymetry_relative
        if self.bathymetry_path and folder is not None:
            try:
                rel = os.path.relpath(self.bathymetry_path, start=os.path.abspath(folder))
            except ValueError:  # another drive (Windows): no relative path
                rel = None
        return {"path": self.bathymetry_path, "relative_path": rel,
                "sha256": self.bathymetry_sha256, "values": self.bathymetry_values,
                "crs": self.bathymetry_crs,
                **({"band": self.bathymetry_band} if self.bathymetry_band is not None else {})}

    def to_geojson(self, folder=None) -> dict:
        """The plan as a GeoJSON FeatureCollection; ``folder`` (the plan file's) makes the
        bathymetry's relative path."""
        ll = self.lonlat()
        props = {
            "auvmission_version": __version__,
            "kind": "auvmission-survey-plan",
            "crs": self.crs,
            "waypoints_xy": [[round(float(x), 4), round(float(y), 4)] for x, y in self.waypoints],
            "planner": self.planner,
            "params": jsonable(self.params),
            "seed": self.seed,
            "budget_m": self.budget_m,
            "length_m": round(self.length_m, 3),
            "vehicle": self.vehicle,
            "bathymetry_sha256": self.bathymetry_sha256,
            "bathymetry": self._bathymetry_record(folder),
            "metrics": jsonable(self.metrics),
            "created": self.created,
            "status": self.status,
            "warnings": list(self.warnings),
            "leg_kinds": None if self.leg_kinds is None else list(self.leg_kinds),
            "survey_length_m": round(self.survey_length_m, 3),
            "transit_length_m": round(self.transit_length_m, 3),
            "launch": self._point_record(self.launch),
            "recover": self._point_record(self.recover),
            "recover_radius_m": self.recover_radius_m,
            "field": self.field_record,
            "water_level_m": float(self.water_level_m or 0.0),
            "tide_range_m": None if self.tide_range_m is None
            else [float(v) for v in self.tide_range_m],
        }
        return {
            "type": "FeatureCollection",
            "features": [
                {
                    "type": "Feature",
                    "geometry": {
                        "type": "LineString",
                        "coordinates": [[round(float(lo), 9), round(float(la), 9)] for lo, la in ll],
                    },
                    "properties": props,
                }
            ],
        }

    def _point_record(self, xy):
        if xy is None:
            return None
        lon, lat = to_lonlat(self.crs, np.array([xy[0]]), np.array([xy[1]]))
        return {"xy": [round(float(xy[0]), 4), round(float(xy[1]), 4)],
                "lat": round(float(lat[0]), 9), "lon": round(float(lon[0]), 9)}

    def save(self, path, overwrite: bool = False) -> Path:
        text = json.dumps(self.to_geojson(folder=Path(path).parent), indent=1)
        with atomic_write(path, overwrite) as fh:
            fh.write(text + "\n")
        return Path(path)

    @classmethod
    def from_geojson(cls, obj: dict, source: str = "plan") -> "SurveyPlan":
        feat = obj
        if isinstance(obj, dict) and obj.get("type") == "FeatureCollection":
            lines = [f for f in obj.get("features", [])
                     if (f.get("geometry") or {}).get("type") == "LineString"]
            if not lines:
                raise InputError(f"{source}: no LineString feature; not a survey plan")
            feat = lines[0]
        if not isinstance(feat, dict) or feat.get("type") != "Feature":
            raise InputError(f"{source}: expected a GeoJSON Feature or FeatureCollection")
        geom = feat.get("geometry") or {}
        if geom.get("type") != "LineString":
            raise InputError(f"{source}: the plan's geometry must be a LineString")
        props = feat.get("properties") or {}
        coords = np.asarray(geom.get("coordinates") or [], dtype=float)
        if coords.ndim != 2 or coords.shape[0] < 2:
            raise InputError(f"{source}: the plan has fewer than 2 waypoints")
        crs = props.get("crs")
        xy = props.get("waypoints_xy")
        if crs and xy is not None and len(xy) == len(coords):
            wp = np.asarray(xy, dtype=float)
        else:
            # A LineString drawn elsewhere (e.g. in QGIS): project into its local UTM zone.

            c = parse_crs(crs) if crs else utm_crs_for_lonlat(*coords[:, :2].mean(axis=0))
            crs = crs_to_string(c)
            x, y = from_lonlat(c, coords[:, 0], coords[:, 1])
            wp = np.column_stack([x, y])
        bathy = props.get("bathymetry") if isinstance(props.get("bathymetry"), dict) else {}

        def point(rec):
            return None if not isinstance(rec, dict) or rec.get("xy") is None else \
                [float(v) for v in rec["xy"]]

        return cls(
            waypoints=wp, crs=crs, planner=props.get("planner", "manual"),
            params=props.get("params") or {}, seed=props.get("seed"),
            budget_m=props.get("budget_m"), vehicle=props.get("vehicle"),
            bathymetry_sha256=props.get("bathymetry_sha256") or bathy.get("sha256"),
            metrics=props.get("metrics") or {},
            created=props.get("created") or "", status=props.get("status", "ok"),
            bathymetry_path=bathy.get("path"), bathymetry_values=bathy.get("values"),
            bathymetry_crs=bathy.get("crs"), bathymetry_relative=bathy.get("relative_path"),
            bathymetry_band=bathy.get("band") if isinstance(bathy.get("band"), int) else None,
            warnings=list(props.get("warnings") or []),
            leg_kinds=props.get("leg_kinds") if len(props.get("leg_kinds") or []) == len(wp) - 1
            else None,
            launch=point(props.get("launch")), recover=point(props.get("recover")),
            recover_radius_m=props.get("recover_radius_m"), field_record=props.get("field"),
            **_levels(props),
        )

    @classmethod
    def load(cls, path) -> "SurveyPlan":
        p = Path(path)
        if not p.exists():
            raise InputError(f"{p}: no such plan file")
        try:
            obj = json.loads(p.read_text(encoding="utf-8"))
        except ValueError as exc:
            raise InputError(f"{p}: not valid JSON ({exc}); expected a GeoJSON survey plan") from None
        return cls.from_geojson(obj, source=str(p))


def is_survey_plan(path) -> bool:
    """Whether ``path`` is a plan saved by :meth:`SurveyPlan.save` (a GeoJSON whose feature has
    ``kind: auvmission-survey-plan``), as opposed to any other GeoJSON or mission file."""
    p = Path(path)
    if p.suffix.lower() not in (".geojson", ".json") or not p.is_file():
        return False
    try:
        obj = json.loads(p.read_text(encoding="utf-8-sig"))
    except (OSError, ValueError, UnicodeDecodeError):
        return False
    feats = obj.get("features", []) if isinstance(obj, dict) else []
    if isinstance(obj, dict) and obj.get("type") == "Feature":
        feats = [obj]
    return any(isinstance(f, dict) and (f.get("properties") or {}).get("kind")
               == "auvmission-survey-plan" for f in feats)


def plan_bathymetry(plan: SurveyPlan, plan_path, bathy_path=None, values: str = "auto", crs=None,
                    warn=None, band=None):
    """The bathymetry a saved plan was made on, read as it was read then.

    Without ``bathy_path`` the plan's own record is used: the path relative to the plan file's
    folder first (a folder moved or copied whole still works), then the absolute path. The file
    found must have the SHA-256 the plan recorded: a raster that changed, or another one, is an
    InputError naming the file and the fix, never silently used. ``bathy_path`` overrides the
    record (``warn`` is called with a sentence when its hash is not the plan's). ``values``
    ``"auto"`` reads the plan's raster as the plan recorded (elevation or depth); ``crs`` names
    the CRS of a raster without one (default: the one recorded); ``band`` the band of a raster
    of several (default: the one recorded).
    """

    recorded = plan.bathymetry_sha256
    if bathy_path is None:
        path = _find_recorded(plan, plan_path)
    else:
        path = Path(bathy_path)
        if not path.exists():
            raise InputError(f"--bathy {path}: no such file; check the path")
    digest = sha256_file(path) if path.is_file() else None
    same = recorded is not None and digest == recorded
    if bathy_path is None and not same:
        raise InputError(
            f"{path}: its SHA-256 ({(digest or '?')[:12]}...) is not that of the raster "
            f"{plan_path} was made on ({(recorded or '?')[:12]}...): the file changed or is "
            "another one; plan again on it, or give the right raster with --bathy")
    if bathy_path is not None and recorded and not same and warn is not None:
        warn(f"{path} is not the raster {plan_path} was made on (SHA-256 {digest[:12]}... "
             f"instead of {recorded[:12]}...); checking the plan against it as asked")
    if values == "auto" and same and plan.bathymetry_values:
        values = plan.bathymetry_values
    if crs is None and same:
        crs = plan.bathymetry_crs
    if band is None and same:
        band = plan.bathymetry_band
    return Bathymetry.open(path, values=values, crs=crs, band=band)


def _recorded_candidates(plan: SurveyPlan, plan_path) -> list:
    """Where the plan's raster may be, in the order looked at: relative to the plan, then
    the absolute path recorded."""
    candidates = []
    if plan.bathymetry_relative and plan_path is not None:
        candidates.append(Path(plan_path).resolve().parent / plan.bathymetry_relative)
    if plan.bathymetry_path:
        candidates.append(Path(plan.bathymetry_path))
    return candidates


def recorded_bathymetry(plan: SurveyPlan, plan_path) -> Path | None:
    """The raster file :func:`plan_bathymetry` reads for ``plan`` without ``--bathy`` (its hash
    not checked), or None where the plan records none that exists."""
    return next((c for c in _recorded_candidates(plan, plan_path) if c.is_file()), None)


def _find_recorded(plan: SurveyPlan, plan_path) -> Path:
    candidates = _recorded_candidates(plan, plan_path)
    found = recorded_bathymetry(plan, plan_path)
    if found is not None:
        return found
    if not candidates:
        raise InputError(
            f"{plan_path}: the plan does not record its bathymetry (made elsewhere or by an "
            "older version); give the raster with --bathy BATHY.tif")
    raise InputError(
        f"{plan_path}: the bathymetry it was made on is not at {candidates[-1]}"
        + (f" nor at {candidates[0]}" if len(candidates) > 1 else "")
        + "; give the raster with --bathy BATHY.tif")


def _levels(props) -> dict:
    """The water levels a plan file records (``water_level_m``, ``tide_range_m``), checked: an
    InputError, one line, for values that are not a number and a pair of numbers."""
    w = props.get("water_level_m")
    rng = props.get("tide_range_m")
    if rng is not None and (not isinstance(rng, (list, tuple)) or len(rng) != 2):
        raise InputError(f"the plan's tide_range_m {rng!r} is not [LOW, HIGH]; fix or remove "
                         "it")
    try:
        w, lo, hi = water_levels(0.0 if w is None else w, None if rng is None else tuple(rng))
    except InputError as exc:
        raise InputError(f"the plan's water levels: {exc}") from None
    return {"water_level_m": w, "tide_range_m": None if rng is None else [lo, hi]}
