"""The shared steps of ``plan``, ``export`` and ``evaluate``: bathymetry -> features -> space ->
problem, and problem -> planner -> :class:`~auvmission.planners.plan.SurveyPlan`.

``build_problem`` reads the bathymetry (optionally cropped to an area), computes or loads the
features, fits the feature space (seeded), loads the vehicle and validates the start.
``run_planner`` runs a registered planner with restarts (best kept by M_K) and wraps the result in
a SurveyPlan that records the planner, its parameters, the seed, budget, vehicle, bathymetry hash
and metrics.

Given a :class:`~auvmission.core.cache.SiteCache`, what is computed from a site read from a file
(its geometric features, the fitted feature space, the held-out fits of
:func:`cached_held_out_fits`) is kept and reused when the same site is planned on again with the
same settings; the results are the same, to the byte, with or without it.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from shapely.geometry import mapping

from .terrain.bathymetry import Bathymetry
from .core import cache as _cache
from .core.cache import SiteCache
from .core.errors import FeatureError, InputError
from .terrain.features import compiled as _compiled, encoded
from .terrain.features import geometric as _geometric, raster as _raster
from .terrain.features.geometric import geometric_features
from .terrain.features.raster import FeatureRaster
from .mission.model import water_levels
from .motion.constraints import Constraints
from .motion.field import check_field_on_raster, field_geometry, is_area_file, read_area
from .core.geo import WGS84, crs_to_string, parse_crs, transform_xy
from .core.bounds import MAX_PLAN_CELLS, check_endurance, check_site
from .planners.plan import SurveyPlan
from .planners import Termination, default_iterations, get_planner, plan_multistart
from .planners.problem import SurveyProblem
from .featurespace import heldout as _heldout, space as _space
from .featurespace.heldout import DEFAULT_K, DEFAULT_K_SWEEP, MIN_FITS, HeldOutFits, held_out_fits
from .featurespace.space import FeatureSpace
from .terrain.synthetic import read_habitat
from .vehicle.profile import VehicleProfile, load_vehicle


def cache_dir(cache: SiteCache | None = None) -> Path:
    """The cache's root: ``cache``'s, else ``$AUVMISSION_CACHE``, else the user's cache folder
    (:func:`auvmission.core.cache.default_root`)."""
    if cache is not None and cache.root is not None:
        return cache.root
    return _cache.default_root()


def _cached(cache, bathy) -> bool:
    """Whether ``cache`` keeps what is computed from ``bathy``: only a raster read from a file
    (it has a SHA-256) is a site the cache can recognise."""
    return cache is not None and cache.enabled and bool(getattr(bathy, "sha256", None))


def cached_geometric_features(bathy, cache: SiteCache | None = None) -> FeatureRaster:
    """:func:`geometric_features` of ``bathy``, from ``cache`` when it was computed before for
    the same site (raster, band, values, CRS and grid as read)."""
    if not _cached(cache, bathy):
        return geometric_features(bathy)
    fields = {"site": _cache.site_fields(bathy),
              "features": {"kind": "geometric", "params": {}},
              "code": _cache.code_digest(_geometric, _compiled, _raster),
              "versions": _cache.versions()}
    return cache.get_or_compute("features", fields, lambda: geometric_features(bathy),
                                site=_cache.site_words(bathy))


def fit_space(features, seed: int = 0, cache: SiteCache | None = None,
              bathy=None) -> FeatureSpace:
    """``FeatureSpace(random_state=seed).fit(features)``, from ``cache`` when the same space
    was fitted before to the same features (``bathy``: the site they are of; without a raster
    read from a file nothing is cached)."""
    space = FeatureSpace(random_state=seed)
    if not _cached(cache, bathy):
        return space.fit(features)
    fields = {"features": _cache.features_digest(features),
              "space": dict(vars(space)),  # its parameters (the constructor only stores them)
              "code": _cache.code_digest(_space),
              "versions": _cache.versions(sklearn=True)}
    return cache.get_or_compute("space", fields, lambda: space.fit(features),
                                site=_cache.site_words(bathy))


def cached_held_out_fits(problem, seed: int = 0, cache: SiteCache | None = None,
                         n_fits: int = MIN_FITS, n_centres: int = DEFAULT_K,
                         k_sweep=DEFAULT_K_SWEEP) -> HeldOutFits:
    """:func:`~auvmission.featurespace.heldout.held_out_fits` of ``problem``, from ``cache``
    when the same fits were made before for the same features: a site planned on again never
    refits them."""
    def compute():
        return held_out_fits(problem, seed=seed, n_fits=n_fits, n_centres=n_centres,
                             k_sweep=k_sweep)

    bathy = problem.bathymetry
    if not _cached(cache, bathy):
        return compute()
    # the settings held_out_fits fits with, read from an unfitted twin
    twin = HeldOutFits(n_fits=n_fits, n_centres=n_centres, k_sweep=tuple(k_sweep), seed=seed,
                       exclude_seeds=(int(problem.space.random_state),),
                       n_clusters=int(problem.space.n_clusters))
    settings = {"n_fits": int(twin.n_fits), "n_centres": int(twin.n_centres),
                "k_sweep": [int(k) for k in twin.k_sweep], "seed": int(twin.seed),
                "exclude_seeds": [int(s) for s in twin.exclude_seeds],
                "n_pool": int(twin.n_pool), "n_clusters": int(twin.n_clusters)}
    fields = {"features": _cache.features_digest(problem.features), "heldout": settings,
              "code": _cache.code_digest(_heldout, _space),
              "versions": _cache.versions(sklearn=True)}
    return cache.get_or_compute("heldout", fields, compute, site=_cache.site_words(bathy))


def _grid_key(bathy) -> str:
    import hashlib

    h = hashlib.sha256()
    h.update((bathy.sha256 or "").encode())
    h.update(repr(tuple(round(v, 6) for v in tuple(bathy.transform)[:6])).encode())
    h.update(repr(tuple(bathy.shape)).encode())
    h.update(bathy.crs.to_wkt().encode())
    h.update(np.ascontiguousarray(np.isfinite(bathy.depth)).tobytes())  # area masks differ
    return h.hexdigest()[:20]


def encoded_for(bathy, model=None, seed: int = 0, use_cache: bool = True,
                cache: SiteCache | None = None):
    """Encoded features of ``bathy``: from ``model`` (an EncodedModel or a .pt path) or, when
    None, from an autoencoder trained on this raster (seeded). Trained models and computed
    features are cached (under :func:`cache_dir`: ``models/`` and ``features/``) and reused
    when the raster, grid and model match. ``cache``: the site cache whose root (and whose
    being disabled) is followed; None: the default root."""

    encoded.require_torch()
    # Only a raster read from a file has a content hash to key the cache on.
    use_cache = use_cache and bool(bathy.sha256) and (cache is None or cache.enabled)
    root = cache_dir(cache)
    if model is None:
        mpath = root / "models" / f"{(bathy.sha256 or '')[:20]}-default-s{seed}.pt"
        if use_cache and mpath.exists():
            try:
                model = encoded.load_model(mpath)
            except Exception:  # a damaged cache entry is retrained, never trusted
                model = None
        if model is None:
            model = encoded.train(bathy, seed=seed, progress=True)
            if use_cache:
                mpath.parent.mkdir(parents=True, exist_ok=True)
                model.save(mpath, overwrite=True)
    elif not hasattr(model, "state_dict"):
        model = encoded.load_model(model)
        model.check_compatible(bathy)
    fpath = root / "features" / f"{_grid_key(bathy)}-{model.sha256[:16]}.tif"
    if use_cache and fpath.exists():
        try:
            fr = FeatureRaster.load(fpath)
            if fr.matches(bathy) and fr.tags.get("model_sha256") == model.sha256:
                return fr
        except FeatureError:
            pass
    fr = encoded.encoded_features(bathy, model)
    if use_cache:
        fpath.parent.mkdir(parents=True, exist_ok=True)
        fr.save(fpath, overwrite=True)
    return fr


def _load_features(bathy, features, seed: int, cache: SiteCache | None = None):

    if features is None or (isinstance(features, str) and features == "geometric"):

        return cached_geometric_features(bathy, cache)
    if isinstance(features, FeatureRaster):
        return features
    if isinstance(features, str) and features == "encoded":
        return encoded_for(bathy, seed=seed, cache=cache)
    p = Path(features)
    if not p.exists():
        raise FeatureError(
            f"--features {features}: no such file; give a feature raster (.tif from "
            "'auvmission features'), an encoder model (.pt), 'geometric' or 'encoded'"
        )
    if p.suffix.lower() == ".pt":
        return encoded_for(bathy, model=p, seed=seed, cache=cache)
    fr = FeatureRaster.load(p)
    if not fr.matches(bathy):
        raise FeatureError(
            f"{p}: the feature raster is not on the bathymetry's grid (after any --area crop); "
            "compute the features from this bathymetry with the same --area"
        )
    return fr


def _load_habitat(bathy, habitat):
    """Habitat labels on the bathymetry's grid: an int array as it is, or a label GeoTIFF
    sampled at the bathymetry's cell centres (so a crop by --area still lines up)."""
    if habitat is None:
        return None
    if isinstance(habitat, np.ndarray):
        if habitat.shape != tuple(bathy.shape):
            raise InputError(f"habitat labels are {habitat.shape} but the bathymetry is "
                             f"{tuple(bathy.shape)}; they must share one grid")
        return habitat.astype(np.int64)

    labels, _names, transform, crs = read_habitat(habitat)
    rows, cols = np.indices(bathy.shape)
    x, y = bathy.rc_to_xy(rows.ravel(), cols.ravel())
    if crs is not None and parse_crs(crs.to_wkt()) != bathy.crs:
        x, y = transform_xy(bathy.crs, parse_crs(crs.to_wkt()), x, y)
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    c = np.floor((x - transform.c) / transform.a).astype(np.int64)
    r = np.floor((y - transform.f) / transform.e).astype(np.int64)
    inside = (r >= 0) & (r < labels.shape[0]) & (c >= 0) & (c < labels.shape[1])
    out = np.full(r.shape, -1, dtype=np.int64)
    out[inside] = labels[r[inside], c[inside]]
    out = out.reshape(bathy.shape)
    if not (out >= 0).any():
        raise InputError(f"--habitat {habitat}: no labelled cell overlaps the bathymetry; check "
                         "its extent and CRS")
    return out


