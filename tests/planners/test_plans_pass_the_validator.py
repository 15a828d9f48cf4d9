"""Property: a planned path always passes the validator.

Every registered planner, both shipped vehicles, four sites (synthetic ones of 0.5 m, 1 m and 2 m
cells -- the resolutions where a turn arc or a baseline of one cell against two could let a rise
or a descent through -- and the 5 m Duxbury crop). For each site and vehicle :data:`SEEDS`
seeded draws, each planned by every planner: an expansion distance and a budget of a few
expansions, a launch (:func:`~auvmission.planners.start.choose_start`), a recovery point (the
launch, or another flyable point) and a no-go zone (a random convex polygon near the launch);
a draw the problem refuses (``AuvMissionError``: a launch or recovery point not usable with the
zone, no way between them) is drawn again from the same generator. Every plan a planner makes
goes through the real export gate (:func:`~auvmission.predive.export.export_plan`: the file the
vehicle loads, read back and replayed with its turn arcs) and must come out with no validator
error; a failure names the planner, vehicle, site, seed and draw, says what the planner's own
``path_valid`` makes of the path, places each rise or descent refusal on the validator's turn
arcs or straight legs (``validate._track``), and gives the report's text.

A planner may find no plan for a draw (a ``PlanningError``); those are counted, and
:func:`test_the_draws_gave_enough_plans` (run after the others) fails when more than
:data:`MAX_NO_PLAN_FRACTION` of the plans asked for were not made or fewer than
:data:`MIN_VALIDATED` plans were validated, so the property cannot pass vacuously.

Seeds are ``zlib.crc32`` of ``"site|vehicle|k"`` (never ``hash()``): ``_draw`` from
``np.random.default_rng(seed)``, then the planner with that seed, reproduce a failure. Cost
(the whole module is meant to take about a minute and a half at most): sites, features and
feature spaces are built once per module and each draw once for all planners; plans use half
the planner's own ``checks`` iterations (``field_iterations`` where given), one restart and a
wall-time cap (:data:`PLAN_TIME_LIMIT_S`, the termination's "whichever comes first"), which in
practice stops only ``tsp``, whose routing search on a handful of nodes otherwise runs to its
own 30 s limit: a ``tsp`` plan can therefore differ from run to run, and from machine to
machine.
"""

from __future__ import annotations

import math
import re
import time
import traceback
import zlib
from collections import Counter

import numpy as np
import pytest
from shapely.geometry import MultiPoint, Polygon

from auvmission.core.errors import AuvMissionError, PlanningError, ValidationFailed
from auvmission.featurespace.space import FeatureSpace
from auvmission.motion.field import FieldGeometry, Zone
from auvmission.pipeline import run_planner
from auvmission.planners import get_planner, planner_names
from auvmission.planners.problem import SurveyProblem
from auvmission.planners.start import choose_start
from auvmission.predive import validate as validate_mod
from auvmission.predive.export import export_plan
from auvmission.terrain.bathymetry import Bathymetry
from auvmission.terrain.features.geometric import geometric_features
from auvmission.terrain.synthetic import make_site
from auvmission.vehicle.profile import load_vehicle

#: label -> ("synthetic", cells per side, cell size (m), make_site seed) or ("crop",)
SITES = {
    "synthetic 0.5 m": ("synthetic", 240, 0.5, 3),
    "synthetic 1 m": ("synthetic", 200, 1.0, 5),
    "synthetic 2 m": ("synthetic", 150, 2.0, 1),
    "Duxbury 5 m crop": ("crop",),
}
VEHICLES = ("sparus2", "bluerov2")
PLANNERS = planner_names()
#: draws per (site, vehicle), each planned by every planner
SEEDS = 8
#: the property must be checked on at least this many plans
MIN_VALIDATED = 200
#: at most this fraction of the plans asked for (draws x planners) may not be made
MAX_NO_PLAN_FRACTION = 1.0 / 3.0
#: expansion distance (cells) and budget (expansions) drawn uniformly from these ranges
EXPANSION_CELLS = (12.0, 24.0)
BUDGET_EXPANSIONS = (5.0, 12.0)
#: draws of a budget and launch, and of a recovery point and zone per launch, before giving up
MAX_LAUNCH_DRAWS = 10
MAX_ZONE_DRAWS = 10
#: wall-time cap of one plan (s), whichever comes first with the iterations
PLAN_TIME_LIMIT_S = 0.25
#: of the planner's own ``checks`` iterations for plans with a launch, recovery and zones
ITERATION_FRACTION = 0.5
EXT = {"cola2": "xml", "mavlink": "waypoints", "csv": "csv"}

