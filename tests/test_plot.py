"""Figures: each is written, is a valid PNG of a sensible size; the feature-distance map is right."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.image import imread

from auvmission import plot
from auvmission.core.errors import FeatureError, InputError, OutputExistsError
from auvmission.pipeline import build_problem
from auvmission.planners.transects import random_transects
from auvmission.featurespace.reward import farthest_first
from auvmission.terrain.synthetic import make_site


@pytest.fixture(scope="module")
def problem():
    site = make_site(rows=100, cols=100, seed=0)
    return build_problem(site.bathymetry, "sparus2", 400.0, habitat=site.habitat, seed=0)


@pytest.fixture(scope="module")
def paths(problem):
    tr = random_transects(problem, 2, seed=1)
    zigzag = np.array([[358100.0, 4679600.0], [358200.0, 4679900.0], [358300.0, 4679650.0],
                       [358420.0, 4679880.0]])
    return {"zigzag": zigzag, "random transect": tr[0], "another transect": tr[1]}


def check_png(path, min_px=300, max_px=5000):
    img = imread(path)
    assert img.ndim == 3 and img.shape[2] in (3, 4)
    h, w = img.shape[:2]
    assert min_px <= h <= max_px and min_px <= w <= max_px, (h, w)
    assert float(np.std(img[..., :3])) > 0.02  # something is drawn
    return img


def test_paths_over_depth(problem, paths, tmp_path):
    out = plot.plot_paths(problem.bathymetry, paths, tmp_path / "depth.png")
    check_png(out)


def test_paths_over_clusters(problem, paths, tmp_path):
    cl = problem.space.cluster_raster(problem.features)
    out = plot.plot_paths(problem.bathymetry, paths, tmp_path / "clusters.png",
                          background="clusters", clusters=cl,
                          n_clusters=problem.space.n_clusters_, title="clusters")
    check_png(out)


def test_paths_bad_background(problem, paths, tmp_path):
    with pytest.raises(InputError, match="cluster raster"):
        plot.plot_paths(problem.bathymetry, paths, tmp_path / "x.png", background="clusters")
    with pytest.raises(InputError, match="background"):
        plot.plot_paths(problem.bathymetry, paths, tmp_path / "x.png", background="sonar")
    assert not (tmp_path / "x.png").exists()


def test_existing_figure_needs_overwrite(problem, paths, tmp_path):
    out = tmp_path / "depth.png"
    plot.plot_paths(problem.bathymetry, paths, out)
    with pytest.raises(OutputExistsError):
        plot.plot_paths(problem.bathymetry, paths, out)
    plot.plot_paths(problem.bathymetry, paths, out, overwrite=True)


def test_feature_distance_map_is_min_mahalanobis(problem, paths):
    xy = paths["zigzag"]
    dist, transform = plot.feature_distance_map(problem.features, problem.space, xy)
    assert dist.shape == problem.features.shape and transform == problem.features.transform
    valid = problem.features.valid
    assert np.isnan(dist[~valid]).all() and np.isfinite(dist[valid]).all()
    # Brute force for a few cells.
    collected = plot.path_features_w(problem.features, problem.space, xy)
    rng = np.random.default_rng(0)
    rows, cols = np.nonzero(valid)
    pick = rng.choice(rows.size, 50, replace=False)
    z = problem.features.data[:, rows[pick], cols[pick]].T.astype(float)
    expect = np.linalg.norm(problem.space.transform(z)[:, None, :] - collected[None], axis=2)
    np.testing.assert_allclose(dist[rows[pick], cols[pick]], expect.min(axis=1), rtol=1e-9,
                               atol=1e-9)
    # Cells the path crosses collected their own features: distance 0.
    r, c = problem.features.cell_index(xy[:, 0], xy[:, 1])
    assert np.allclose(dist[r, c], 0.0)
    np.testing.assert_allclose(np.nanmin(dist), 0.0, atol=1e-12)
    assert np.nanmax(dist) == pytest.approx(
        farthest_first(problem.space.transform(problem.features.valid_values()), collected).max())


def test_feature_distance_map_decimates_big_rasters(problem, paths):
    dist, transform = plot.feature_distance_map(problem.features, problem.space,
                                                paths["zigzag"], max_cells=2_000)
    assert dist.shape == (34, 34)  # stride 3 on 100 x 100
    assert transform.a == pytest.approx(3 * problem.features.transform.a)


def test_feature_distance_off_the_raster(problem, tmp_path):
    far = np.array([[0.0, 0.0], [10.0, 10.0]])
    with pytest.raises(FeatureError, match="no sample along the path"):
        plot.plot_feature_distance(problem, far, tmp_path / "fd.png")


def test_feature_distance_figure(problem, paths, tmp_path):
    out = plot.plot_feature_distance(problem, paths["zigzag"], tmp_path / "fd.png", title="zz")
    img = check_png(out)
    assert img.shape[1] > img.shape[0]  # map and histogram side by side
    out2 = plot.plot_feature_distance((problem.features, problem.space), paths["zigzag"],
                                      tmp_path / "fd2.png")
    check_png(out2)


def test_feature_distance_grid(problem, paths, tmp_path):
    out = plot.plot_feature_distance_grid(problem, paths, tmp_path / "grid.png")
    check_png(out, min_px=600)


def test_tsne(problem, paths, tmp_path):
    feats = {n: plot.path_features_w(problem.features, problem.space, xy)
             for n, xy in paths.items()}
    pool_xy, pool_lab, emb = plot.tsne_embedding(problem.space, feats, n_pool=300,
                                                 max_path_points=50)
    assert pool_xy.shape == (300, 2) and pool_lab.shape == (300,)
    assert set(emb) == set(paths)
    for n, (xy, lab) in emb.items():
        assert xy.shape == (min(len(feats[n]), 50), 2) and lab.shape == (len(xy),)
    out = plot.plot_tsne(problem.space, feats, tmp_path / "tsne.png", n_pool=300,
                         max_path_points=50)
    check_png(out)


def test_budget_sweep_figure(tmp_path):
    stats = {"rrt": {"m_k": [(20.0, 1.0), (15.0, 0.5), (12.0, 0.2)],
                     "m_c": [(0.6, 0.1), (0.8, 0.05), (1.0, 0.0)]},
             "L_B": {"m_k": [(25.0, 2.0), None, None], "m_c": [(0.4, 0.1), None, None]}}
    out = plot.plot_budget_sweep([1000, 2500, 5000], stats, tmp_path / "sweep.png")
    check_png(out)


def test_profile(problem, paths, tmp_path):
    from auvmission.mission.model import Mission
    from auvmission.planners.plan import SurveyPlan
    from auvmission.predive.validate import validate

    plan = SurveyPlan(waypoints=paths["random transect"], crs=problem.bathymetry.crs,
                      vehicle="sparus2")
    m = Mission.from_plan(plan, problem.vehicle, problem.bathymetry)
    report = validate(m, problem.bathymetry, problem.vehicle)
    check_png(plot.plot_profile(report, tmp_path / "profile.png"))


def test_legend_names_only_the_zones_and_area_in_the_frame(problem, paths, tmp_path, monkeypatch):
    from shapely.geometry import box

    from auvmission.motion.field import FieldGeometry, Zone

    legends = []

    def keep(fig, path, overwrite):
        legends.append([t.get_text() for ax in fig.axes if ax.get_legend()
                        for t in ax.get_legend().get_texts()])
        plot._plt().close(fig)
        return path

    monkeypatch.setattr(plot, "_save", keep)
    x0, y0, x1, y1 = problem.bathymetry.bounds
    near = Zone("near", box(x0 + 50, y0 + 50, x0 + 120, y0 + 120))
    far = Zone("far", box(x1 - 120, y1 - 120, x1 - 50, y1 - 50))
    area = box(x0 + 10, y0 + 10, x1 - 10, y1 - 10)
    corner = (x0, x0 + 200, y0, y0 + 200)      # shows the near zone and the area's corner
    middle = (x0 + 250, x0 + 300, y0 + 250, y0 + 300)  # inside the area, no zone
    for zones, view in (((far,), corner), ((near, far), corner), ((near,), middle)):
        field = FieldGeometry(crs=problem.bathymetry.crs, area=area, zones=zones, buffer_m=5.0)
        plot.plot_paths(problem.bathymetry, {}, tmp_path / "m.png", field=field, view=view)
    far_only, both, inside = legends
    assert "no-go zone" not in far_only and "operating area" in far_only
    assert not any(t.startswith("zone buffer") for t in far_only)
    assert "no-go zone" in both and any(t.startswith("zone buffer") for t in both)
    assert "no-go zone" not in inside and "operating area" not in inside
