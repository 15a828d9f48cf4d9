"""The per-cell masks that accept legs before the full check, and the compiled kernel that
decides the usual legs, never change an answer: over many random legs on rough real and
synthetic seafloor, with drift, zones and an area mask, the codes equal those of the full check
alone; and both do decide most legs (they are not checks that never fire)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from affine import Affine
from shapely.geometry import Polygon

from auvmission.motion import kernels
from auvmission.terrain.bathymetry import Bathymetry
from auvmission.motion.constraints import Constraints
from auvmission.motion.field import FieldGeometry, Zone
from auvmission.core.geo import parse_crs
from auvmission.pipeline import build_problem
from auvmission.motion.prefilter import CellMasks
from auvmission.terrain.synthetic import make_site
from auvmission.vehicle.profile import load_vehicle

CRS = parse_crs("EPSG:32619")


def _random_legs(bathy, n, rng, lengths=(3.0, 140.0)):
    p0 = bathy.random_valid_xy(n, rng)
    ang = rng.uniform(0, 2 * np.pi, n)
    ln = rng.uniform(*lengths, n)
    p1 = p0 + ln[:, None] * np.column_stack([np.sin(ang), np.cos(ang)])
    heading = np.where(rng.random(n) < 0.2, np.nan, ang + rng.normal(0, 0.6, n))
    along = rng.uniform(0, 3000, n)
    return p0, p1, heading, along


def _without_masks(monkeypatch):
    def never(self, ry, rx, bands):
        n = 1 if np.ndim(ry) == 1 else len(ry)
        return np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    monkeypatch.setattr(CellMasks, "legs_sure", never)


def _rough_site(seed):
    site = make_site(rows=150, cols=150, seed=seed)
    return site.bathymetry


def _field(bathy):
    x0, y0, x1, y1 = bathy.bounds
    w = x1 - x0
    zones = (Zone("a", Polygon([(x0 + 0.3 * w, y0 + 0.3 * w), (x0 + 0.45 * w, y0 + 0.3 * w),
                                (x0 + 0.45 * w, y0 + 0.5 * w)])),
             Zone("b", Polygon([(x0 + 0.6 * w, y0 + 0.6 * w), (x0 + 0.7 * w, y0 + 0.6 * w),
                                (x0 + 0.7 * w, y0 + 0.7 * w), (x0 + 0.6 * w, y0 + 0.7 * w)])))
    area = Polygon([(x0 + 20, y0 + 20), (x1 - 20, y0 + 20), (x1 - 60, y1 - 20),
                    (x0 + 40, y1 - 20)])
    return FieldGeometry(bathy.crs, area=area, zones=zones, buffer_m=8.0)


def _cases(crop_path):
    duxbury = Bathymetry.open(crop_path)
    synth = _rough_site(4)
    sparus = load_vehicle("sparus2")
    steep = dataclasses.replace(sparus, max_rise_pct=8.0, max_descent_pct=12.0)
    exact = dataclasses.replace(sparus, nav_drift_pct=0.0, initial_position_error_m=0.0)
    mask = np.ones(synth.shape, dtype=bool)
    mask[:40, :60] = False
    return [
        ("duxbury drift", Constraints(duxbury, sparus, along_default_m=2500.0)),
        ("duxbury steep, zones", Constraints(duxbury, steep, field=_field(duxbury),
                                            along_default_m=2500.0)),
        ("synthetic no drift, mask", Constraints(synth, exact, area_mask=mask)),
        ("synthetic generic, zones", Constraints(synth, load_vehicle("generic"),
                                                field=_field(synth), along_default_m=3000.0)),
    ]


def _codes(cons, legs):
    p0, p1, h, along = legs
    batch = cons.leg_codes(p0, p1, h, along_m=along)
    single = [cons._leg_code(p0[i], p1[i], h[i], along[i]) for i in range(0, len(p0), 7)]
    return batch, single


@pytest.mark.parametrize("seed", range(3))
def test_masks_and_kernel_never_change_a_leg_code(crop_path, monkeypatch, seed):
    rng = np.random.default_rng(seed)
    for name, cons in _cases(crop_path):
        legs = _random_legs(cons.bathymetry, 1500, rng)
        fast, fast_single = _codes(cons, legs)  # the compiled kernel where numba is installed
        with monkeypatch.context() as m:
            m.setattr(kernels, "AVAILABLE", False)
            masked, masked_single = _codes(cons, legs)  # numpy with the masks
            _without_masks(m)
            full, full_single = _codes(cons, legs)  # numpy, every leg the full check
        assert np.array_equal(masked, full) and masked_single == full_single, name
        assert np.array_equal(fast, full) and fast_single == full_single, name
        # both valid and failing legs, of several reasons, are in the sample
        assert (full == 0).sum() > 100 and (full != 0).sum() > 20, name
        assert len(set(full.tolist())) >= 3, name


@pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")
def test_kernel_decides_most_legs(crop_path):
    cons = Constraints(Bathymetry.open(crop_path), load_vehicle("sparus2"),
                       along_default_m=2500.0)
    p0, p1, h, along = _random_legs(cons.bathymetry, 2000, np.random.default_rng(5))
    codes = kernels.usual_leg_codes(p0, p1, h, along, *cons._kernel_args())
    assert (codes == kernels.UNDECIDED).mean() < 0.5
    assert (codes == kernels.OK).sum() > 500 and (codes == kernels.RISE).sum() > 0


def test_masks_vouch_for_most_legs_over_gentle_seafloor():
    # a gentle 2 % slope with a little relief: nothing can fail away from the edges
    r, c = np.mgrid[0:120, 0:120]
    depth = 30.0 + 0.1 * c + 0.2 * np.sin(r / 7.0)
    b = Bathymetry.from_array(depth, Affine(5.0, 0, 358000.0, 0, -5.0, 4680600.0), CRS,
                              values="depth")
    cons = Constraints(b, load_vehicle("sparus2"), along_default_m=1000.0)
    rng = np.random.default_rng(0)
    p0 = 100 + rng.uniform(0, 400, (400, 2)) + [358000.0, 4680000.0]
    ang = rng.uniform(0, 2 * np.pi, 400)
    p1 = p0 + 60.0 * np.column_stack([np.sin(ang), np.cos(ang)])
    m = cons.masks
    _, s, e = (None, *m.frac(np.stack([p0[:, 0], p1[:, 0]], 1), np.stack([p0[:, 1], p1[:, 1]], 1)))
    states, slopes = m.legs_sure(s, e, m.band(np.full(400, 8.0)))
    assert states.mean() > 0.95 and slopes.mean() > 0.95
    assert (cons.leg_codes(p0, p1, None, along_m=np.zeros(400)) == 0).all()


def test_masks_refuse_to_vouch_where_a_check_can_fail():
    # one steep step (a 2 m cliff between two columns) in flat seafloor, and nodata in a corner
    depth = np.full((80, 80), 40.0)
    depth[:, 40:] = 38.0
    depth[:5, :5] = np.nan
    b = Bathymetry.from_array(depth, Affine(5.0, 0, 358000.0, 0, -5.0, 4680400.0), CRS,
                              values="depth")
    cons = Constraints(b, load_vehicle("sparus2"), along_default_m=500.0)
    m = cons.masks
    slope = m.slope_ok()
    assert not slope[:, 38:42].any()  # the squares across the step are too steep
    assert slope[10:70, 10:30].all() and slope[10:70, 50:75].all()
    assert not slope[0].any() and not slope[:, -1].any()  # squares off the raster
    state = m.state_ok(4).reshape(b.shape)
    assert not state[:9, :9].any()  # nodata within the drift window
    assert not state[0].any() and not state[:, -1].any()  # the edges are never vouched for
    assert state[20:60, 20:60].all()


def test_bilinear_within_equals_lookup(crop_path):
    b = Bathymetry.open(crop_path)
    rng = np.random.default_rng(1)
    xy = b.random_valid_xy(20000, rng)
    depth, _, _ = b.lookup(xy[:, 0], xy[:, 1])
    t = b.transform
    ry, rx = (xy[:, 1] - t.f) / t.e - 0.5, (xy[:, 0] - t.c) / t.a - 0.5
    ok = np.isfinite(depth)
    assert np.array_equal(b.depth_within(ry, rx)[ok], depth[ok])


def test_whitened_table_equals_the_transform(crop_path):
    problem = build_problem(crop_path, "sparus2", 700.0)
    rng = np.random.default_rng(2)
    xy = problem.bathymetry.random_valid_xy(3000, rng)
    xy[:50] += 5000.0  # off the raster
    table = problem.features_w(xy)
    z = problem.features.sample(xy[:, 0], xy[:, 1])
    ok = np.isfinite(z).all(axis=1)
    assert not ok[:50].any() and ok[50:].mean() > 0.9
    assert np.isnan(table[~ok]).all()
    np.testing.assert_allclose(table[ok], problem.space.transform(z[ok]), rtol=0, atol=1e-12)