def parse_point(value, bathy, flag: str, latlon: bool | None = None) -> np.ndarray:
    """A point given as ``"LAT,LON"`` (degrees) or ``"E,N"`` (metres in the raster's CRS), a
    text or a pair, as projected (x, y). ``latlon`` None decides: two numbers that are valid
    latitude and longitude are lat/lon (eastings and northings never are).

    A point that lands far outside the raster (farther than the raster is across: a misreading
    rather than a point beside the survey) is refused when another reading of the same two
    numbers lands on it (exchanged, or as LAT,LON instead of E,N, or the other way round), with
    that reading offered, or when it reads as E,N but looks like degrees."""
    if isinstance(value, str):
        parts = [p for p in value.replace(" ", "").split(",") if p]
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            vals = []
    else:
        vals = [float(v) for v in np.asarray(value, dtype=float).reshape(-1)]
    if len(vals) != 2 or not all(np.isfinite(vals)):
        raise InputError(f"{flag} {value!r}: give two numbers, LAT,LON in degrees or E,N in "
                         "the raster's CRS")
    a, b = vals
    pair = f"{a:.10g},{b:.10g}"
    swapped = f"{b:.10g},{a:.10g}"
    shown = value if isinstance(value, str) else pair
    decided = latlon is None
    if latlon is None:
        latlon = abs(a) <= 90 and abs(b) <= 180
    if latlon:
        if abs(a) > 90 or abs(b) > 180:
            hint = f" (did you mean {swapped}? latitude first)" if _is_latlon(b, a) else ""
            raise InputError(f"{flag} {shown!r}: give LAT,LON in degrees{hint}")
        xy = _lonlat_xy(bathy, a, b)
        far = _far_off(bathy, xy)
        if not far:
            return xy
        head = f"{flag} {shown!r}: read as LAT,LON it lies {_distance(far)} outside the raster"
        if _is_latlon(b, a) and _on_raster(bathy, _lonlat_xy(bathy, b, a)):
            raise InputError(f"{head}, but {swapped} lies on it; did you mean LAT,LON {swapped} "
                             "(latitude first)?")
        if decided and _on_raster(bathy, np.array([a, b])):
            # small eastings and northings (a local grid) read as degrees too
            how = f" (give metres as --start {pair})" if flag == "--launch" else ""
            raise InputError(f"{head}, but E,N {pair} in the raster's CRS lies on it; did you "
                             f"mean E,N {pair}?{how}")
        return xy
    xy = np.array([a, b])
    far = _far_off(bathy, xy)
    if not far:
        return xy
    head = (f"{flag} {shown!r}: read as E,N in the raster's CRS it lies {_distance(far)} "
            "outside the raster")
    degrees = " (give degrees with --launch or --start-latlon)" if flag == "--start" else ""
    for lat, lon in ((a, b), (b, a)):  # the pair as LAT,LON, and exchanged
        if _is_latlon(lat, lon) and _on_raster(bathy, _lonlat_xy(bathy, lat, lon)):
            raise InputError(f"{head}, but LAT,LON {lat:.10g},{lon:.10g} lies on it; did you "
                             f"mean LAT,LON {lat:.10g},{lon:.10g}?{degrees}")
    if _on_raster(bathy, np.array([b, a])):
        raise InputError(f"{head}, but E,N {swapped} lies on it; did you mean E,N {swapped} "
                         "(easting first)?")
    if abs(a) <= 180 and abs(b) <= 180:
        # no projected coordinate near a real raster is this small: degrees, mistyped
        x0, y0, x1, y1 = bathy.bounds
        lon, lat = bathy.xy_to_lonlat(np.array([0.5 * (x0 + x1)]), np.array([0.5 * (y0 + y1)]))
        why = (f"{a:.10g} is no latitude" if abs(a) > 90 else "as LAT,LON it lies "
               f"{_distance(_off_raster_m(bathy, _lonlat_xy(bathy, a, b)))} outside it too")
        raise InputError(f"{head}, and as degrees it is no place near it ({why}); did you mean "
                         f"LAT,LON? The raster lies at about {float(lat[0]):.5f},"
                         f"{float(lon[0]):.5f}{degrees}")
    return xy


