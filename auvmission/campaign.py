"""Campaigns: several dives over one site, each treating what the earlier ones collected as
collected.

A campaign plans its dives one after the other on one feature space. Dive k's
:class:`~auvmission.planners.problem.SurveyProblem` carries the features sampled along dives 1..k-1 (and
along any tracks flown before, ``prior``) as ``collected``: every planner's farthest-first
reward (the aim pool) and its M_K terms start from them, so dive k goes where the earlier dives
did not, and its metrics are those of the union of all the samples.

**Launch points.** One launch for every dive, one per dive, or candidates: for each dive every
candidate is planned with the same settings and seed, and the one whose dive gives the lowest
objective (the campaign's in-sample M_K over the union with the earlier dives, weighted as
below) is kept; candidates where the vehicle cannot start are skipped with a warning.

**Habitat labels** (``labels``: positions with a habitat class, from an earlier dive's images):
a random forest (scikit-learn) is fitted on the features at those positions, and its
predictive uncertainty, the entropy of ``predict_proba`` divided by log(number of classes)
(0: sure, 1: no idea), weighs the centres of the objective: centre k weighs
``1 + uncertainty_weight * u_k``, with u_k the mean uncertainty over the feature-space pool
cells nearest that centre. The planners then cover first the parts of the feature space where
the habitat model is least sure. ``uncertainty_weight`` 0 turns it off.
"""

from __future__ import annotations

import csv as _csv
import dataclasses
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import formats
from .core.errors import FeatureError, InputError, MissionFormatError, PlanningError
from .featurespace.heldout import summarise
from .featurespace.metrics import m_c, m_k, path_points
from .pipeline import run_planner, tide_constraints
from .review.logs import flown_track, log_kind
from .planners.plan import SurveyPlan, is_survey_plan

#: Default weight of the habitat model's uncertainty in the objective (see the module notes).
DEFAULT_UNCERTAINTY_WEIGHT = 2.0
#: Trees of the habitat model's random forest, and the fewest samples per leaf.
FOREST_TREES = 100
FOREST_MIN_LEAF = 2
#: Column names read as latitude and longitude in the plain CSV files.
LAT_NAMES = ("lat", "latitude", "lat_deg")
LON_NAMES = ("lon", "longitude", "long", "lng", "lon_deg")
LABEL_NAMES = ("class", "habitat", "label", "habitat_class")


# ---------------------------------------------------------------------------- reading points
def _open_text(path, what):
    p = Path(path)
    if not p.exists():
        raise InputError(f"{what} {p}: no such file")
    if p.is_dir():
        raise InputError(f"{what} {p}: is a folder; give a file")
    try:
        return p, p.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"{what} {p}: not UTF-8 text (byte {exc.start})") from None


def _column(names, wanted):
    low = [n.strip().lower() for n in names]
    for w in wanted:
        if w in low:
            return low.index(w)
    return None


def read_latlon_csv(path, what: str = "--prior", label_column: bool = False):
    """A plain CSV with a header naming lat/lon (or latitude/longitude) columns (and, with
    ``label_column``, a class/habitat/label column): ``(lonlat (n, 2), labels or None)``."""
    p, text = _open_text(path, what)
    rows = list(_csv.reader(io.StringIO(text)))
    rows = [r for r in rows if any(c.strip() for c in r)]
    if not rows:
        raise InputError(f"{what} {p}: the file is empty; give a CSV with lat and lon columns")
    head = rows[0]
    ci, cj = _column(head, LAT_NAMES), _column(head, LON_NAMES)
    if ci is None or cj is None:
        raise InputError(f"{what} {p}: no lat/lon columns in the header {','.join(head)[:80]!r}; "
                         "name them lat,lon (or latitude,longitude)")
    ck = None
    if label_column:
        ck = _column(head, LABEL_NAMES)
        if ck is None:
            raise InputError(f"{what} {p}: no class column in the header; name it class "
                             "(or habitat, label)")
    ll, labels = [], []
    for n, r in enumerate(rows[1:], start=2):
        try:
            lat, lon = float(r[ci]), float(r[cj])
        except (IndexError, ValueError):
            raise InputError(f"{what} {p}, line {n}: lat/lon {','.join(r)[:60]!r} are not "
                             "numbers") from None
        if not (abs(lat) <= 90 and abs(lon) <= 180):
            raise InputError(f"{what} {p}, line {n}: lat {lat:g}, lon {lon:g} are not degrees")
        ll.append((lon, lat))
        if ck is not None:
            lab = r[ck].strip() if ck < len(r) else ""
            if not lab:
                raise InputError(f"{what} {p}, line {n}: the class is empty")
            labels.append(lab)
    if not ll:
        raise InputError(f"{what} {p}: no rows under the header")
    return np.asarray(ll, dtype=float), (labels if label_column else None)


