"""Geometric features: gdaldem parity on the real crop, known answers, NaN holes, tiled output."""

from pathlib import Path

import numpy as np
import pytest
import rasterio
from affine import Affine

from auvmission.terrain.bathymetry import Bathymetry
from auvmission.core.errors import BathymetryError, OutputExistsError
from auvmission.terrain.features.geometric import (
    NAMES, geometric_arrays, geometric_features, write_geometric_tiled,
)
from auvmission.terrain.features.raster import FeatureRaster

DATA = Path(__file__).resolve().parent.parent / "data"
CROP = DATA / "duxbury_hull_5m_200x200.tif"
T = Affine(5.0, 0, 358000.0, 0, -5.0, 4680000.0)


def _gdaldem(name):
    with rasterio.open(DATA / f"duxbury_200x200_{name}.tif") as src:
        a = src.read(1).astype(np.float64)
        nod = src.nodata
    a[a == nod] = np.nan
    return a


@pytest.fixture(scope="module")
def crop_features():
    return geometric_features(Bathymetry.open(CROP))


def _azimuth(fr_data):
    return np.degrees(np.arctan2(fr_data[3], fr_data[2])) % 360.0


def _circ(a, b):
    return np.abs((a - b + 180.0) % 360.0 - 180.0)


# ---------------------------------------------------------------------- gdaldem parity
def test_band_names_kind_and_tags(crop_features):
    fr = crop_features
    assert fr.names == NAMES == ["depth_m", "slope_deg", "aspect_north", "aspect_east", "tri_m"]
    assert fr.kind == "geometric" and fr.data.dtype == np.float32
    assert len(fr.tags["source_sha256"]) == 64


def test_valid_set_equals_gdaldem(crop_features):
    valid = crop_features.valid
    for name in ("slope_horn_deg", "tri_wilson"):
        assert np.array_equal(np.isfinite(_gdaldem(name)), valid), name
    # no band is finite where another is not
    assert np.array_equal(np.isfinite(crop_features.data).any(axis=0), valid)
    assert valid.sum() == 198 * 198


def test_slope_matches_gdaldem_horn(crop_features):
    ref = _gdaldem("slope_horn_deg")
    ok = np.isfinite(ref)
    assert np.max(np.abs(crop_features.data[1][ok] - ref[ok])) < 1e-3
    assert ref[ok].max() > 20  # the crop has real relief, so the check means something


def test_tri_matches_gdaldem_wilson(crop_features):
    ref = _gdaldem("tri_wilson")
    ok = np.isfinite(ref)
    assert np.max(np.abs(crop_features.data[4][ok] - ref[ok])) < 1e-4


def test_aspect_matches_gdaldem_on_sloping_cells(crop_features):
    ref = _gdaldem("aspect_horn")
    steep = crop_features.valid & (crop_features.data[1] > 0.5)
    assert steep.sum() > 10_000
    assert np.max(_circ(_azimuth(crop_features.data)[steep], ref[steep])) < 0.01
    # northness / eastness are a unit vector wherever the window is not flat
    n, e = crop_features.data[2], crop_features.data[3]
    nonflat = crop_features.valid & (crop_features.data[1] > 0)
    assert np.allclose(n[nonflat] ** 2 + e[nonflat] ** 2, 1.0, atol=1e-5)


def test_flat_windows_follow_the_exact_horn_sums(crop_features):
    # Flat = both Horn sums exactly zero (float64 is exact on float32 data); gdaldem flags the
    # same rule (-9999), only its float32 sums round a few near-flat windows differently.
    z = Bathymetry.open(CROP).depth
    s = z[:-2] + 2 * z[1:-1] + z[2:]
    dx = s[:, :-2] - s[:, 2:]
    s = z[:, :-2] + 2 * z[:, 1:-1] + z[:, 2:]
    dy = s[2:] - s[:-2]
    flat = np.zeros(z.shape, bool)
    flat[1:-1, 1:-1] = (dx == 0) & (dy == 0)
    assert flat.any()
    d = crop_features.data
    assert np.array_equal(d[1] == 0, flat)
    assert np.all(d[2][flat] == 0) and np.all(d[3][flat] == 0)
    gd = np.isnan(_gdaldem("aspect_horn")) & crop_features.valid
    assert np.all(_gdaldem("slope_horn_deg")[gd] < 1e-4)
    assert np.all(d[1][gd] < 1e-4)