def _on_raster(bathy, xy) -> bool:
    return _off_raster_m(bathy, xy) == 0.0


def _is_latlon(lat: float, lon: float) -> bool:
    return abs(lat) <= 90 and abs(lon) <= 180


def _lonlat_xy(bathy, lat: float, lon: float) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        x, y = bathy.lonlat_to_xy(lon, lat)
    return np.array([float(np.asarray(x).reshape(-1)[0]), float(np.asarray(y).reshape(-1)[0])])


def _off_raster_m(bathy, xy) -> float:
    """Distance (m) of a projected point from the raster's bounds (0 on it, inf when the point
    could not be projected)."""
    if not np.isfinite(xy).all():
        return float("inf")
    x0, y0, x1, y1 = bathy.bounds
    dx = max(x0 - xy[0], 0.0, xy[0] - x1)
    dy = max(y0 - xy[1], 0.0, xy[1] - y1)
    return float(np.hypot(dx, dy))


def _far_off(bathy, xy) -> float:
    """The point's distance from the raster when it is farther off than the raster is across
    (a misread rather than a point just beside the survey), else 0."""
    x0, y0, x1, y1 = bathy.bounds
    d = _off_raster_m(bathy, xy)
    return d if d > float(np.hypot(x1 - x0, y1 - y0)) else 0.0


