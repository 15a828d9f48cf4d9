"""SurveyProblem: everything a planner needs, nothing it doesn't."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from ..motion.constraints import Constraints
from ..core.errors import InputError, PlanningError
from ..motion.legs import sample_leg
from ..core.bounds import check_legs, check_site
from ..featurespace.metrics import evaluate_path
from ..terrain.resolution import (  # noqa: F401  (also imported from here)
    EXPANSION_BUDGET_DIVISOR, EXPANSION_MIN_CELLS, MIN_BUDGET_CELLS, MIN_EXPANSION_CELLS,
    RESOLVED_BUDGET_CELLS, budgets_served, check_resolution, default_expansion_m,
)
from ..featurespace.reward import farthest_first
from ..motion.routing import TO_GO_SLACK, Router
from ..limits import reason_text
from .feasibility import fmt_counts, recovery_beyond_budget, step_m

#: Cells searched around a refused launch or recovery point for the nearest flyable one.
NEAREST_SEARCH_CELLS = 400


#: Largest whitened-feature table kept per problem (values; 8 bytes each): 64 MB.
WHITENED_TABLE_MAX = 8_000_000


@dataclass
class SurveyProblem:
    bathymetry: object  # Bathymetry
    features: object  # FeatureRaster on the bathymetry's grid
    space: object  # fitted FeatureSpace
    vehicle: object  # VehicleProfile
    budget_m: float
    area_mask: np.ndarray | None = None
    start: np.ndarray | None = None  # (2,) projected x, y; None = informative start
    expansion_m: float | None = None
    habitat: np.ndarray | None = None  # optional int label raster for M_H
    sample_spacing_m: float | None = None  # feature sampling along legs; default the cell size
    #: the operating area and no-go zones (:class:`auvmission.motion.field.FieldGeometry`), or None
    field_geometry: object = None
    #: (2,) projected x, y where the dive must end (within ``recover_radius_m``); None: anywhere
    recover: np.ndarray | None = None
    recover_radius_m: float | None = None  # default: the vehicle's waypoint tolerance
    constraints: object = field(default=None, repr=False)
    #: the transit router (:class:`auvmission.motion.routing.Router`) when there is a recovery
    router: object = field(default=None, repr=False, compare=False)
    #: sentences saying why the bathymetry may not resolve this survey (:func:`check_resolution`)
    warnings: list = field(default_factory=list, repr=False, compare=False)
    #: (m, d) raw features already collected (earlier dives of a campaign, tracks flown before):
    #: the farthest-first reward and M_K treat them as part of every path; None: nothing yet
    collected: np.ndarray | None = field(default=None, repr=False, compare=False)
    #: (K,) weight of each k-means centre in the planners' objective (sum over the centres of
    #: weight x distance; see :mod:`auvmission.campaign` for the habitat-uncertainty weights);
    #: None: every centre weighs 1 and the objective is M_K
    centre_weights: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        b = self.bathymetry
        if not self.features.matches(b):
            raise InputError(
                "the feature raster is not on the bathymetry's grid; compute features from this "
                "bathymetry (auvmission features) or drop --features"
            )
        if not np.isfinite(self.budget_m) or self.budget_m <= 0:
            raise InputError(f"budget {self.budget_m} m: must be a positive distance in metres")
        check_resolution(self.budget_m, b.cell_size)  # refuses a budget of under 2 cells
        # before anything is sized by the budget: a track longer than the site can hold
        check_site(self.budget_m, b, flag="budget")
        max_leg = getattr(self.vehicle, "max_leg_length_m", None)
        if self.expansion_m is None:
            self.expansion_m = default_expansion_m(self.budget_m, b.cell_size, max_leg)
        if not self.expansion_m > 0:
            raise InputError("the expansion distance must be positive (metres)")
        # the planners' paths, trees and rollouts hold up to one entry per leg
        check_legs(self.budget_m, min(float(self.expansion_m), float(max_leg or math.inf)))
        self.warnings = check_resolution(self.budget_m, b.cell_size, self.expansion_m)
        if self.budget_m < self.expansion_m:
            raise InputError(
                f"budget {self.budget_m:g} m is shorter than one expansion ({self.expansion_m:g} m); "
                "raise --budget or lower --expansion"
            )
        if self.sample_spacing_m is None:
            self.sample_spacing_m = b.cell_size
        if self.collected is not None:
            z = np.asarray(self.collected, dtype=float).reshape(-1, self.features.n_features)
            self.collected = z[np.isfinite(z).all(axis=1)]
        if self.centre_weights is not None:
            w = np.asarray(self.centre_weights, dtype=float).reshape(-1)
            if w.shape[0] != len(self.space.centres_w_) or not (np.isfinite(w).all()
                                                                 and (w >= 0).all()):
                raise InputError(f"centre weights must be {len(self.space.centres_w_)} "
                                 "non-negative numbers, one per k-means centre")
            self.centre_weights = w
        if self.constraints is None:
            # checks that do not say how far the vehicle has flown assume the whole budget
            self.constraints = Constraints(b, self.vehicle, area_mask=self.area_mask,
                                           field=self.field_geometry,
                                           along_default_m=self.budget_m)
        if self.start is not None:
            self.start = np.asarray(self.start, dtype=float).reshape(2)
            self.check_start(self.start, "launch")
        if self.recover is not None:
            self.recover = np.asarray(self.recover, dtype=float).reshape(2)
            if self.recover_radius_m is None:
                self.recover_radius_m = float(self.vehicle.waypoint_tolerance_m)
            if not (np.isfinite(self.recover_radius_m) and self.recover_radius_m >= 0):
                raise InputError(f"--recover-radius {self.recover_radius_m!r}: give a distance "
                                 ">= 0 in metres")
            self.check_start(self.recover, "recovery point", along_m=self.budget_m)
            if self.start is not None:  # the distance alone decides it: before the router
                far = recovery_beyond_budget(self.start, self.recover, self.budget_m,
                                             self.recover_radius_m, step_m(self))
                if far is not None:
                    raise PlanningError(far)
            self.router = Router(self, goal=self.recover, source=self.start)
            if self.start is not None and not np.isfinite(self.router.to_go(self.start)[0]):
                raise PlanningError(
                    "no checked way leads from the launch to the recovery point (the vehicle's "
                    "limits, the zones or the area cut them apart); move one of them")
            if self.start is not None:
                # the grid's distance itself (without the estimate's slack for the turns): no
                # plan from the launch is shorter than the way back from it
                way = float(self.router.to_go(self.start)[0]) / TO_GO_SLACK
                if way - float(self.recover_radius_m) > self.budget_m:
                    raise PlanningError(
                        f"the recovery point is about {way:.0f} m from the launch by the "
                        f"shortest checked way, more than the {self.budget_m:g} m budget (the "
                        f"straight line is {float(np.hypot(*(self.recover - self.start))):.0f} "
                        f"m): give --budget {math.ceil(way * TO_GO_SLACK):.0f} or more, or a "
                        "recovery point nearer the launch")
            self.constraints.set_recovery(self.router.to_go, self.budget_m)

    # ------------------------------------------------------------------ helpers for planners
    def transit_router(self) -> Router:
        """The router of the transits from the launch and back to recovery (built once)."""
        if self.router is None:
            self.router = Router(self, goal=self.recover, source=self.start)
        return self.router

    @property
    def cell_size(self) -> float:
        return self.bathymetry.cell_size

    def check_start(self, xy, what: str = "start", along_m: float = 0.0):
        """Raise PlanningError saying why ``xy`` cannot be a start (the launch; ``what`` and the
        distance flown by then, ``along_m``, for the recovery point), and naming the nearest
        flyable point."""
        b = self.bathymetry
        x, y = float(xy[0]), float(xy[1])
        x0, y0, x1, y1 = b.bounds
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            raise PlanningError(
                f"{what} ({x:.1f}, {y:.1f}) is outside the raster ({x0:.1f}..{x1:.1f} E, "
                f"{y0:.1f}..{y1:.1f} N){self._nearest_text(xy, along_m)}; give a {what} inside "
                "the survey area"
            )
        if not self.constraints.state_valid(np.array([[x, y]]), along_m=along_m)[0]:
            reason = self.constraints.state_reasons(np.array([[x, y]]), along_m=along_m)[0]
            raise PlanningError(
                f"{what} ({x:.1f}, {y:.1f}) is not usable: {reason_text(reason)} "
                f"({reason}){self._nearest_text(xy, along_m)}; give a {what} in water deep "
                "enough for the vehicle"
            )

    def nearest_flyable(self, xy, along_m: float = 0.0):
        """The valid cell centre nearest ``xy`` for the vehicle after ``along_m`` metres (within
        :data:`NEAREST_SEARCH_CELLS` cells), or None."""
        b = self.bathymetry
        r, c = b.xy_to_rc(float(xy[0]), float(xy[1]))
        k = NEAREST_SEARCH_CELLS
        r0, r1 = max(int(r) - k, 0), min(int(r) + k + 1, b.rows)
        c0, c1 = max(int(c) - k, 0), min(int(c) + k + 1, b.cols)
        if r0 >= r1 or c0 >= c1:
            r0, r1, c0, c1 = 0, b.rows, 0, b.cols
        rr, cc = np.meshgrid(np.arange(r0, r1), np.arange(c0, c1), indexing="ij")
        rr, cc = rr.ravel(), cc.ravel()
        keep = b.valid[rr, cc]
        px, py = b.rc_to_xy(rr[keep], cc[keep])
        pts = np.column_stack([px, py])
        if not len(pts):
            return None
        order = np.argsort(np.hypot(*(pts - np.asarray(xy, dtype=float)).T), kind="stable")
        for s in range(0, len(order), 4096):
            cand = pts[order[s:s + 4096]]
            ok = self.constraints.state_valid(cand, along_m=along_m)
            if ok.any():
                return cand[int(np.argmax(ok))]
        return None

    def _nearest_text(self, xy, along_m) -> str:
        q = self.nearest_flyable(xy, along_m)
        if q is None:
            return "; no flyable point was found near it"
        lon, lat = self.bathymetry.xy_to_lonlat(np.array([q[0]]), np.array([q[1]]))
        d = float(np.hypot(*(q - np.asarray(xy, dtype=float))))
        return (f"; the nearest flyable point is {float(lat[0]):.6f}, {float(lon[0]):.6f} "
                f"(E {q[0]:.1f}, N {q[1]:.1f}), {d:.0f} m away")

    def features_w(self, xy) -> np.ndarray:
        """Whitened features at points (n, d); NaN rows where there are none."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        table = self._whitened_cells()
        if table is not None:
            r, c = self.features.cell_index(xy[:, 0], xy[:, 1])
            return table[np.where(r >= 0, r * self.features.shape[1] + c, len(table) - 1)]
        z = self.features.sample(xy[:, 0], xy[:, 1])
        out = np.full(z.shape, np.nan)
        ok = np.isfinite(z).all(axis=1)
        if ok.any():
            out[ok] = self.space.transform(z[ok])
        return out

    def cell_feature_table(self):
        """Every cell's whitened features, (cells + 1, d), the last row NaN ("off the raster"),
        the table :meth:`features_w` looks points up in; None where it would be too large (the
        features are then whitened per call)."""
        return self._whitened_cells()

    def _whitened_cells(self):
        """Every cell's whitened features, (cells + 1, d) with NaN rows for invalid cells and a
        last NaN row for "off the raster", computed once (as :meth:`FeatureSpace.transform`
        computes them, so the same up to rounding); None where the table would exceed
        :data:`WHITENED_TABLE_MAX` values (the features are then whitened per call)."""
        table = self.__dict__.get("_whitened")
        if table is None:
            f = self.features
            n_cells = int(np.prod(f.shape))
            if (n_cells + 1) * f.n_features > WHITENED_TABLE_MAX:
                return None
            table = np.empty((n_cells + 1, f.n_features))
            # (z - mean) @ whitener, as FeatureSpace.transform; rows of invalid cells NaN, and
            # the last row is "off the raster"
            centred = np.empty((n_cells, f.n_features))
            for k in range(f.n_features):
                centred[:, k] = f.data[k].ravel()
                centred[:, k] -= self.space.mean_[k]
            np.matmul(centred, self.space.whitener_, out=table[:-1])
            table[:-1][~f.valid.ravel()] = np.nan
            table[-1] = np.nan
            self.__dict__["_whitened"] = table
        return table

    def __getstate__(self):
        state = dict(self.__dict__)
        state.pop("_whitened", None)  # rebuilt on demand
        return state

    # ------------------------------------------------------------------ collected before
    @property
    def collected_w(self) -> np.ndarray:
        """(m, d) whitened features already collected (``collected``); (0, d) when none."""
        z = self.collected
        if z is None or len(z) == 0:
            return np.empty((0, self.space.n_features_))
        return self.space.transform(z)

    def prior_centre_distances(self, centres=None) -> np.ndarray:
        """(K,) distance of each k-means centre (default the space's) to the nearest feature
        already collected: the floor every path's M_K terms start from (inf when none)."""
        c = np.asarray(self.space.centres_w_ if centres is None else centres, dtype=float)
        return farthest_first(c, self.collected_w)

    def centre_weight_vector(self) -> np.ndarray:
        """(K,) weights of the objective's centre terms (ones without ``centre_weights``)."""
        if self.centre_weights is None:
            return np.ones(len(self.space.centres_w_))
        return self.centre_weights

    def objective_of(self, z_w) -> float:
        """The planners' objective for a path's whitened features ``z_w``: the weighted sum over
        the centres of their distance to the nearest of ``z_w`` and of the features collected
        before (M_K itself with no weights and nothing collected; lower is better)."""
        d = np.minimum(farthest_first(self.space.centres_w_, z_w), self.prior_centre_distances())
        return float(d @ self.centre_weight_vector())

    def leg_points(self, p0, p1, include_start: bool = False) -> np.ndarray:
        """Points along a leg every ``sample_spacing_m`` (the end included)."""
        return sample_leg(p0, p1, self.sample_spacing_m, include_start)

    def leg_features_w(self, p0, p1, include_start: bool = False) -> np.ndarray:
        """Whitened features sampled along a leg, invalid samples dropped."""
        z = self.features_w(self.leg_points(p0, p1, include_start))
        return z[np.isfinite(z).all(axis=1)]

    def evaluate(self, waypoints) -> dict:
        return evaluate_path(np.asarray(waypoints, dtype=float), self.features, self.space,
                             habitat=self.habitat, spacing=self.sample_spacing_m,
                             collected=self.collected, centre_weights=self.centre_weights)

    def random_valid_xy(self, n: int, rng) -> np.ndarray:
        """Random locations valid by the plain state checks (rejection-sampled from valid cells;
        zones and the drift corridor are left to the legs that reach them)."""
        out = []
        need = n
        why = Counter()
        for _ in range(20):
            cand = self.bathymetry.random_valid_xy(max(2 * need, 64), rng)
            ok = self.constraints.state_valid(cand, nominal=True)
            if not ok.all():
                why.update(r for r in self.constraints.state_reasons(cand[~ok], nominal=True)
                           if r)
            out.append(cand[ok][:need])
            need -= int(min(ok.sum(), need))
            if need <= 0:
                break
        pts = np.vstack(out) if out else np.empty((0, 2))
        if len(pts) == 0:
            counts = fmt_counts(why)
            raise PlanningError(
                "no location in the area satisfies the vehicle's depth and altitude limits "
                f"(rejections: {counts}); check the vehicle profile or the area"
            )
        return pts
