import json

import numpy as np
import pytest
import rasterio
from affine import Affine
from rasterio.warp import Resampling, calculate_default_transform, reproject

from auvmission.terrain.bathymetry import Bathymetry
from auvmission.core.errors import BathymetryError, InputError


def _write(path, arr, transform, crs="EPSG:32619", nodata=None):
    with rasterio.open(path, "w", driver="GTiff", width=arr.shape[1], height=arr.shape[0],
                       count=1, dtype="float32", crs=crs, transform=transform,
                       nodata=nodata) as dst:
        dst.write(arr.astype(np.float32), 1)
    return path


T = Affine(5.0, 0, 358000.0, 0, -5.0, 4680000.0)


def test_real_crop_reads_as_elevations(crop_path):
    b = Bathymetry.open(crop_path)
    assert b.shape == (200, 200)
    assert b.values == "elevation" and "negative" in b.values_reason
    assert b.crs.to_epsg() == 32619
    lo, hi = b.depth_range()
    assert 5 < lo < hi < 31
    assert b.valid.all()
    assert len(b.sha256) == 64
    with rasterio.open(crop_path) as src:
        z = src.read(1)
    assert np.allclose(b.depth, -z)


def test_depth_at_is_exact_at_centres_and_bilinear_between(tmp_path):
    arr = np.arange(20, dtype=float).reshape(4, 5) + 10
    b = Bathymetry.from_array(arr, T, "EPSG:32619")
    r, c = np.meshgrid(np.arange(4), np.arange(5), indexing="ij")
    x, y = b.rc_to_xy(r.ravel(), c.ravel())
    assert np.allclose(b.depth_at(x, y), arr.ravel())
    # midway between four centres: their mean
    x, y = b.rc_to_xy(1.5, 2.5)
    assert b.depth_at(x, y) == pytest.approx(arr[1:3, 2:4].mean())
    # outside the grid of centres: NaN
    x, y = b.rc_to_xy(-0.6, 0)
    assert np.isnan(b.depth_at(x, y))


def test_invalid_neighbour_poisons_only_its_own_interpolation():
    arr = np.full((5, 5), 20.0)
    arr[2, 2] = np.nan
    b = Bathymetry.from_array(arr, T, "EPSG:32619")
    x, y = b.rc_to_xy(np.array([2.0, 1.5, 0.0, 1.0]), np.array([1.0, 1.5, 0.0, 2.0]))
    d = b.depth_at(x, y)
    assert d[0] == 20 and np.isnan(d[1]) and d[2] == 20 and d[3] == 20


def test_land_and_nodata_are_invalid(tmp_path):
    arr = np.full((6, 6), -20.0)
    arr[0, 0] = 3.0  # land
    arr[1, 1] = -9999
    arr[2, 2] = np.inf
    p = _write(tmp_path / "b.tif", arr, T, nodata=-9999)
    b = Bathymetry.open(p)
    assert not b.valid[0, 0] and not b.valid[1, 1] and not b.valid[2, 2]
    assert b.valid.sum() == 33


def test_values_auto_depth_and_forced(tmp_path):
    p = _write(tmp_path / "d.tif", np.full((5, 5), 12.0), T)
    b = Bathymetry.open(p)
    assert b.values == "depth" and b.depth_range() == (12.0, 12.0)
    with pytest.raises(BathymetryError, match="--values"):
        Bathymetry.open(p, values="elevation")  # all land when read as elevations


def test_nan_without_nodata_is_treated_as_nodata(tmp_path):
    arr = np.full((5, 5), -15.0)
    arr[2, 3] = np.nan
    b = Bathymetry.open(_write(tmp_path / "n.tif", arr, T))
    assert not b.valid[2, 3] and b.valid.sum() == 24
    assert any("NaN" in n for n in b.notes)


def test_south_up_grid_is_flipped(tmp_path):
    arr = np.arange(30, dtype=float).reshape(5, 6) + 10
    south_up = Affine(5.0, 0, 358000.0, 0, 5.0, 4680000.0 - 25)
    b = Bathymetry.open(_write(tmp_path / "s.tif", arr, south_up), values="depth")
    assert b.transform.e < 0
    assert np.allclose(b.depth, arr[::-1])
    assert b.bounds == pytest.approx((358000.0, 4679975.0, 358030.0, 4680000.0))


def test_rotated_grid_is_refused(tmp_path):
    rot = Affine(5.0, 0.5, 358000.0, 0.5, -5.0, 4680000.0)
    with pytest.raises(BathymetryError, match="rotated"):
        Bathymetry.open(_write(tmp_path / "r.tif", np.full((5, 5), -10.0), rot))