def test_depth_band_is_the_depth(crop_features):
    b = Bathymetry.open(CROP)
    v = crop_features.valid
    assert np.array_equal(crop_features.data[0][v], b.depth[v].astype(np.float32))


# ---------------------------------------------------------------------- known answers
@pytest.mark.parametrize("slope_deg", [1.0, 10.0, 35.0])
@pytest.mark.parametrize("cell_m", [1.0, 5.0])
def test_plane_deepening_to_the_east_dips_east(slope_deg, cell_m):
    rows, cols = 12, 15
    x = np.arange(cols) * cell_m
    depth = 20.0 + np.tan(np.radians(slope_deg)) * np.broadcast_to(x, (rows, cols))
    out = geometric_arrays(depth, cell_m, cell_m)
    inner = (slice(None), slice(1, -1), slice(1, -1))
    d, s, n, e, tri = out[inner]
    assert np.allclose(s, slope_deg, atol=1e-4)
    assert np.allclose(e, 1.0, atol=1e-6) and np.allclose(n, 0.0, atol=1e-6)
    # TRI of a plane: the 8 neighbours differ by 0, 0, and 6 x (tan * cell)
    assert np.allclose(tri, 0.75 * np.tan(np.radians(slope_deg)) * cell_m, rtol=1e-5)
    assert np.allclose(d, depth[1:-1, 1:-1])


@pytest.mark.parametrize("azimuth", [0.0, 45.0, 90.0, 135.0, 200.0, 300.0])
def test_plane_aspect_is_the_downslope_azimuth(azimuth):
    rows = cols = 9
    r, c = np.mgrid[0:rows, 0:cols].astype(float)
    east, north = c * 2.0, -r * 2.0  # 2 m cells, row index grows southwards
    az = np.radians(azimuth)
    # depth grows (seafloor goes down) towards the azimuth
    depth = 50.0 + 0.1 * (east * np.sin(az) + north * np.cos(az))
    out = geometric_arrays(depth, 2.0, 2.0)[:, 1:-1, 1:-1]
    got = np.degrees(np.arctan2(out[3], out[2])) % 360
    assert np.all(_circ(got, azimuth) < 1e-3)
    assert np.allclose(out[1], np.degrees(np.arctan(0.1)), atol=1e-4)


def test_flat_seafloor_has_zero_slope_aspect_and_tri():
    out = geometric_arrays(np.full((6, 7), 12.5), 5.0, 5.0)[:, 1:-1, 1:-1]
    assert np.all(out[0] == 12.5)
    assert np.all(out[1:] == 0.0)


def test_non_square_cells_scale_each_axis():
    rows, cols = 8, 8
    r, c = np.mgrid[0:rows, 0:cols].astype(float)
    depth = 10 + 0.2 * (c * 4.0) + 0.1 * (r * 2.0)  # 4 m wide, 2 m tall cells
    s = geometric_arrays(depth, 4.0, 2.0)[1, 1:-1, 1:-1]
    assert np.allclose(s, np.degrees(np.arctan(np.hypot(0.2, 0.1))), atol=1e-4)


# ---------------------------------------------------------------------- invalid cells
def test_nan_hole_invalidates_every_window_that_touches_it():
    rng = np.random.default_rng(3)
    depth = 30 + rng.normal(0, 0.5, (20, 25))
    depth[7, 9] = np.nan
    depth[15:17, 3:6] = np.nan
    out = geometric_arrays(depth, 5.0, 5.0)
    bad = ~np.isfinite(depth)
    touched = np.zeros_like(bad)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            touched |= np.roll(np.roll(bad, dr, 0), dc, 1)
    touched[0, :] = touched[-1, :] = touched[:, 0] = touched[:, -1] = True
    for band in out:
        assert np.array_equal(np.isnan(band), touched)
    # cells away from the hole are unaffected by it
    ref = geometric_arrays(np.where(bad, 30.0, depth), 5.0, 5.0)
    assert np.array_equal(out[:, ~touched], ref[:, ~touched])