#: (site, vehicle, planner) -> Counter(draws, validated, no_plan, no_draw, refused, crashed)
TALLY: dict = {}
REDRAWS: dict = {}  # (site, vehicle) -> Counter(redraws): draws refused and made again
NO_PLAN_WHY: dict = {}  # planner -> Counter of the first words of its PlanningErrors
TIMES: dict = {}  # planner or site -> Counter of seconds spent building, drawing, planning...


def seed_of(*parts) -> int:
    return zlib.crc32("|".join(str(p) for p in parts).encode("utf-8"))


class _Sites:
    """Each site's bathymetry, features and fitted feature space, built on first use."""

    def __init__(self, crop_path):
        self.crop_path = crop_path
        self._built = {}

    def __getitem__(self, label):
        if label not in self._built:
            t0 = time.perf_counter()
            spec = SITES[label]
            if spec[0] == "crop":
                bathy = Bathymetry.open(self.crop_path)
            else:
                _, n, cell, s = spec
                bathy = make_site(rows=n, cols=n, cell_size_m=cell, seed=s).bathymetry
            feats = geometric_features(bathy)
            space = FeatureSpace(random_state=seed_of(label) % 2**31).fit(feats)
            self._built[label] = (bathy, feats, space)
            TIMES.setdefault(label, Counter())["site"] += time.perf_counter() - t0
        return self._built[label]


@pytest.fixture(scope="module")
def sites(crop_path):
    return _Sites(crop_path)