def _distance(d_m: float) -> str:
    if not np.isfinite(d_m):
        return "beyond the raster's projection"
    return f"{d_m / 1000:.4g} km" if d_m >= 1000 else f"{d_m:.0f} m"


def _area_for_crop(area):
    """``--area`` as the raster reader takes it: a polygon file (GeoJSON, or a QGroundControl
    .plan's inclusion fence) is read by the field readers first, which check every value and
    name the file in one line, and goes on as its lon/lat polygon; a box goes as it is."""
    if area is not None and isinstance(area, (str, Path)) and is_area_file(area):
        return mapping(read_area(area, WGS84))
    return area


def build_problem(bathy_path, vehicle, budget_m, features=None, area=None, values="auto",
                  crs=None, start=None, start_latlon=None, expansion_m=None, habitat=None,
                  seed: int = 0, launch=None, recover=None, recover_radius_m=None, avoid=None,
                  avoid_buffer_m=None, band=None, cache: SiteCache | None = None,
                  water_level_m: float = 0.0, tide_range_m=None):
    """Everything up to the planner: a validated :class:`~auvmission.planners.problem.SurveyProblem`.

    ``bathy_path``: a raster path or a :class:`~auvmission.terrain.bathymetry.Bathymetry`.
    ``vehicle``: a profile name, a TOML path or a VehicleProfile. ``features``: None or
    "geometric" (computed), "encoded" (an autoencoder trained on this site, seeded), a feature
    raster path, or a FeatureRaster. ``launch``: where the dive starts, ``"LAT,LON"`` or
    ``"E,N"`` (raster CRS) (``start`` (E, N) and ``start_latlon`` (lat, lon) are other spellings;
    give one); None: the informative start. ``recover``: a point as ``launch``, or ``"launch"``;
    the dive then ends within ``recover_radius_m`` (default: the waypoint tolerance) of it.
    ``area``: a box or polygon the raster is cropped to; a polygon file (GeoJSON, or a
    QGroundControl .plan's inclusion fence) is also the operating area. ``avoid``: no-go zone
    files (GeoJSON polygons, or a .plan's exclusion fence), kept ``avoid_buffer_m`` clear
    (default: the vehicle's ``zone_buffer_m``). ``habitat``: a label GeoTIFF or an int array on
    the grid (enables M_H). ``band``: the band of a raster of several bands (``--band``).
    ``cache``: a :class:`~auvmission.core.cache.SiteCache` that keeps the features and the
    fitted feature space of a raster read from a file, reused when the same site is planned on
    again (None: computed every time; the encoded features keep their own cache). The problem
    is the same with or without it. ``water_level_m`` and ``tide_range_m`` (LOW, HIGH; default
    the water level alone): the sea surface's height above the raster's vertical datum during
    the dive; the constraints check the seafloor depth limits at ``d + L`` below the surface,
    conservatively: the shallowest at LOW, the deepest at HIGH (:func:`tide_constraints`).
    """

    try:
        budget_m = float(budget_m)
    except (TypeError, ValueError):
        raise InputError(f"--budget {budget_m!r}: must be a distance in metres") from None
    if not (np.isfinite(budget_m) and budget_m > 0):
        raise InputError(f"--budget {budget_m:g}: must be a positive distance in metres")
    if sum(v is not None for v in (start, start_latlon, launch)) > 1:
        raise InputError("give the launch once: --launch LAT,LON (or E,N), --start E,N or "
                         "--start-latlon LAT,LON")
    if expansion_m is not None:
        expansion_m = float(expansion_m)
        if not (np.isfinite(expansion_m) and expansion_m > 0):
            raise InputError(f"--expansion {expansion_m:g}: must be a positive distance in metres")
    _, low, high = water_levels(water_level_m, tide_range_m)
    prof = vehicle if isinstance(vehicle, VehicleProfile) else load_vehicle(vehicle)
    # The sizes that grow with the input are checked before anything is sized by them
    # (auvmission.core.bounds): the budget against the vehicle, the raster window before it is read,
    # the budget against the site as soon as the raster is.
    check_endurance(budget_m, prof)
    if isinstance(bathy_path, Bathymetry):
        bathy = bathy_path
    else:
        bathy = Bathymetry.open(bathy_path, values=values, crs=crs, area=_area_for_crop(area),
                                max_cells=MAX_PLAN_CELLS, band=band)
    check_site(budget_m, bathy)
    xy = None
    if start is not None:
        xy = parse_point(start, bathy, "--start", latlon=False)
    elif start_latlon is not None:
        xy = parse_point(start_latlon, bathy, "--start-latlon", latlon=True)
    elif launch is not None:
        xy = parse_point(launch, bathy, "--launch")
    rec = None
    if recover is not None:
        if isinstance(recover, str) and recover.strip().lower() == "launch":
            if xy is None:
                raise InputError("--recover launch needs a --launch point")
            rec = xy.copy()
        else:
            rec = parse_point(recover, bathy, "--recover")
    buffer_m = prof.zone_buffer_m if avoid_buffer_m is None else float(avoid_buffer_m)
    fg = field_geometry(bathy.crs, area=area, avoid=avoid, buffer_m=buffer_m)
    # an area off the raster is refused here; zones off it are warned about with the others
    off_raster = check_field_on_raster(fg, bathy.bounds, bathy.crs)
    feats = _load_features(bathy, features, seed, cache)
    space = fit_space(feats, seed, cache, bathy)
    hab = _load_habitat(bathy, habitat)
    problem = SurveyProblem(bathy, feats, space, prof, budget_m, start=xy,
                            expansion_m=expansion_m, habitat=hab,
                            field_geometry=None if fg.empty else fg, recover=rec,
                            recover_radius_m=recover_radius_m,
                            constraints=tide_constraints(bathy, prof, None if fg.empty else fg,
                                                         budget_m, (low, high)))
    problem.warnings = list(problem.warnings) + off_raster
    problem.water_level_m = float(water_level_m or 0.0)
    problem.tide_range_m = None if tide_range_m is None else [float(low), float(high)]
    return problem