def test_nan_centre_alone_invalidates_the_cell():
    depth = np.full((5, 5), 10.0) + np.arange(5)[None, :]
    depth[2, 2] = np.nan
    out = geometric_arrays(depth, 1.0, 1.0)
    assert np.isnan(out[:, 2, 2]).all()  # Horn sums skip the centre; the cell is still invalid


def test_tiny_grids():
    out = geometric_arrays(np.full((3, 3), 5.0), 1.0, 1.0)
    assert out.shape == (5, 3, 3) and np.isfinite(out[:, 1, 1]).all()
    assert np.isnan(geometric_arrays(np.full((2, 9), 5.0), 1.0, 1.0)).all()


def test_result_does_not_depend_on_threads_or_strips(monkeypatch):
    import auvmission.terrain.features.geometric as g

    rng = np.random.default_rng(0)
    depth = 40 + np.cumsum(rng.normal(0, 0.3, (90, 70)), axis=0)
    depth[rng.random(depth.shape) < 0.01] = np.nan
    ref = geometric_arrays(depth, 3.0, 3.0, threads=1)
    monkeypatch.setattr(g, "_STRIP_CELLS", 70 * 9)
    assert np.array_equal(geometric_arrays(depth, 3.0, 3.0, threads=2), ref, equal_nan=True)


# ---------------------------------------------------------------------- tiled output
def _write(path, arr, transform=T, crs="EPSG:32619", nodata=None):
    with rasterio.open(path, "w", driver="GTiff", width=arr.shape[1], height=arr.shape[0],
                       count=1, dtype="float32", crs=crs, transform=transform,
                       nodata=nodata) as dst:
        dst.write(arr.astype(np.float32), 1)
    return path


def test_tiled_equals_in_memory_on_the_crop(tmp_path):
    out = tmp_path / "f.tif"
    info = write_geometric_tiled(CROP, out, tile=64, progress=False)
    assert info["streamed"] and info["values"] == "elevation"
    got = FeatureRaster.load(out)
    ref = geometric_features(Bathymetry.open(CROP))
    assert np.array_equal(got.data, ref.data, equal_nan=True)
    assert got.names == NAMES and got.kind == "geometric"
    assert got.tags["source_sha256"] == ref.tags["source_sha256"]
    assert got.transform == ref.transform and got.crs == ref.crs
    assert info["valid_cells"] == int(ref.valid.sum())
    with rasterio.open(out) as src:
        assert src.profile["tiled"] and src.compression.name.lower() == "deflate"
        assert src.descriptions == tuple(NAMES)


def test_tiled_equals_in_memory_with_holes_land_and_nodata(tmp_path):
    rng = np.random.default_rng(7)
    z = -(25 + np.cumsum(rng.normal(0, 0.2, (150, 130)), axis=1))  # elevations
    z[40:45, 60:66] = -9999.0         # nodata block across a tile edge (tile = 64)
    z[100, 10] = np.nan              # a NaN cell besides the nodata value
    z[:5, :8] = 3.0                   # land: not navigable, so no features around it
    src = _write(tmp_path / "z.tif", z, nodata=-9999.0)
    out = tmp_path / "f.tif"
    write_geometric_tiled(src, out, tile=64, progress=False)
    ref = geometric_features(Bathymetry.open(src))
    got = FeatureRaster.load(out)
    assert np.array_equal(got.data, ref.data, equal_nan=True)
    assert not got.valid[41, 61] and not got.valid[100, 10] and not got.valid[2, 2]


def test_tiled_depths_file_and_explicit_values(tmp_path):
    rng = np.random.default_rng(1)
    z = 12 + rng.random((70, 90)) * 3  # positive down
    src = _write(tmp_path / "d.tif", z)
    out = tmp_path / "f.tif"
    info = write_geometric_tiled(src, out, values="depth", tile=32, progress=False)
    assert info["values"] == "depth"
    ref = geometric_features(Bathymetry.open(src, values="depth"))
    assert np.array_equal(FeatureRaster.load(out).data, ref.data, equal_nan=True)