def _is_mission_csv(text) -> bool:
    head = text.splitlines()[0].lower() if text.strip() else ""
    cols = [c.strip() for c in head.split(",")]
    return "mode" in cols or "easting_m" in cols or "crs" in cols


def read_track_lonlat(path) -> np.ndarray:
    """The vertices (lon, lat) of a track flown: a plan GeoJSON, a mission file of any
    registered format (COLA2 XML, MAVLink .waypoints, QGroundControl .plan, our CSV or GeoJSON)
    or a plain lat/lon CSV (a navigation log). Surface points a mission file has (MAVLink home)
    are part of its track. A flight log (an ArduPilot telemetry log ``.tlog`` or dataflash log
    ``.BIN``, gzipped or not) gives the track flown in the mission, under water
    (:func:`auvmission.review.flown_track`)."""
    if log_kind(path) in ("tlog", "dataflash"):
        return flown_track(path, "EPSG:4326")  # (lon, lat)
    p, text = _open_text(path, "--prior")
    if is_survey_plan(p):
        return SurveyPlan.load(p).lonlat()
    if p.suffix.lower() == ".csv" and not _is_mission_csv(text):
        return read_latlon_csv(p)[0]
    try:
        mission = formats.read(p)
    except (MissionFormatError, InputError) as exc:
        raise InputError(f"--prior {p}: cannot read it as a track ({exc})") from None
    ll = mission.lonlat()
    if p.suffix.lower() == ".waypoints" and len(ll) > 1:
        ll = ll[1:]  # line 0 is the home position, not a point flown to
    return ll


def read_points(path, bathymetry, what: str = "--launch-candidates") -> np.ndarray:
    """Points (projected x, y) from a CSV with lat/lon columns or a GeoJSON of Point or
    MultiPoint geometries (lon/lat)."""
    p, text = _open_text(path, what)
    if p.suffix.lower() in (".geojson", ".json"):
        try:
            obj = json.loads(text)
        except ValueError as exc:
            raise InputError(f"{what} {p}: not valid JSON ({exc})") from None
        feats = obj.get("features") if isinstance(obj, dict) else None
        geoms = ([f.get("geometry") for f in feats if isinstance(f, dict)] if feats is not None
                 else [obj.get("geometry", obj)] if isinstance(obj, dict) else [])
        ll = []
        for g in geoms:
            if not isinstance(g, dict):
                continue
            if g.get("type") == "Point":
                ll.append(g.get("coordinates", [])[:2])
            elif g.get("type") == "MultiPoint":
                ll.extend(c[:2] for c in g.get("coordinates", []))
        try:
            ll = np.asarray(ll, dtype=float).reshape(-1, 2)
        except (TypeError, ValueError):
            raise InputError(f"{what} {p}: point coordinates are not numbers") from None
        if len(ll) == 0:
            raise InputError(f"{what} {p}: no Point or MultiPoint geometry; give the points "
                             "where the boat can deploy")
    else:
        ll = read_latlon_csv(p, what)[0]
    x, y = bathymetry.lonlat_to_xy(ll[:, 0], ll[:, 1])
    return np.column_stack([np.asarray(x, dtype=float).reshape(-1),
                            np.asarray(y, dtype=float).reshape(-1)])


