"""Campaigns: the collected set of earlier dives in rewards, metrics and plans; prior tracks;
the habitat model's uncertainty."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from auvmission import formats
from auvmission.campaign import (HabitatModel, plan_campaign, prior_features, read_labels,
                                 read_points, read_track_lonlat, track_features,
                                 uncertainty_weights)
from auvmission.core.errors import InputError
from auvmission.featurespace.metrics import evaluate_path, path_points
from auvmission.mission.model import Mission
from auvmission.pipeline import build_problem
from auvmission.planners.toolkit import AimPool
from auvmission.featurespace.reward import farthest_first
from auvmission.terrain.synthetic import make_site

SEEDS = (0, 1, 2, 3)
BUDGET = 600.0


@pytest.fixture(scope="module")
def sites():
    out = {}
    for s in SEEDS:
        site = make_site(rows=120, cols=120, seed=s)
        out[s] = (site, build_problem(site.bathymetry, "sparus2", BUDGET, seed=s))
    return out


def _samples(problem, path):
    return track_features(problem.features, path, problem.sample_spacing_m)


def test_aim_pool_and_metrics_start_from_the_collected_set(sites):
    site, base = sites[0]
    rng = np.random.default_rng(0)
    prior = base.features.sample(*base.bathymetry.random_valid_xy(50, rng).T)
    problem = dataclasses.replace(base, collected=prior, constraints=None, router=None)
    pool = AimPool.draw(problem, 300, np.random.default_rng(1))
    prior = problem.collected  # the rows without features are dropped
    assert 0 < len(prior) <= 50
    want = farthest_first(pool.z, problem.collected_w) ** 2
    np.testing.assert_allclose(pool.d2, want, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(pool.prior_sq, want, rtol=1e-4, atol=1e-4)
    # M_K of a path in the campaign is M_K of the union of its samples and the collected ones
    path = base.bathymetry.random_valid_xy(2, rng)
    got = problem.evaluate(path)
    z = np.vstack([prior, _samples(base, path)])
    union = evaluate_path(path, base.features, base.space, collected=prior)
    assert got["m_k"] == pytest.approx(union["m_k"])
    centres = base.space.centres_w_
    assert got["m_k"] == pytest.approx(farthest_first(centres, base.space.transform(z)).sum())
    assert got["objective"] == pytest.approx(got["m_k"])
    assert got["m_k"] <= base.evaluate(path)["m_k"] + 1e-9


def test_dive_two_goes_where_dive_one_did_not(sites):
    """Over seeds: the campaign's second dive samples features farther from dive 1's than an
    independent second plan does, and (templates: the same candidates, ranked on the union)
    its campaign M_K is never worse."""
    farther = []
    for s in SEEDS:
        _, base = sites[s]
        for planner, it in (("templates", 150), ("rrt", 150)):
            camp = plan_campaign(base, 2, planner=planner, iterations=it, restarts=1, seed=s)
            d1, d2 = camp.dives
            z1 = base.space.transform(d1.features)
            indep = plan_campaign(base, 1, planner=planner, iterations=it, restarts=1,
                                  seed=s + 1).dives[0]
            far_c = farthest_first(base.space.transform(d2.features), z1).mean()
            far_i = farthest_first(base.space.transform(indep.features), z1).mean()
            farther.append(far_c - far_i)
            u_c = evaluate_path(d2.result.path, base.features, base.space,
                                collected=d1.features)["m_k"]
            u_i = evaluate_path(indep.result.path, base.features, base.space,
                                collected=d1.features)["m_k"]
            assert d2.result.metrics["m_k"] == pytest.approx(u_c)
            if planner == "templates":
                assert u_c <= u_i + 1e-9, (s, u_c, u_i)
                # never nearer dive 1 (the same candidate may win both: then as far)
                assert far_c >= far_i, (s, far_c, far_i)
    assert np.mean(farther) > 0, farther


def test_launch_per_dive_and_candidates(sites):
    _, base = sites[1]
    rng = np.random.default_rng(5)
    cands = []
    while len(cands) < 3:
        q = base.bathymetry.random_valid_xy(1, rng)[0]
        try:
            base.check_start(q)
        except Exception:
            continue
        cands.append(q)
    camp = plan_campaign(base, 2, launches=cands[:2], planner="templates", iterations=100,
                         restarts=1, seed=3)
    for d, q in zip(camp.dives, cands[:2]):
        np.testing.assert_allclose(d.result.path[0], q)
    camp = plan_campaign(base, 2, candidates=np.array(cands), planner="templates",
                         iterations=100, restarts=1, seed=3)
    for d in camp.dives:
        objs = dict(d.tried)
        assert len(objs) == 3
        assert objs[d.candidate] == min(objs.values())
        np.testing.assert_allclose(d.result.path[0], cands[d.candidate])
    with pytest.raises(InputError, match="--launch points for 3 dives"):
        plan_campaign(base, 3, launches=cands[:2])


@pytest.fixture(scope="module")
def flown(sites, tmp_path_factory):
    """One dive over a synthetic site, written in every format a prior track may come in."""
    site, base = sites[2]
    d = plan_campaign(base, 1, planner="templates", iterations=80, restarts=1, seed=2).dives[0]
    folder = tmp_path_factory.mktemp("tracks")
    mission = Mission.from_plan(d.plan, base.vehicle, base.bathymetry, vertical_mode="depth")
    files = {}
    for name, ext in (("cola2", ".xml"), ("mavlink", ".waypoints"), ("qgc-plan", ".plan"),
                      ("csv", ".csv"), ("geojson", ".geojson")):
        files[name] = folder / f"track{ext}"
        formats.write(mission, files[name], fmt=name)
    files["plan"] = folder / "plan.geojson"
    d.plan.save(files["plan"])
    ll = d.plan.lonlat()
    dense = np.linspace(0, 1, 200)
    seg = np.array([np.interp(dense * (len(ll) - 1), np.arange(len(ll)), ll[:, j])
                    for j in (0, 1)]).T
    nav = folder / "navlog.csv"
    nav.write_text("time,Latitude,Longitude,depth\n" + "".join(
        f"{i},{la:.8f},{lo:.8f},10\n" for i, (lo, la) in enumerate(seg)))
    files["navlog"] = nav
    return base, d, files


@pytest.mark.parametrize("kind", ["cola2", "mavlink", "qgc-plan", "csv", "geojson", "plan",
                                  "navlog"])
def test_prior_tracks_of_every_format_are_read(flown, kind):
    base, d, files = flown
    ll = read_track_lonlat(files[kind])
    # every vertex of the plan is a vertex of the track read back (within a metre; a mission
    # may split legs)
    x, y = base.bathymetry.lonlat_to_xy(ll[:, 0], ll[:, 1])
    got = np.column_stack([x, y])
    near = np.hypot(*(d.result.path[:, None, :] - got[None, :, :]).transpose(2, 0, 1)).min(1)
    if kind != "navlog":
        assert near.max() < 1.0
    z = prior_features([files[kind]], base.bathymetry, base.features, base.sample_spacing_m)
    assert len(z) > 0.9 * len(d.features)
    zw = base.space.transform(z)
    # the track's samples are the dive's features
    assert farthest_first(base.space.transform(d.features), zw).max() < 0.5


def test_prior_errors_are_one_line(flown, tmp_path):
    base, _, _ = flown
    args = (base.bathymetry, base.features, base.sample_spacing_m)
    off = tmp_path / "off.csv"
    off.write_text("lat,lon\n10.0,10.0\n10.001,10.001\n")
    with pytest.raises(InputError, match="off the raster") as e:
        prior_features([off], *args)
    assert "\n" not in str(e.value)
    with pytest.raises(InputError, match="no such file"):
        prior_features([tmp_path / "missing.xml"], *args)
    junk = tmp_path / "junk.xml"
    junk.write_text("<mission><nonsense/></mission>")
    with pytest.raises(InputError, match="cannot read it as a track"):
        prior_features([junk], *args)
    nocols = tmp_path / "nocols.csv"
    nocols.write_text("a,b\n1,2\n")
    with pytest.raises(InputError, match="no lat/lon columns"):
        prior_features([nocols], *args)


def test_points_from_csv_and_geojson(flown, tmp_path):
    base, d, _ = flown
    ll = d.plan.lonlat()[:3]
    c = tmp_path / "c.csv"
    c.write_text("name,latitude,longitude\n" + "".join(f"p{i},{la},{lo}\n"
                                                        for i, (lo, la) in enumerate(ll)))
    g = tmp_path / "c.geojson"
    import json

    g.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {},
         "geometry": {"type": "Point", "coordinates": [lo, la]}}
        for lo, la in ll]}))
    for f in (c, g):
        np.testing.assert_allclose(read_points(f, base.bathymetry), d.result.path[:3], atol=1e-3)


def _labels_csv(path, site, problem, xy):
    r, c = problem.features.cell_index(xy[:, 0], xy[:, 1])
    lon, lat = problem.bathymetry.xy_to_lonlat(xy[:, 0], xy[:, 1])
    names = site.class_names
    path.write_text("lat,lon,class\n" + "".join(
        f"{la:.9f},{lo:.9f},{names[site.habitat[i, j]]}\n"
        for la, lo, i, j in zip(lat, lon, r, c)))
    return path


def test_uncertainty_term_moves_the_plan_to_uncertain_cells(sites, tmp_path):
    """The habitat model from dive 1's labels weighs the centres where it is unsure; dive 2
    planned with those weights samples cells where the model is less sure than dive 2 without
    them (the same planner, seed and collected set: only the weights differ)."""
    gained = []
    for s in (1, 2, 3):
        site, base = sites[s]
        d1 = plan_campaign(base, 1, planner="templates", iterations=150, restarts=1,
                           seed=s).dives[0]
        xy = path_points(d1.result.path, base.sample_spacing_m)
        zl, yl = read_labels(_labels_csv(tmp_path / f"l{s}.csv", site, base, xy),
                             base.bathymetry, base.features)
        model = HabitatModel(random_state=s).fit(zl, yl)
        w = uncertainty_weights(base.space, model, 5.0)
        assert (w >= 1).all() and w.max() > w.min()
        np.testing.assert_allclose(uncertainty_weights(base.space, model, 0.0), 1.0)
        kw = dict(planner="rrt", iterations=400, restarts=1, seed=s + 1, prior=d1.features)
        plain = plan_campaign(base, 1, **kw).dives[0]
        guided = plan_campaign(base, 1, centre_weights=w, **kw).dives[0]
        assert guided.result.metrics["objective"] == pytest.approx(evaluate_path(
            guided.result.path, base.features, base.space, collected=d1.features,
            centre_weights=w)["objective"])
        gained.append(model.uncertainty(guided.features).mean()
                      - model.uncertainty(plain.features).mean())
    # on the whole (a seed where both pick the same path gains nothing)
    assert np.mean(gained) > 0 and max(gained) > 0, gained


def test_labels_need_two_classes_and_positions_on_the_raster(sites, tmp_path):
    site, base = sites[0]
    one = tmp_path / "one.csv"
    xy = base.bathymetry.random_valid_xy(5, np.random.default_rng(0))
    lon, lat = base.bathymetry.xy_to_lonlat(xy[:, 0], xy[:, 1])
    one.write_text("lat,lon,class\n" + "".join(f"{a},{b},sand\n" for a, b in zip(lat, lon)))
    zl, yl = read_labels(one, base.bathymetry, base.features)
    with pytest.raises(InputError, match="at least two"):
        HabitatModel().fit(zl, yl)
    off = tmp_path / "off.csv"
    off.write_text("lat,lon,class\n1,1,sand\n")
    with pytest.raises(InputError, match="no position lies on the raster"):
        read_labels(off, base.bathymetry, base.features)
    nocls = tmp_path / "nocls.csv"
    nocls.write_text("lat,lon\n1,1\n")
    with pytest.raises(InputError, match="no class column"):
        read_labels(nocls, base.bathymetry, base.features)