def test_tiled_refuses_existing_output_and_keeps_it(tmp_path):
    out = tmp_path / "f.tif"
    out.write_bytes(b"keep me")
    with pytest.raises(OutputExistsError):
        write_geometric_tiled(CROP, out, tile=64, progress=False)
    assert out.read_bytes() == b"keep me"
    write_geometric_tiled(CROP, out, tile=64, progress=False, overwrite=True)
    assert FeatureRaster.load(out).n_features == 5


def test_tiled_failure_leaves_nothing_behind(tmp_path):
    src = _write(tmp_path / "land.tif", np.full((20, 20), 5.0))  # all above sea level as depths
    out = tmp_path / "f.tif"
    with pytest.raises(BathymetryError, match="below sea level"):
        write_geometric_tiled(src, out, values="elevation", tile=16, progress=False)
    assert list(tmp_path.iterdir()) == [src]


def test_tiled_geographic_raster_falls_back_to_whole_load(tmp_path):
    lon0, lat0, d = -70.7, 42.24, 0.0001
    rng = np.random.default_rng(2)
    z = -(20 + rng.random((40, 50)))
    src = _write(tmp_path / "g.tif", z, transform=Affine(d, 0, lon0, 0, -d, lat0), crs="EPSG:4326")
    out = tmp_path / "f.tif"
    info = write_geometric_tiled(src, out, tile=16, progress=False)
    assert not info["streamed"] and info["crs"] == "EPSG:32619"
    ref = geometric_features(Bathymetry.open(src))
    assert np.array_equal(FeatureRaster.load(out).data, ref.data, equal_nan=True)


def test_tiled_all_nodata_is_refused(tmp_path):
    src = _write(tmp_path / "empty.tif", np.full((40, 40), -9999.0), nodata=-9999.0)
    with pytest.raises(BathymetryError, match="nodata"):
        write_geometric_tiled(src, tmp_path / "f.tif", tile=16, progress=False)
    assert not (tmp_path / "f.tif").exists()


def test_tiled_uncompressed_output_is_identical(tmp_path):
    a, b = tmp_path / "a.tif", tmp_path / "b.tif"
    write_geometric_tiled(CROP, a, tile=64, progress=False)
    write_geometric_tiled(CROP, b, tile=100, progress=False, compress=None)
    assert np.array_equal(FeatureRaster.load(a).data, FeatureRaster.load(b).data, equal_nan=True)


# ---------------------------------------------------------------------- compression and layout
def _bits(a):
    return np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)


def _relief(shape, seed=4):
    """Elevations (negative down) with some relief, a nodata block and a NaN cell."""
    rng = np.random.default_rng(seed)
    z = -(30 + np.cumsum(rng.normal(0, 0.3, shape), axis=0)
          + np.cumsum(rng.normal(0, 0.3, shape), axis=1))
    z[100:110, 300:320] = -9999.0
    z[5, 7] = np.nan
    return z


def test_default_output_is_compressed_readable_and_identical_to_uncompressed(tmp_path):
    # 600 x 700 cells, 256-cell tiles: several tiles (pipelined), 512 x 512 blocks across them
    src = _write(tmp_path / "z.tif", _relief((600, 700)), nodata=-9999.0)
    a, b = tmp_path / "deflate.tif", tmp_path / "none.tif"
    info_a = write_geometric_tiled(src, a, tile=256, progress=False)
    info_b = write_geometric_tiled(src, b, tile=256, progress=False, compress=None)
    assert info_a["valid_cells"] == info_b["valid_cells"] > 0
    with rasterio.open(a) as fa, rasterio.open(b) as fb:
        assert fa.compression is not None and fa.compression.name.lower() == "deflate"
        assert fa.profile["compress"].lower() == "deflate"
        assert fb.compression is None and "compress" not in fb.profile
        for f in (fa, fb):
            assert f.count == len(NAMES) and f.dtypes == ("float32",) * len(NAMES)
            assert f.descriptions == tuple(NAMES) and np.isnan(f.nodata)
            assert f.profile["tiled"] and f.block_shapes[0] == (512, 512)
            assert f.interleaving.name.lower() == "band"
        assert fa.crs == fb.crs and fa.transform == fb.transform
        assert fa.tags() == fb.tags() and fa.tags()["kind"] == "geometric"
        da, db = fa.read(), fb.read()
    assert np.array_equal(_bits(da), _bits(db))  # lossless: bit for bit
    ref = geometric_features(Bathymetry.open(src))
    assert np.array_equal(_bits(da), _bits(ref.data))


