"""How a raster's numbers are read (depths or elevations): the metadata first, then the signs
and magnitudes of the values, and a clear refusal when the evidence is weak or contradictory."""

from __future__ import annotations

import numpy as np
import pytest
import rasterio
from affine import Affine
from click.testing import CliRunner

from auvmission.terrain.bathymetry import Bathymetry, ValueStats, decide_values
from auvmission.cli.main import cli
from auvmission.core.errors import BathymetryError
from auvmission.terrain.features.geometric import write_geometric_tiled
from auvmission.pipeline import build_problem
from auvmission.planners import Termination, get_planner

#: A 0.001-degree lon/lat grid off a mountainous coast (about 110 x 80 m cells at 43 N).
LONLAT = Affine(0.001, 0, -70.20, 0, -0.001, 43.10)
UTM = Affine(5.0, 0, 358000.0, 0, -5.0, 4680000.0)


def _write(path, arr, transform=UTM, crs="EPSG:32619", description=None, tags=None,
           band_tags=None, nodata=-9999.0):
    with rasterio.open(path, "w", driver="GTiff", width=arr.shape[1], height=arr.shape[0],
                       count=1, dtype="float32", crs=crs, transform=transform,
                       nodata=nodata) as dst:
        dst.write(np.asarray(arr, dtype=np.float32), 1)
        if description:
            dst.set_band_description(1, description)
        if tags:
            dst.update_tags(**tags)
        if band_tags:
            dst.update_tags(1, **band_tags)
    return path


def topo_bathy(rows=80, cols=100, land_share=0.6, seed=0):
    """Elevations of a coast: land (positive, rising to about 2000 m) over the western
    ``land_share`` of the grid, the sea floor (negative, falling to about -400 m) east of it."""
    rng = np.random.default_rng(seed)
    x = np.linspace(0.0, 1.0, cols)[None, :].repeat(rows, 0)
    coast = land_share
    up = np.clip((coast - x) / coast, 0.0, None)
    down = np.clip((x - coast) / (1 - coast), 0.0, None)
    z = np.where(x < coast, 2100.0 * up ** 1.5 + 1.0, -400.0 * down ** 0.8 - 1.0)
    return z + rng.normal(0, 0.2, z.shape)


def test_topo_bathy_with_60_percent_land_is_elevation(tmp_path):
    p = _write(tmp_path / "coast.tif", topo_bathy(), LONLAT, crs="EPSG:4326")
    b = Bathymetry.open(p)
    assert b.values == "elevation"
    assert "topo-bathy" in b.values_reason and "60.0 %" in b.values_reason
    lo, hi = b.depth_range()
    assert 0 < lo and hi < 420  # the sea, never the mountains read as water
    res = CliRunner().invoke(cli, ["info", str(p)])
    assert res.exit_code == 0, res.output
    assert "values           elevation" in res.output and "topo-bathy" in res.output


def test_plan_over_topo_bathy_stays_in_the_sea(tmp_path):
    z = topo_bathy(rows=60, cols=80)
    p = _write(tmp_path / "coast.tif", z, LONLAT, crs="EPSG:4326")
    problem = build_problem(p, "sparus2", 1500.0)
    res = get_planner("rrt").plan(problem, Termination(max_iterations=200), seed=0)
    d = problem.bathymetry.depth_at(res.path[:, 0], res.path[:, 1])
    assert np.isfinite(d).all() and (d > 0).all()


def test_depth_grid_with_two_percent_drying_heights_is_depth(tmp_path):
    rng = np.random.default_rng(1)
    z = rng.uniform(5.0, 40.0, (50, 50))
    dry = rng.random(z.shape) < 0.02
    z[dry] = rng.uniform(-2.5, -0.1, dry.sum())
    b = Bathymetry.open(_write(tmp_path / "d.tif", z))
    assert b.values == "depth"
    assert "drying heights" in b.values_reason
    assert not b.valid[dry].any()  # drying heights are land at chart datum: not navigable