def track_features(features, xy, spacing: float, what: str = "track") -> np.ndarray:
    """Raw features sampled every ``spacing`` metres along the polyline ``xy``; the samples off
    the raster or on cells without features dropped. FeatureError when none is left."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    pts = path_points(xy, spacing)
    z = features.sample(pts[:, 0], pts[:, 1])
    ok = np.isfinite(z).all(axis=1)
    if not ok.any():
        raise FeatureError(f"{what}: no part of it lies on the raster's valid cells; check that "
                           "it is a track over this site (lat/lon in WGS 84)")
    return z[ok]


def prior_features(tracks, bathymetry, features, spacing: float, warn=None) -> np.ndarray:
    """The raw features along every track file of ``tracks`` (see :func:`read_track_lonlat`),
    sampled every ``spacing`` metres. A track wholly off the raster is an error; one partly off
    it gives a warning (``warn``) and counts where it is on it."""
    out = []
    for t in tracks:
        ll = read_track_lonlat(t)
        x, y = bathymetry.lonlat_to_xy(ll[:, 0], ll[:, 1])
        xy = np.column_stack([np.asarray(x, dtype=float).reshape(-1),
                              np.asarray(y, dtype=float).reshape(-1)])
        x0, y0, x1, y1 = bathymetry.bounds
        inside = (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)
        if not inside.any():
            lon, lat = ll[0]
            raise InputError(f"--prior {t}: the track lies off the raster (first point "
                             f"{lat:.6f}, {lon:.6f}); give a track flown over this site")
        if not inside.all() and warn is not None:
            warn(f"--prior {t}: {int((~inside).sum())} of {len(xy)} points lie off the raster; "
                 "only the part over it counts as collected")
        try:
            out.append(track_features(features, xy, spacing, f"--prior {t}"))
        except FeatureError as exc:
            raise InputError(str(exc)) from None
    if not out:
        return np.empty((0, features.n_features))
    return np.vstack(out)


# ---------------------------------------------------------------------------- habitat model
@dataclass
class HabitatModel:
    """A random forest of habitat classes on raw features, and its normalised predictive
    entropy (scikit-learn conventions: parameters stored, ``fit`` returns self)."""

    random_state: int = 0
    n_estimators: int = FOREST_TREES
    min_samples_leaf: int = FOREST_MIN_LEAF
    forest_: object = field(default=None, repr=False)
    classes_: list = field(default_factory=list)

    def fit(self, z, labels) -> "HabitatModel":
        from sklearn.ensemble import RandomForestClassifier

        z = np.asarray(z, dtype=float)
        y = np.asarray([str(v) for v in labels])
        ok = np.isfinite(z).all(axis=1)
        z, y = z[ok], y[ok]
        classes = sorted(set(y.tolist()))
        if len(classes) < 2:
            raise InputError(f"--labels: the positions on the raster hold {len(classes)} habitat "
                             "class(es); a habitat model needs at least two")
        self.forest_ = RandomForestClassifier(
            n_estimators=self.n_estimators, min_samples_leaf=self.min_samples_leaf,
            random_state=self.random_state, n_jobs=1).fit(z, y)
        self.classes_ = [str(c) for c in self.forest_.classes_]
        return self

    def predict(self, z) -> np.ndarray:
        return self.forest_.predict(np.asarray(z, dtype=float))

    def uncertainty(self, z) -> np.ndarray:
        """Entropy of the predicted class probabilities over log(number of classes): (n,) in
        [0, 1]."""
        p = self.forest_.predict_proba(np.asarray(z, dtype=float))
        with np.errstate(divide="ignore", invalid="ignore"):
            h = -np.where(p > 0, p * np.log(p), 0.0).sum(axis=1)
        return np.clip(h / math.log(len(self.classes_)), 0.0, 1.0)


def read_labels(path, bathymetry, features):
    """``--labels``: a CSV of lat, lon and habitat class per image position. Returns the raw
    features at the positions on the raster's valid cells and their classes."""
    ll, labels = read_latlon_csv(path, "--labels", label_column=True)
    x, y = bathymetry.lonlat_to_xy(ll[:, 0], ll[:, 1])
    z = features.sample(np.asarray(x, dtype=float).reshape(-1),
                        np.asarray(y, dtype=float).reshape(-1))
    ok = np.isfinite(z).all(axis=1)
    if not ok.any():
        raise InputError(f"--labels {path}: no position lies on the raster's valid cells; check "
                         "that the positions are over this site (lat/lon in WGS 84)")
    return z[ok], [lab for lab, k in zip(labels, ok) if k]