def tide_constraints(bathy, vehicle, field, budget_m, tide_m, area_mask=None):
    """The :class:`~auvmission.motion.constraints.Constraints` a problem builds for itself, with
    the seafloor depth limits held over the water levels ``tide_m`` (LOW, HIGH) m above the
    raster's datum; None where ``tide_m`` is None or (0, 0) (the problem builds its own)."""
    if tide_m is None or (float(tide_m[0]) == 0.0 and float(tide_m[1]) == 0.0):
        return None
    return Constraints(bathy, vehicle, area_mask=area_mask, field=field,
                       along_default_m=budget_m, tide_m=tide_m)


def parse_params(items) -> dict:
    """``["k=50", "select=gain"]`` -> ``{"k": 50, "select": "gain"}`` (numbers, true/false, none
    parsed; anything else kept as text)."""
    out = {}
    for item in items or ():
        if "=" not in item:
            raise InputError(f"--param {item!r}: write it as key=value")
        key, text = item.split("=", 1)
        key = key.strip()
        if not key:
            raise InputError(f"--param {item!r}: the key is empty")
        t = text.strip()
        low = t.lower()
        if low in ("true", "false"):
            val = low == "true"
        elif low in ("none", "null"):
            val = None
        else:
            try:
                val = int(t)
            except ValueError:
                try:
                    val = float(t)
                except ValueError:
                    val = t
        out[key] = val
    return out


