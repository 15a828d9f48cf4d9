"""``auvmission info`` and ``auvmission features`` end to end, including every kind of bad input."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rasterio
from affine import Affine
from rasterio.warp import Resampling, calculate_default_transform, reproject

from auvmission.terrain.bathymetry import Bathymetry
from auvmission.terrain.features.geometric import NAMES, geometric_features
from auvmission.terrain.features.raster import FeatureRaster
from cli_helpers import assert_clean_error, run

ROOT = Path(__file__).resolve().parents[2]
CROP = ROOT / "tests" / "data" / "duxbury_hull_5m_200x200.tif"
T = Affine(5.0, 0, 358000.0, 0, -5.0, 4680000.0)


def _write(path, arr, transform=T, crs="EPSG:32619", nodata=None):
    kw = {"crs": crs} if crs is not None else {}
    with rasterio.open(path, "w", driver="GTiff", width=arr.shape[1], height=arr.shape[0],
                       count=1, dtype="float32", transform=transform, nodata=nodata, **kw) as dst:
        dst.write(np.asarray(arr, dtype=np.float32), 1)
    return path


@pytest.fixture(scope="module")
def crop_values():
    with rasterio.open(CROP) as src:
        return src.read(1), src.transform


@pytest.fixture(scope="module")
def geographic(tmp_path_factory):
    """The crop reprojected to EPSG:4326 with rasterio.warp."""
    path = tmp_path_factory.mktemp("geo") / "crop_4326.tif"
    with rasterio.open(CROP) as src:
        t, w, h = calculate_default_transform(src.crs, "EPSG:4326", src.width, src.height,
                                              *src.bounds)
        dst_arr = np.full((h, w), -9999.0, dtype=np.float32)
        reproject(rasterio.band(src, 1), dst_arr, dst_transform=t, dst_crs="EPSG:4326",
                  dst_nodata=-9999.0, resampling=Resampling.bilinear)
    return _write(path, dst_arr, transform=t, crs="EPSG:4326", nodata=-9999.0)


# ---------------------------------------------------------------------- the good path
def test_info_on_the_real_crop():
    res = run("info", CROP)
    assert res.exit_code == 0, res.output
    out = res.output
    assert "EPSG:32619" in out and "UTM zone 19N" in out
    assert "200 x 200 cells" in out and "5.0013 x 5.0013 m" in out
    assert "elevation" in out and "negative" in out  # what auto decided and why
    assert "100.0 %" in out
    assert "depth" in out and " m (positive down)" in out


def test_features_streams_and_matches_the_library(tmp_path):
    out = tmp_path / "f.tif"
    res = run("features", CROP, "-o", out, "--tile", 64, "--no-progress")
    assert res.exit_code == 0, res.output
    assert "streamed in tiles" in res.output and str(out) in res.output
    assert "5: depth_m, slope_deg, aspect_north, aspect_east, tri_m" in res.output
    assert f"{198 * 198} cells" in res.output
    got = FeatureRaster.load(out)
    ref = geometric_features(Bathymetry.open(CROP))
    assert got.names == NAMES
    assert np.array_equal(got.data, ref.data, equal_nan=True)


@pytest.mark.parametrize("compress, area", [("none", False), ("zstd", False), ("none", True)])
def test_features_compress_option_is_lossless_streamed_and_in_memory(tmp_path, crop_values,
                                                                      compress, area):
    _, t = crop_values
    extra = ["--area", f"{t.c + 100},{t.f - 400},{t.c + 400},{t.f - 100}"] if area else []
    a, b = tmp_path / "default.tif", tmp_path / f"{compress}.tif"
    for out, opts in ((a, []), (b, ["--compress", compress])):
        res = run("features", CROP, "-o", out, "--tile", 64, "--no-progress", *extra, *opts)
        assert res.exit_code == 0, res.output
    with rasterio.open(a) as fa, rasterio.open(b) as fb:
        assert fa.compression.name.lower() == "deflate"
        got = fb.compression.name.lower() if fb.compression else "none"
        assert got == compress
        assert fa.descriptions == fb.descriptions == tuple(NAMES) and fa.tags() == fb.tags()
        da, db = fa.read(), fb.read()
    assert np.array_equal(da.view(np.uint32), db.view(np.uint32))


def test_features_with_an_area_crops_in_memory(tmp_path, crop_values):
    _, t = crop_values
    x0, y1 = t.c, t.f
    area = f"{x0 + 100},{y1 - 400},{x0 + 400},{y1 - 100}"
    out = tmp_path / "f.tif"
    res = run("features", CROP, "-o", out, "--area", area)
    assert res.exit_code == 0, res.output
    assert "in memory" in res.output
    got = FeatureRaster.load(out)
    ref = geometric_features(Bathymetry.open(CROP, area=area))
    assert got.shape == ref.shape and got.shape[0] < 200
    assert np.array_equal(got.data, ref.data, equal_nan=True)


def test_console_script_runs_for_real(tmp_path):
    exe = Path(sys.executable).with_name("auvmission")
    if not exe.exists():
        pytest.skip("console script not installed (pip install -e .)")
    res = subprocess.run([str(exe), "info", str(CROP)], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    assert "EPSG:32619" in res.stdout
    out = tmp_path / "f.tif"
    res = subprocess.run([str(exe), "features", str(CROP), "-o", str(out), "--no-progress"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert out.exists() and FeatureRaster.load(out).n_features == 5
    res = subprocess.run([str(exe), "features", str(CROP), "-o", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert res.stderr.strip().startswith("error: ") and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize("cmd", ["info", "features"])
def test_missing_file(tmp_path, cmd):
    extra = ["-o", tmp_path / "f.tif"] if cmd == "features" else []
    res = run(cmd, tmp_path / "nope.tif", *extra)
    assert_clean_error(res, "nope.tif", "no such file")
    assert not (tmp_path / "f.tif").exists()


@pytest.mark.parametrize("cmd", ["info", "features"])
def test_not_a_raster(tmp_path, cmd):
    p = tmp_path / "notes.tif"
    p.write_text("this is not a raster\n")
    extra = ["-o", tmp_path / "f.tif"] if cmd == "features" else []
    assert_clean_error(run(cmd, p, *extra), "notes.tif", "not a raster")
    assert not (tmp_path / "f.tif").exists()


def test_no_crs_is_refused_then_works_with_crs(tmp_path, crop_values):
    z, t = crop_values
    p = _write(tmp_path / "nocrs.tif", z, transform=t, crs=None)
    assert_clean_error(run("info", p), "no CRS", "--crs")
    out = tmp_path / "f.tif"
    assert_clean_error(run("features", p, "-o", out), "no CRS", "--crs")
    assert not out.exists()
    res = run("info", p, "--crs", "EPSG:32619")
    assert res.exit_code == 0, res.output
    assert "EPSG:32619" in res.output
    res = run("features", p, "-o", out, "--crs", "EPSG:32619", "--no-progress")
    assert res.exit_code == 0, res.output
    ref = geometric_features(Bathymetry.open(CROP))
    assert np.array_equal(FeatureRaster.load(out).data, ref.data, equal_nan=True)


@pytest.mark.parametrize("cmd", ["info", "features"])
def test_all_nodata(tmp_path, cmd):
    p = _write(tmp_path / "empty.tif", np.full((10, 10), -9999.0), nodata=-9999.0)
    extra = ["-o", tmp_path / "f.tif"] if cmd == "features" else []
    assert_clean_error(run(cmd, p, *extra), "nodata")
    assert not (tmp_path / "f.tif").exists()


@pytest.mark.parametrize("cmd", ["info", "features"])
def test_smaller_than_3x3(tmp_path, cmd):
    p = _write(tmp_path / "tiny.tif", np.full((2, 5), -10.0))
    extra = ["-o", tmp_path / "f.tif"] if cmd == "features" else []
    assert_clean_error(run(cmd, p, *extra), "3 x 3")


def test_nan_cells_without_nodata_are_nodata(tmp_path, crop_values):
    z, t = crop_values
    z = z.copy()
    z[50:53, 60:64] = np.nan
    p = _write(tmp_path / "nan.tif", z, transform=t, nodata=None)
    res = run("info", p)
    assert res.exit_code == 0, res.output
    assert "NaN cells with no nodata value set were treated as nodata" in res.output
    assert "99.97 %" in res.output or "100.0 %" in res.output
    out = tmp_path / "f.tif"
    res = run("features", p, "-o", out, "--tile", 32, "--no-progress")
    assert res.exit_code == 0, res.output
    assert "NaN cells with no nodata value set" in res.output
    fr = FeatureRaster.load(out)
    assert not fr.valid[49:54, 59:65].any() and fr.valid[60, 80]
    assert np.array_equal(fr.data, geometric_features(Bathymetry.open(p)).data, equal_nan=True)


def test_geographic_raster_is_reprojected_to_utm(tmp_path, geographic):
    res = run("info", geographic)
    assert res.exit_code == 0, res.output
    assert "EPSG:32619" in res.output and "UTM zone 19N" in res.output
    assert "reprojected from WGS 84" in res.output
    out = tmp_path / "f.tif"
    res = run("features", geographic, "-o", out, "--no-progress")
    assert res.exit_code == 0, res.output
    assert "reprojected" in res.output and "in memory" in res.output
    fr = FeatureRaster.load(out)
    assert fr.crs.to_epsg() == 32619
    assert fr.valid.mean() > 0.5
    assert 5.0 < float(np.nanmedian(fr.data[0])) < 31.0  # depths, positive down
    assert np.nanmax(fr.data[1]) > 10  # slopes survive the round trip


@pytest.mark.parametrize("cmd", ["info", "features"])
def test_area_that_does_not_overlap(tmp_path, cmd):
    extra = ["-o", tmp_path / "f.tif"] if cmd == "features" else []
    res = run(cmd, CROP, "--area", "0,0,100,100", *extra)
    assert_clean_error(res, "does not overlap")
    res = run(cmd, CROP, "--area", "lonlat:10,10,11,11", *extra)
    assert_clean_error(res, "does not overlap")
    assert not (tmp_path / "f.tif").exists()


@pytest.mark.parametrize("area", [None, "lonlat:-71,42,-70,43"])
def test_existing_output_is_refused_and_untouched(tmp_path, area):
    out = tmp_path / "f.tif"
    out.write_bytes(b"precious")
    extra = ["--area", area] if area else []
    assert_clean_error(run("features", CROP, "-o", out, *extra), "already exists", "--overwrite")
    assert out.read_bytes() == b"precious"
    assert sorted(tmp_path.iterdir()) == [out]  # no temporary left behind
    res = run("features", CROP, "-o", out, "--overwrite", "--no-progress", *extra)
    assert res.exit_code == 0, res.output
    assert FeatureRaster.load(out).n_features == 5


def test_output_folder_missing(tmp_path):
    assert_clean_error(run("features", CROP, "-o", tmp_path / "no" / "f.tif"), "does not exist")


def test_model_options_need_the_encoded_kind(tmp_path):
    assert_clean_error(run("features", CROP, "-o", tmp_path / "f.tif", "--train"),
                       "--kind encoded")


def test_encoded_kind_needs_a_model_or_training(tmp_path):
    pytest.importorskip("auvmission.terrain.features.encoded")
    pytest.importorskip("torch")
    assert_clean_error(run("features", CROP, "-o", tmp_path / "f.tif", "--kind", "encoded"),
                       "--model", "--train")
    assert_clean_error(run("features", CROP, "-o", tmp_path / "f.tif", "--kind", "encoded",
                           "--model", tmp_path / "m.pt", "--train"), "not both")