def uncertainty_weights(space, model: HabitatModel, weight: float) -> np.ndarray:
    """(K,) centre weights ``1 + weight * u_k``: u_k the model's mean uncertainty over the
    feature-space pool cells nearest centre k (module notes)."""
    weight = float(weight)
    if not (math.isfinite(weight) and weight >= 0):
        raise InputError(f"--uncertainty-weight {weight:g}: give a number >= 0")
    centres = np.asarray(space.centres_w_, dtype=float)
    pool_w = np.asarray(space.pool_w_, dtype=float)
    u = model.uncertainty(space.inverse_transform(pool_w))
    d2 = ((pool_w[:, None, :] - centres[None, :, :]) ** 2).sum(-1)
    near = np.argmin(d2, axis=1)
    total = np.bincount(near, weights=u, minlength=len(centres))
    count = np.bincount(near, minlength=len(centres))
    uk = np.where(count > 0, total / np.maximum(count, 1), 0.0)
    return 1.0 + weight * uk


# ---------------------------------------------------------------------------- the campaign
@dataclass
class Dive:
    """One planned dive: its index (1-based), launch, the planner's result and plan, the raw
    features along it, and the launch candidates tried (``(index, objective)``)."""

    index: int
    launch: np.ndarray | None
    result: object
    plan: object
    features: np.ndarray
    candidate: int | None = None
    tried: list = field(default_factory=list)


@dataclass
class Campaign:
    dives: list
    prior: np.ndarray  # raw features collected before the campaign (tracks flown)
    centre_weights: np.ndarray | None = None
    warnings: list = field(default_factory=list)

    def collected_after(self, k: int) -> np.ndarray:
        """Raw features collected after dive ``k`` (0: the prior tracks only)."""
        parts = [self.prior] + [d.features for d in self.dives[:k]]
        return np.vstack([p for p in parts if len(p)]) if any(len(p) for p in parts) \
            else self.prior


def _dive_problem(base, launch, recover, collected, weights):
    tide = getattr(base.constraints, "tide_m", None)  # the water levels it was planned over
    if tide is not None:
        tide = tide_constraints(base.bathymetry, base.vehicle, base.field_geometry,
                                base.budget_m, tide, area_mask=base.area_mask)
    return dataclasses.replace(base, start=launch, recover=recover, constraints=tide,
                               router=None, collected=collected if len(collected) else None,
                               centre_weights=weights)