def test_tiled_int16_elevations_with_nodata_read_as_in_memory(tmp_path):
    # integer elevations and an integer nodata value: the streamed read (cast to float64,
    # negated, nodata and land masked) gives exactly Bathymetry.open's depths
    z = np.round(_relief((90, 80), seed=5)).clip(-32767, 5)
    z[10:14, 20:30] = -32768
    z[:3, :3] = 2  # land
    path = tmp_path / "z16.tif"
    with rasterio.open(path, "w", driver="GTiff", width=80, height=90, count=1, dtype="int16",
                       crs="EPSG:32619", transform=T, nodata=-32768) as dst:
        dst.write(z.astype(np.int16), 1)
    out = tmp_path / "f.tif"
    write_geometric_tiled(path, out, tile=32, progress=False)
    ref = geometric_features(Bathymetry.open(path))
    assert np.array_equal(_bits(FeatureRaster.load(out).data), _bits(ref.data))
    assert not ref.valid[11, 25]


@pytest.mark.parametrize("compress", ["zstd", "lzw", "none", None])
def test_other_compressions_are_lossless(tmp_path, compress):
    out = tmp_path / "f.tif"
    write_geometric_tiled(CROP, out, tile=64, progress=False, compress=compress)
    with rasterio.open(out) as src:
        want = None if compress in (None, "none") else compress
        got = src.compression.name.lower() if src.compression else None
        assert got == want
    ref = geometric_features(Bathymetry.open(CROP))
    assert np.array_equal(_bits(FeatureRaster.load(out).data), _bits(ref.data))


def test_unknown_compression_is_refused_before_writing(tmp_path):
    from auvmission.core.errors import FeatureError

    with pytest.raises(FeatureError, match="compression"):
        write_geometric_tiled(CROP, tmp_path / "f.tif", progress=False, compress="jpeg")
    assert not (tmp_path / "f.tif").exists()


def test_save_writes_the_same_layout_and_values(tmp_path, crop_features):
    a, b = tmp_path / "a.tif", tmp_path / "b.tif"
    crop_features.save(a)
    crop_features.save(b, compress=None)
    with rasterio.open(a) as fa, rasterio.open(b) as fb:
        assert fa.compression.name.lower() == "deflate" and fb.compression is None
        assert fa.interleaving.name.lower() == "band" and fa.profile["tiled"]
        assert fa.descriptions == tuple(NAMES) and fa.tags() == fb.tags()
    assert np.array_equal(_bits(FeatureRaster.load(a).data), _bits(crop_features.data))
    assert np.array_equal(_bits(FeatureRaster.load(b).data), _bits(crop_features.data))


# ---------------------------------------------------------------------- compiled passes
def _force(monkeypatch, compiled_on: bool):
    """Run the compiled passes on every grid (or none), whatever its size."""
    from auvmission.terrain.features import compiled

    if compiled_on:
        monkeypatch.setattr(compiled, "MIN_CELLS", 0)
    else:
        monkeypatch.setattr(compiled, "AVAILABLE", False)


def _awkward_depths(dtype):
    """Depths with holes, infinities, flat patches, huge and tiny values (float32-exact)."""
    rng = np.random.default_rng(11)
    z = 40 + np.cumsum(rng.normal(0, 0.4, (97, 83)), axis=1)
    z[rng.random(z.shape) < 0.03] = np.nan
    z[20:26, 30:37] = 12.5          # exactly flat: slope 0, aspect 0
    z[5, 5], z[9, 60] = np.inf, -np.inf
    z[50, 50] = 3.0e38              # overflows float32 in the Horn sums
    z[60, 20] = 1e-30
    return z.astype(dtype)