def run_planner(problem, name: str, iterations=None, time_limit=None, restarts: int = 3,
                seed: int = 0, params=None, progress=None):
    """Run planner ``name`` with ``restarts`` restarts; returns ``(PlanResult, SurveyPlan)``.

    ``progress``: None/False (quiet), True (a tqdm bar over the restarts on stderr) or a callable
    ``progress(done, total)``. Neither ``iterations`` nor ``time_limit``: the planner's own
    default iterations.
    """

    params = dict(params or {})
    if iterations is None and time_limit is None:
        iterations = default_iterations(name)
    planner = get_planner(name, **params)
    stop = Termination(max_iterations=iterations, time_limit_s=time_limit)
    bar = None
    callback = progress if callable(progress) else None
    if progress is True:
        from tqdm.auto import tqdm

        bar = tqdm(total=restarts, desc=f"planning ({name})", unit="restart", leave=False)

        def callback(done, total):
            bar.n = done
            bar.refresh()

    t0 = time.perf_counter()
    try:
        result = plan_multistart(planner, problem, stop, seed=seed, restarts=restarts,
                                 progress=callback)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    result.timing["wall_s"] = wall
    metrics = {k: v for k, v in result.metrics.items()}
    metrics["time_s"] = wall
    metrics["iterations"] = result.iterations
    v = problem.vehicle
    b = problem.bathymetry
    plan = SurveyPlan(
        waypoints=result.path,
        crs=crs_to_string(problem.bathymetry.crs),
        planner=name,
        params={**planner.params, "iterations": iterations, "time_limit_s": time_limit,
                "restarts": restarts, "expansion_m": problem.expansion_m},
        seed=seed,
        budget_m=float(problem.budget_m),
        vehicle=getattr(v, "name", None),
        bathymetry_sha256=getattr(b, "sha256", None),
        metrics=metrics,
        status=result.status,
        bathymetry_path=str(Path(b.source).resolve()) if getattr(b, "source", None) else None,
        bathymetry_values=getattr(b, "values", None),
        bathymetry_crs=getattr(b, "given_crs", None),
        bathymetry_band=getattr(b, "band", None),
        warnings=list(getattr(problem, "warnings", [])),
        leg_kinds=result.leg_kinds,
        launch=None if problem.start is None else [float(v) for v in problem.start],
        recover=None if problem.recover is None else [float(v) for v in problem.recover],
        recover_radius_m=problem.recover_radius_m,
        field_record=None if problem.field_geometry is None else problem.field_geometry.to_record(),
        water_level_m=float(getattr(problem, "water_level_m", 0.0) or 0.0),
        tide_range_m=getattr(problem, "tide_range_m", None),
    )
    return result, plan