def _zone(rng, launch, budget):
    """A random convex polygon (the hull of 3 to 8 points 0.015 to 0.15 budgets from its
    centre) whose centre lies 0.2 to 0.7 budgets from the launch, in any direction: it may
    reach past the raster's edge."""
    bearing = rng.uniform(0.0, 2.0 * math.pi)
    centre = launch + rng.uniform(0.2, 0.7) * budget * np.array([math.cos(bearing),
                                                                  math.sin(bearing)])
    k = int(rng.integers(3, 9))
    ang = rng.uniform(0.0, 2.0 * math.pi, k)
    rad = rng.uniform(0.05, 0.15) * budget * rng.uniform(0.3, 1.0, k)
    corners = centre + rad[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
    return MultiPoint(corners).convex_hull


def _draw(bathy, feats, space, vehicle, rng, tally):
    """A problem with a launch, a recovery point and a no-go zone, all from ``rng``; None when
    no draw gave one. Every refusal of a draw (``AuvMissionError``) draws again."""
    cell = bathy.cell_size
    for _ in range(MAX_LAUNCH_DRAWS):
        e = float(min(rng.uniform(*EXPANSION_CELLS) * cell, vehicle.max_leg_length_m))
        budget = float(rng.uniform(*BUDGET_EXPANSIONS) * e)
        try:
            free = SurveyProblem(bathy, feats, space, vehicle, budget, expansion_m=e)
            launch = choose_start(free, rng, n_candidates=30)
        except AuvMissionError:
            tally["redraws"] += 1
            continue
        for _ in range(MAX_ZONE_DRAWS):
            recover = launch.copy()
            if rng.random() < 0.5:  # another point, 0.05 to 0.3 budgets away (flyable or redrawn)
                bearing = rng.uniform(0.0, 2.0 * math.pi)
                recover = launch + rng.uniform(0.05, 0.3) * budget * np.array(
                    [math.cos(bearing), math.sin(bearing)])
            zone = _zone(rng, launch, budget)
            if not isinstance(zone, Polygon) or not zone.area > 0:
                tally["redraws"] += 1
                continue
            fg = FieldGeometry(crs=bathy.crs, zones=(Zone("no-go", zone),),
                               buffer_m=vehicle.zone_buffer_m)
            try:
                problem = SurveyProblem(bathy, feats, space, vehicle, budget, expansion_m=e,
                                        start=launch, recover=recover, field_geometry=fg)
            except AuvMissionError:
                tally["redraws"] += 1
                continue
            what = (f"budget {budget:.2f} m, expansion {e:.2f} m, launch E {launch[0]:.2f} "
                    f"N {launch[1]:.2f}, recovery E {recover[0]:.2f} N {recover[1]:.2f}, "
                    f"zone {zone.wkt}")
            return problem, what
    return None, None


# ------------------------------------------------------------------ where a refusal lies
def _replayed_pieces(plan, vehicle, bathy, path):
    """The validator's own track pieces (``validate._track``: straight legs and turn arcs) of
    the file ``export_plan`` writes for ``plan`` (exported again with ``force``, ``_track``
    watched), with the along-track interval of each as ``_sample`` lays them end to end:
    [(kind, s0, s1, leg)]."""
    seen = []
    track = validate_mod._track

    def watched(*args, **kwargs):
        out = track(*args, **kwargs)
        seen.append(out[0])
        return out

    validate_mod._track = watched
    try:
        export_plan(plan, vehicle, bathy, path, force=True, overwrite=True)
    finally:
        validate_mod._track = track
    out, s0 = [], 0.0
    for pc in seen[-1]:
        length = float(np.hypot(*(pc[2] - pc[1]))) if pc[0] == "line" else abs(pc[4]) * pc[2]
        out.append((pc[0], s0, s0 + length, pc[-1]))
        s0 += length
    return out


def _where(finding, report, pieces):
    """Whether the samples of an incline finding lie on a turn arc or on a straight leg."""
    prof = report.profile
    s0 = finding.along_track_m
    s1 = finding.end_along_track_m if finding.end_along_track_m is not None else s0
    idx = np.flatnonzero((prof.s >= s0 - 1e-6) & (prof.s <= s1 + 1e-6))
    on = Counter()
    for i in idx:
        s = float(prof.s[i])
        kinds = {k for k, a, b, _ in pieces if a - 1e-6 <= s <= b + 1e-6}
        on["turn arc" if kinds == {"arc"} else "straight leg" if kinds == {"line"}
           else "joint of a leg and an arc"] += 1
    # cross-check from the samples alone: on an arc the heading changes from sample to sample
    hd = np.arctan2(np.diff(prof.y), np.diff(prof.x))
    turning = np.abs(np.angle(np.exp(1j * np.diff(hd)))) > 1e-6
    turn_idx = [i for i in idx if 0 < i < len(prof.s) - 1 and turning[i - 1]]
    arcs = [f"{k} s {a:.2f}-{b:.2f} m (leg to waypoint {leg})" for k, a, b, leg in pieces
            if k == "arc" and a - 1e-6 <= s1 and b + 1e-6 >= s0]
    return (f"    {finding.rule} at waypoint {finding.waypoint}, along track {s0:.2f}-{s1:.2f} m, "
            f"measured {finding.measured} vs limit {finding.limit}: {len(idx)} sample(s) on "
            f"{dict(on)}; {len(turn_idx)} where the replayed heading changes; arcs overlapping: "
            f"{arcs or 'none'}; sample legs {sorted(set(prof.leg[idx].tolist()))}")


def _how(problem, plan, result, its) -> str:
    """How the plan was made, and what the planner's own checks say of it."""
    try:
        ok, fails = problem.constraints.path_valid(np.asarray(plan.waypoints, dtype=float))
        own = "passes" if ok else f"fails ({fails[:4]})"
    except Exception as err:  # noqa: BLE001 - a diagnostic only
        own = f"could not be checked ({err!r})"
    wall = result.timing.get("wall_s", float("nan"))
    return (f"{its} iterations, planned in {wall:.2f} s (cap {PLAN_TIME_LIMIT_S:g} s), status "
            f"{result.status}, {len(plan.waypoints)} waypoints; the path {own} the planner's "
            "own constraints.path_valid")


def _refusal_text(exc, plan, vehicle, bathy, path):
    report = exc.report
    lines = []
    for f in report.errors:
        lines.append(f"    {f.rule}: measured {f.measured} vs limit {f.limit}, waypoint "
                     f"{f.waypoint} (item {f.item}), along track {f.along_track_m}"
                     f"-{f.end_along_track_m} m, E {f.easting} N {f.northing}")
    inclines = [f for f in report.errors if f.rule in ("rise_too_steep", "descent_too_steep")]
    if inclines:
        try:
            pieces = _replayed_pieces(plan, vehicle, bathy, path)
            lines += [_where(f, report, pieces) for f in inclines]
        except Exception as err:  # noqa: BLE001 - a diagnostic only
            lines.append(f"    (could not place the incline findings: {err!r})")
    return "\n".join(lines) + "\n" + report.to_text()


# ------------------------------------------------------------------ the property
_DRAWN = {}  # (site, vehicle) -> [(seed, problem or None, what)]: the latest pair's draws only


def _draws(sites, site_label, vehicle_name):
    """The :data:`SEEDS` draws of a site and vehicle, made once and planned by every planner
    (the items of one site and vehicle run one after another; only their draws are kept)."""
    key = site_label, vehicle_name
    if key not in _DRAWN:
        _DRAWN.clear()
        bathy, feats, space = sites[site_label]
        vehicle = load_vehicle(vehicle_name)
        t0 = time.perf_counter()
        got = []
        for k in range(SEEDS):
            seed = seed_of(site_label, vehicle_name, k)
            got.append((seed,) + _draw(bathy, feats, space, vehicle, np.random.default_rng(seed),
                                       REDRAWS.setdefault(key, Counter())))
        TIMES.setdefault(site_label, Counter())["draw"] += time.perf_counter() - t0
        _DRAWN[key] = got
    return _DRAWN[key]


@pytest.mark.parametrize("name", PLANNERS)
@pytest.mark.parametrize("vehicle_name", VEHICLES)
@pytest.mark.parametrize("site_label", list(SITES))
def test_every_plan_passes_the_export_gate(sites, site_label, vehicle_name, name, tmp_path):
    bathy, _, _ = sites[site_label]
    vehicle = load_vehicle(vehicle_name)
    c = get_planner(name).checks
    its = c.iterations if c.field_iterations is None else c.field_iterations
    its = max(1, math.ceil(its * ITERATION_FRACTION))
    tally = TALLY[site_label, vehicle_name, name] = Counter()
    why = NO_PLAN_WHY.setdefault(name, Counter())
    clock = TIMES.setdefault(name, Counter())
    site_clock = TIMES.setdefault(site_label, Counter())
    failures = []
    for k, (seed, problem, what) in enumerate(_draws(sites, site_label, vehicle_name)):
        tally["draws"] += 1
        head = (f"{name} for {vehicle_name} on the {site_label} site, seed {seed} (draw {k}: "
                f"{what})")
        if problem is None:
            tally["no_draw"] += 1
            continue
        t1 = time.perf_counter()
        try:
            result, plan = run_planner(problem, name, iterations=its,
                                       time_limit=PLAN_TIME_LIMIT_S, restarts=1, seed=seed)
        except PlanningError as exc:
            tally["no_plan"] += 1
            why[re.sub(r"\d+(\.\d+)?", "#", str(exc).split("(")[0]).strip()[:80]] += 1
            continue
        except Exception:  # noqa: BLE001 - collected and reported with the others
            tally["crashed"] += 1
            failures.append(f"{head}: the planner raised\n{traceback.format_exc()}")
            continue
        finally:
            clock["plan"] += time.perf_counter() - t1
            site_clock["plan"] += time.perf_counter() - t1
        t2 = time.perf_counter()
        out = tmp_path / f"dive-{k}.{EXT[vehicle.default_format]}"
        try:
            export_plan(plan, vehicle, bathy, out)
            tally["validated"] += 1
        except ValidationFailed as exc:
            tally["refused"] += 1
            failures.append(f"{head}; {_how(problem, plan, result, its)}: its own export "
                            f"refuses it:\n{_refusal_text(exc, plan, vehicle, bathy, out)}")
        except Exception:  # noqa: BLE001
            tally["crashed"] += 1
            failures.append(f"{head}; {_how(problem, plan, result, its)}: the export raised\n"
                            f"{traceback.format_exc()}")
        finally:
            clock["export"] += time.perf_counter() - t2
            site_clock["export"] += time.perf_counter() - t2
    assert not failures, (f"{len(failures)} of {SEEDS} plans failed:\n\n" + "\n\n".join(failures))


def _table() -> str:
    by = {}
    for (_, _, name), t in TALLY.items():
        by.setdefault(name, Counter()).update(t)
    rows = [f"  {n:10s} " + ", ".join(f"{k} {v}" for k, v in sorted(t.items())) for n, t in
            sorted(by.items())]
    redrawn = sum(REDRAWS.values(), Counter())["redraws"]
    rows.append(f"  draws made again after a refusal: {redrawn}")
    for n, t in sorted(TIMES.items()):
        rows.append(f"  {n:10s} seconds: " + ", ".join(f"{k} {v:.1f}" for k, v in
                                                      sorted(t.items())))
    for n, w in sorted(NO_PLAN_WHY.items()):
        rows += [f"  {n} no plan: {c} x {msg}" for msg, c in w.most_common()]
    return "\n".join(rows)


def test_the_draws_gave_enough_plans():
    expected = {(s, v, n) for s in SITES for v in VEHICLES for n in PLANNERS}
    if set(TALLY) != expected:
        pytest.skip(f"only {len(set(TALLY) & expected)} of the {len(expected)} items of "
                    "test_every_plan_passes_the_export_gate ran")
    total = sum(TALLY.values(), Counter())
    no_plan = total["no_plan"] + total["no_draw"]
    print(f"\nplans validated {total['validated']} of {total['draws']}\n{_table()}")
    assert no_plan <= MAX_NO_PLAN_FRACTION * total["draws"], (
        f"{no_plan} of {total['draws']} draws gave no plan:\n{_table()}")
    assert total["validated"] >= MIN_VALIDATED, (
        f"only {total['validated']} plans validated (at least {MIN_VALIDATED} needed):\n"
        f"{_table()}")