def plan_campaign(base, n_dives: int, launches=None, candidates=None, recover=None,
                  planner: str = "rrt", iterations=None, time_limit=None, restarts: int = 3,
                  seed: int = 0, params=None, prior=None, centre_weights=None,
                  progress=None) -> Campaign:
    """Plan ``n_dives`` dives over the problem ``base`` (its feature space, vehicle, budget and
    field; its own launch and recovery are ignored).

    ``launches``: None (the informative start for every dive), or a list of (2,) points, one for
    all dives or one per dive. ``candidates``: (n, 2) points from which each dive picks the
    best (module notes); not with ``launches``. ``recover``: None, a (2,) point for every dive,
    or ``"launch"`` (each dive ends at its own launch). ``prior``: raw features collected before.
    ``centre_weights``: (K,) weights of the objective (:func:`uncertainty_weights`).
    ``progress``: called with a line of text before each dive's planning.
    """
    n_dives = int(n_dives)
    if n_dives < 1:
        raise InputError(f"--dives {n_dives}: give at least one dive")
    if launches is not None and candidates is not None:
        raise InputError("give --launch or --launch-candidates, not both")
    if launches is not None:
        launches = [np.asarray(q, dtype=float).reshape(2) for q in launches]
        if len(launches) == 1:
            launches = launches * n_dives
        if len(launches) != n_dives:
            raise InputError(f"{len(launches)} --launch points for {n_dives} dives: give one for "
                             "every dive, or one for all")
    if candidates is not None:
        candidates = np.asarray(candidates, dtype=float).reshape(-1, 2)
        if len(candidates) == 0:
            raise InputError("--launch-candidates: no point given")
    if isinstance(recover, str) and recover != "launch":
        raise InputError(f"recover {recover!r}: give a point or 'launch'")
    if isinstance(recover, str) and launches is None and candidates is None:
        raise InputError("--recover launch needs --launch or --launch-candidates")
    prior = (np.empty((0, base.features.n_features)) if prior is None
             else np.asarray(prior, dtype=float).reshape(-1, base.features.n_features))
    camp = Campaign(dives=[], prior=prior, centre_weights=centre_weights)
    for k in range(1, n_dives + 1):
        collected = camp.collected_after(k - 1)
        if candidates is not None:
            options = list(enumerate(candidates))
        else:
            options = [(None, None if launches is None else launches[k - 1])]
        best, tried = None, []
        for ci, q in options:
            rec = (q if isinstance(recover, str) else recover)
            if progress is not None:
                where = "" if ci is None else f" from launch candidate {ci + 1}/{len(options)}"
                progress(f"dive {k}/{n_dives}{where}")
            try:
                problem = _dive_problem(base, q, rec, collected, centre_weights)
                result, plan = run_planner(problem, planner, iterations=iterations,
                                           time_limit=time_limit, restarts=restarts,
                                           seed=seed + k - 1, params=params, progress=None)
            except PlanningError as exc:
                if ci is None:
                    raise
                camp.warnings.append(f"dive {k}: launch candidate {ci + 1} skipped ({exc})")
                continue
            obj = float(result.metrics.get("objective", result.metrics["m_k"]))
            tried.append((ci, obj))
            if best is None or obj < best[0]:
                best = (obj, ci, q, problem, result, plan)
        if best is None:
            raise PlanningError(f"dive {k}: no launch candidate gives a feasible dive; see the "
                                "warnings, or give other candidates")
        _, ci, q, problem, result, plan = best
        z = track_features(problem.features, result.path, problem.sample_spacing_m,
                           f"dive {k}")
        camp.dives.append(Dive(index=k, launch=q, result=result, plan=plan, features=z,
                               candidate=ci, tried=tried))
    return camp


def campaign_metrics(camp: Campaign, space, fits) -> list:
    """One row per state of the campaign (before it when there are prior tracks, then after
    each dive): in-sample M_K and M_C on ``space`` and held-out M_K and M_C (mean and std over
    ``fits``, a fitted :class:`~auvmission.featurespace.heldout.HeldOutFits`) of the union of every sample
    collected so far, with the metres flown and the samples."""
    rows = []
    start = 0 if len(camp.prior) else 1
    flown = 0.0
    for k in range(start, len(camp.dives) + 1):
        z = camp.collected_after(k)
        if k:
            flown += float(camp.dives[k - 1].result.length_m)
        z_w = space.transform(z)
        held = summarise(fits.score_features(z))
        rows.append({
            "after": "prior tracks" if k == 0 else f"dive {k}",
            "dive": k, "length_m": flown, "n_samples": int(len(z)),
            "m_k_held_out": held["m_k"], "m_k_held_out_std": held["m_k_std"],
            "m_c_held_out": held["m_c"], "m_c_held_out_std": held["m_c_std"],
            "m_k": m_k(z_w, space.centres_w_), "m_c": m_c(space.labels(z), space.n_clusters_),
        })
    return rows


def table_markdown(rows, n_fits: int) -> str:
    """The campaign table as Markdown."""
    lines = [f"| after | flown (m) | samples | M_K held-out ({n_fits} fits) | "
             "M_C held-out | M_K in-sample | M_C in-sample |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(
            f"| {r['after']} | {r['length_m']:.0f} | {r['n_samples']} | "
            f"{r['m_k_held_out']:.3f} ± {r['m_k_held_out_std']:.3f} | "
            f"{r['m_c_held_out']:.2f} ± {r['m_c_held_out_std']:.2f} | {r['m_k']:.3f} | "
            f"{r['m_c']:.2f} |")
    return "\n".join(lines) + "\n"
