"""Synthetic sites: deterministic, every terrain type sizeable and distinct, files round-trip."""

import numpy as np
import pytest
import rasterio
from scipy import ndimage

from auvmission.terrain.bathymetry import Bathymetry
from auvmission.core.errors import InputError, OutputExistsError
from auvmission.terrain.synthetic import CLASS_NAMES, SyntheticSite, make_site, read_habitat

SAND, REEF, SLOPE, CHANNEL, RUBBLE = range(5)


@pytest.fixture(scope="module")
def site():
    return make_site(seed=0)


def horn_slope_tri(depth, cell):
    """Inline Horn slope (degrees), downslope eastness and Wilson TRI on interior cells."""
    z = -depth
    w = {(dr, dc): z[1 + dr:z.shape[0] - 1 + dr, 1 + dc:z.shape[1] - 1 + dc]
         for dr in (-1, 0, 1) for dc in (-1, 0, 1)}
    dx = ((w[-1, 1] + 2 * w[0, 1] + w[1, 1]) - (w[-1, -1] + 2 * w[0, -1] + w[1, -1])) / (8 * cell)
    dy = ((w[1, -1] + 2 * w[1, 0] + w[1, 1]) - (w[-1, -1] + 2 * w[-1, 0] + w[-1, 1])) / (8 * cell)
    slope = np.degrees(np.arctan(np.hypot(dx, dy)))
    tri = sum(np.abs(v - w[0, 0]) for k, v in w.items() if k != (0, 0)) / 8
    grad = np.hypot(dx, dy)
    east = np.where(grad > 0, -dx / np.where(grad > 0, grad, 1), 0.0)  # downslope azimuth sine
    return slope, east, tri


def test_defaults_grid_and_depths(site):
    b = site.bathymetry
    assert isinstance(site, SyntheticSite) and isinstance(b, Bathymetry)
    assert b.shape == (200, 200) and b.cell_size == 5.0
    assert b.crs.to_epsg() == 32619
    assert b.bounds[0] == 358000.0 and b.bounds[3] == 4680000.0
    assert b.valid.all()
    assert 10.0 <= np.nanmin(b.depth) and np.nanmax(b.depth) <= 40.0
    assert site.habitat.shape == b.shape and site.habitat.dtype == np.int16
    assert set(np.unique(site.habitat).tolist()) == {0, 1, 2, 3, 4}
    assert site.class_names == CLASS_NAMES == ["sand", "reef", "slope", "channel", "rubble"]
    lon, lat = b.xy_to_lonlat(*b.rc_to_xy(100, 100))
    assert 42.1 < lat < 42.4 and -70.9 < lon < -70.5


def test_deterministic_per_seed():
    a, b, c = make_site(seed=3), make_site(seed=3), make_site(seed=4)
    np.testing.assert_array_equal(a.bathymetry.depth, b.bathymetry.depth)
    np.testing.assert_array_equal(a.habitat, b.habitat)
    assert not np.array_equal(a.bathymetry.depth, c.bathymetry.depth)


@pytest.mark.parametrize("seed", [0, 1, 2, 7, 11])
def test_every_class_is_a_sizeable_contiguous_region(seed):
    s = make_site(seed=seed)
    n = s.habitat.size
    for cls, name in enumerate(CLASS_NAMES):
        mask = s.habitat == cls
        assert mask.mean() >= 0.08, (name, mask.mean())
        lab, k = ndimage.label(mask)
        largest = np.bincount(lab.ravel())[1:].max()
        assert largest / n >= 0.08, (name, largest / n)


def test_other_sizes_keep_the_layout():
    s = make_site(rows=120, cols=90, cell_size_m=2.0, seed=5, origin=(400000.0, 4700000.0))
    assert s.habitat.shape == (120, 90) and s.bathymetry.cell_size == 2.0
    fr = s.class_fractions()
    assert min(fr.values()) >= 0.08
    with pytest.raises(InputError):
        make_site(rows=10, cols=10)


def test_terrain_types_are_distinct_in_geometric_features(site):
    slope, east, tri = horn_slope_tri(site.bathymetry.depth, site.bathymetry.cell_size)
    hab = site.habitat[1:-1, 1:-1]
    depth = site.bathymetry.depth[1:-1, 1:-1]
    med = {c: {"slope": np.median(slope[hab == c]), "tri": np.median(tri[hab == c]),
               "depth": np.median(depth[hab == c]), "east": np.mean(east[hab == c])}
           for c in range(5)}
    # Sand: flat and smooth.
    assert med[SAND]["slope"] < 0.5 and med[SAND]["tri"] < 0.05
    # Reef: the roughest by far.
    assert med[REEF]["tri"] > 2 * max(med[c]["tri"] for c in (SAND, SLOPE, CHANNEL, RUBBLE))
    # Slope: steep with a consistent (east-facing) aspect.
    assert med[SLOPE]["slope"] > 3.0 and med[SLOPE]["east"] > 0.9
    # Channel: deeper than the plain around it, walls facing both ways.
    assert med[CHANNEL]["depth"] > med[SAND]["depth"] + 5
    walls = (hab == CHANNEL) & (slope > 3.0)
    assert (east[walls] > 0.5).mean() > 0.3 and (east[walls] < -0.5).mean() > 0.3
    # Rubble: rougher than sand, smoother than reef, no consistent aspect.
    assert 5 * med[SAND]["tri"] < med[RUBBLE]["tri"] < 0.5 * med[REEF]["tri"]
    assert abs(med[RUBBLE]["east"]) < 0.3


def test_distinct_with_the_package_features(site):
    geometric = pytest.importorskip("auvmission.terrain.features.geometric")
    fr = geometric.geometric_features(site.bathymetry)
    tri = fr.data[fr.names.index("tri_m")]
    slope = fr.data[fr.names.index("slope_deg")]
    east = fr.data[fr.names.index("aspect_east")]
    ok = fr.valid
    med = {c: (np.median(tri[ok & (site.habitat == c)]), np.median(slope[ok & (site.habitat == c)]))
           for c in range(5)}
    assert med[REEF][0] == max(m[0] for m in med.values())
    assert med[SAND][0] == min(m[0] for m in med.values())
    assert med[SLOPE][1] > 3.0 and np.median(east[ok & (site.habitat == SLOPE)]) > 0.9


def test_save_and_read_back(tmp_path, site):
    bathy_path, hab_path = site.save(tmp_path, name="site0")
    assert bathy_path.name == "site0_bathy.tif" and hab_path.name == "site0_habitat.tif"
    with rasterio.open(hab_path) as src:
        assert src.dtypes[0] == "int16" and src.nodata == -1
        assert src.crs.to_epsg() == 32619
        np.testing.assert_array_equal(src.read(1), site.habitat)
        assert src.tags()["class_names"] == "sand,reef,slope,channel,rubble"
        assert src.transform == site.bathymetry.transform
    with rasterio.open(bathy_path) as src:
        elev = src.read(1)
        assert (elev < 0).all()  # elevations, negative down
    back = Bathymetry.open(bathy_path)
    assert back.values == "elevation"
    np.testing.assert_allclose(back.depth, site.bathymetry.depth, atol=1e-5)
    labels, names, transform, crs = read_habitat(hab_path)
    np.testing.assert_array_equal(labels, site.habitat)
    assert names == CLASS_NAMES
    with pytest.raises(OutputExistsError):
        site.save(tmp_path, name="site0")
    site.save(tmp_path, name="site0", overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["site0_bathy.tif", "site0_habitat.tif"]