needs_numba = pytest.mark.skipif(
    not __import__("auvmission.terrain.features.compiled", fromlist=["x"]).AVAILABLE,
    reason="numba is not installed")


@needs_numba
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_compiled_bands_equal_numpy_bit_for_bit(monkeypatch, dtype):
    grids = [_awkward_depths(dtype), Bathymetry.open(CROP).depth.astype(dtype),
             _awkward_depths(dtype)[3:-2, 4:-1:1],          # a view, not C-contiguous
             np.full((3, 3), 7.0, dtype=dtype)]
    for z in grids:
        with monkeypatch.context() as m:
            _force(m, True)
            fast = geometric_arrays(z, 5.0, 4.0)
        with monkeypatch.context() as m:
            _force(m, False)
            slow = geometric_arrays(z, 5.0, 4.0)
        assert np.array_equal(np.isnan(fast), np.isnan(slow))
        keep = ~np.isnan(slow)
        assert np.array_equal(_bits(fast)[keep], _bits(slow)[keep])  # infinities included


@needs_numba
def test_compiled_streaming_equals_numpy_streaming(tmp_path, monkeypatch):
    # the read (nodata, land, negation), the values scan and the tiles, compiled and not
    z = _relief((150, 130), seed=9)
    z[:4, :6] = 2.0                     # land
    z[10, 10:14] = 0.0                  # the waterline: not a depth
    z[70, 70] = np.inf
    src = _write(tmp_path / "z.tif", z, nodata=-9999.0)
    nan_only = _write(tmp_path / "n.tif", z)  # no nodata value: NaN cells flagged in the notes
    for path in (src, nan_only):
        infos, data = [], []
        for on in (True, False):
            with monkeypatch.context() as m:
                _force(m, on)
                out = tmp_path / f"{path.stem}_{on}.tif"
                infos.append(write_geometric_tiled(path, out, tile=48, progress=False))
                data.append(FeatureRaster.load(out).data)
        assert infos[0] == {**infos[1], "path": infos[0]["path"]}
        assert np.array_equal(_bits(data[0]), _bits(data[1]))
        ref = geometric_features(Bathymetry.open(path))
        assert np.array_equal(_bits(data[0]), _bits(ref.data))
        assert infos[0]["valid_cells"] == int(ref.valid.sum())


@needs_numba
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("nodata", [-9999.0, None, float("nan"), 0.1, -1e40])
def test_compiled_scan_counts_equal_numpy(dtype, nodata):
    from auvmission.terrain.features import geometric as g

    rng = np.random.default_rng(3)
    a = rng.normal(-10, 30, (40, 50)).astype(dtype)
    a[:3] = -9999.0
    a[5, :4] = np.nan
    a[6, 0], a[6, 1] = np.inf, -np.inf
    a[7, :5] = np.asarray(0.1, dtype=dtype)  # 0.1 is not a float32: compared in the array's dtype

    class Src:
        def read(self, band, window):
            return a

    win = (0, 0) + a.shape
    with np.errstate(over="ignore"):
        fast, nan_fast = g._scan_window(Src(), win, nodata, fast=True)
        slow, nan_slow = g._scan_window(Src(), win, nodata, fast=False)
    assert fast == slow and nan_fast == nan_slow
    assert nan_fast == (nodata is None)


def test_compiled_passes_are_used_where_they_pay(monkeypatch):
    import sys

    from auvmission.terrain.features import compiled

    monkeypatch.setattr(compiled, "AVAILABLE", False)
    assert not compiled.use_for(10 ** 9)
    monkeypatch.setattr(compiled, "AVAILABLE", True)
    monkeypatch.delitem(sys.modules, "numba", raising=False)
    assert not compiled.use_for(1000)                    # not worth loading numba for
    assert compiled.use_for(compiled.MIN_CELLS)
    monkeypatch.setitem(sys.modules, "numba", object())  # already loaded: no cost left
    assert compiled.use_for(1000)