def test_pure_elevation_grid_is_elevation(tmp_path):
    z = -np.random.default_rng(2).uniform(6.0, 30.0, (40, 40))
    b = Bathymetry.open(_write(tmp_path / "e.tif", z))
    assert b.values == "elevation" and "100.0 % of valid values are negative" in b.values_reason
    assert b.valid.all()


def _shallow_both_signs(seed=3):
    """Ambiguous numbers: 30 % of the values slightly negative (at most -3 m), the rest 0..40."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(0.5, 40.0, (50, 50))
    neg = rng.random(z.shape) < 0.3
    z[neg] = rng.uniform(-3.0, -0.1, neg.sum())
    return z, neg


@pytest.mark.parametrize("meta", [
    {"description": "Depth below chart datum (m)"},
    {"band_tags": {"positive": "down"}},
    {"tags": {"VALUES": "soundings, metres"}},
])
def test_metadata_saying_depth_decides(tmp_path, meta):
    z, neg = _shallow_both_signs()
    b = Bathymetry.open(_write(tmp_path / "m.tif", z, **meta))
    assert b.values == "depth"
    assert "depth" in b.values_reason.lower() or "positive" in b.values_reason
    assert not b.valid[neg].any() and b.valid[~neg].all()


def test_metadata_saying_elevation_decides(tmp_path):
    z, neg = _shallow_both_signs()
    b = Bathymetry.open(_write(tmp_path / "m.tif", z, band_tags={"positive": "up"}))
    assert b.values == "elevation" and "positive" in b.values_reason
    assert b.valid[neg].all() and not b.valid[~neg].any()


def test_ambiguous_values_ask_for_values(tmp_path):
    z, _ = _shallow_both_signs()
    p = _write(tmp_path / "a.tif", z)
    with pytest.raises(BathymetryError, match=r"cannot tell.*--values depth"):
        Bathymetry.open(p)
    assert Bathymetry.open(p, values="depth").values == "depth"
    res = CliRunner().invoke(cli, ["info", str(p)])
    assert res.exit_code == 2
    err = res.stderr.strip()
    assert err.startswith("error: ") and len(err.splitlines()) == 1 and "--values" in err
    assert "Traceback" not in res.output
    # the streaming feature writer refuses it the same way, before writing anything
    out = tmp_path / "f.tif"
    with pytest.raises(BathymetryError, match="--values"):
        write_geometric_tiled(p, out, progress=False)
    assert not out.exists()


def test_mostly_land_elevation_grid_is_not_read_as_depth(tmp_path):
    # 97 % land up to 800 m, 3 % sea down to -60 m: a DEM of a coast, not a depth grid
    z = np.linspace(800.0, 1.0, 100)[None, :].repeat(30, 0)
    z[:, 97:] = -60.0
    with pytest.raises(BathymetryError, match="deeper than any drying height"):
        Bathymetry.open(_write(tmp_path / "dem.tif", z))


def test_metadata_contradicted_by_the_numbers_is_refused(tmp_path):
    z = -np.random.default_rng(4).uniform(6.0, 30.0, (20, 20))  # all negative
    with pytest.raises(BathymetryError, match="metadata says depths"):
        Bathymetry.open(_write(tmp_path / "c.tif", z, description="depth"))
    z2, _ = _shallow_both_signs()
    with pytest.raises(BathymetryError, match="metadata says both"):
        Bathymetry.open(_write(tmp_path / "c2.tif", z2, description="depth",
                               band_tags={"long_name": "elevation relative to MSL"}))


def test_decide_values_rules():
    def stats(v):
        return ValueStats().add(np.asarray(v, dtype=float))

    assert decide_values(stats([1, 2, 3]), "auto")[0] == "depth"
    assert decide_values(stats([-1, -2, -3]), "auto")[0] == "elevation"
    assert decide_values(stats([-1, -2, 3]), "elevation")[0] == "elevation"
    both = stats([-300.0] * 40 + [500.0] * 60)
    assert decide_values(both, "auto")[0] == "elevation"
    with pytest.raises(BathymetryError):
        decide_values(stats([-1.0] * 40 + [30.0] * 60), "auto")