def test_geographic_raster_is_reprojected_to_utm(tmp_path, crop_path):
    with rasterio.open(crop_path) as src:
        t, w, h = calculate_default_transform(src.crs, "EPSG:4326", src.width, src.height,
                                              *src.bounds)
        out = np.full((h, w), -9999, dtype=np.float32)
        reproject(rasterio.band(src, 1), out, dst_transform=t, dst_crs="EPSG:4326",
                  resampling=Resampling.bilinear, dst_nodata=-9999)
    p = _write(tmp_path / "geo.tif", out, t, crs="EPSG:4326", nodata=-9999)
    b = Bathymetry.open(p)
    assert b.crs.to_epsg() == 32619
    assert 4.0 < b.cell_size < 6.5
    ref = Bathymetry.open(crop_path)
    # depths at the same place agree after two bilinear resamplings
    x, y = ref.rc_to_xy(np.arange(40, 160, 7), np.arange(40, 160, 7))
    err = np.abs(b.depth_at(x, y) - ref.depth_at(x, y))
    assert np.isfinite(err).all()
    assert np.median(err) < 0.15 and err.max() < 1.5  # rough rock: two resamplings
    assert any("reprojected" in n for n in b.notes)


def test_no_crs_needs_one(tmp_path):
    p = _write(tmp_path / "nocrs.tif", np.full((5, 5), -10.0), T, crs=None)
    with pytest.raises(BathymetryError, match="--crs"):
        Bathymetry.open(p)
    assert Bathymetry.open(p, crs="EPSG:32619").crs.to_epsg() == 32619


def test_no_geotransform_is_refused_even_with_a_crs(tmp_path):
    import rasterio

    p = tmp_path / "bare.tif"
    with rasterio.open(p, "w", driver="GTiff", width=5, height=5, count=1,
                       dtype="float32") as dst:
        dst.write(np.full((1, 5, 5), -10.0, dtype=np.float32))
    with pytest.raises(BathymetryError, match="no geotransform"):
        Bathymetry.open(p, crs="EPSG:32619")


def test_bad_files(tmp_path):
    with pytest.raises(BathymetryError, match="no such file"):
        Bathymetry.open(tmp_path / "missing.tif")
    txt = tmp_path / "x.tif"
    txt.write_text("not a raster")
    with pytest.raises(BathymetryError, match="not a raster"):
        Bathymetry.open(txt)
    with pytest.raises(BathymetryError, match="3 x 3"):
        Bathymetry.open(_write(tmp_path / "tiny.tif", np.full((2, 5), -10.0), T))
    with pytest.raises(BathymetryError, match="nodata"):
        Bathymetry.open(_write(tmp_path / "nd.tif", np.full((5, 5), -9999.0), T, nodata=-9999))


def test_area_bbox_lonlat_and_polygon(crop_path):
    full = Bathymetry.open(crop_path)
    x0, y0, x1, y1 = full.bounds
    b = Bathymetry.open(crop_path, area=(x0 + 100, y0 + 100, x0 + 300, y0 + 250))
    assert b.shape[1] in range(40, 43) and b.shape[0] in range(30, 33)
    assert np.allclose(b.depth_at(*b.rc_to_xy(5, 5)), full.depth_at(*b.rc_to_xy(5, 5)))
    lon, lat = full.xy_to_lonlat(np.array([x0 + 200, x0 + 600]), np.array([y0 + 200, y0 + 600]))
    b2 = Bathymetry.open(crop_path, area=f"lonlat:{lon[0]},{lat[0]},{lon[1]},{lat[1]}")
    assert 75 <= b2.shape[0] <= 85 and 75 <= b2.shape[1] <= 85
    # A triangle: cells outside it are invalid, about half the box.
    tri = {"type": "Polygon", "coordinates": [[[lon[0], lat[0]], [lon[1], lat[0]],
                                                [lon[1], lat[1]], [lon[0], lat[0]]]]}
    b3 = Bathymetry.open(crop_path, area=tri)
    assert 0.4 < b3.valid_fraction < 0.65


def test_area_polygon_file_and_no_overlap(tmp_path, crop_path):
    p = tmp_path / "aoi.geojson"
    p.write_text(json.dumps({"type": "FeatureCollection", "features": [{"type": "Feature",
        "properties": {}, "geometry": {"type": "Polygon", "coordinates": [[[10, 10], [11, 10],
        [11, 11], [10, 10]]]}}]}))
    with pytest.raises(InputError, match="does not overlap"):
        Bathymetry.open(crop_path, area=str(p))


def test_sample_segment_spacing_and_ends(crop_path):
    b = Bathymetry.open(crop_path)
    x0, y0, x1, y1 = b.bounds
    p0, p1 = (x0 + 50, y0 + 50), (x0 + 350, y0 + 450)
    xy, s, d = b.sample_segment(p0, p1)
    assert np.allclose(xy[0], p0) and np.allclose(xy[-1], p1)
    assert s[-1] == pytest.approx(500.0)
    assert np.diff(s).max() <= b.cell_size + 1e-9
    assert np.isfinite(d).all()


def test_save_roundtrip(tmp_path, crop_path):
    b = Bathymetry.open(crop_path)
    out = b.save(tmp_path / "o.tif")
    c = Bathymetry.open(out)
    assert np.allclose(c.depth, b.depth, atol=1e-4)
    from auvmission.core.errors import OutputExistsError

    with pytest.raises(OutputExistsError):
        b.save(out)
