"""The site cache: the same results with and without it, entries keyed by what changes them,
damaged entries computed again, concurrent writers, ``cache list`` and ``cache clear``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from auvmission import pipeline
from auvmission.cli.main import cli
from auvmission.core import cache as cache_mod
from auvmission.core.cache import CacheWarning, SiteCache, make_key
from auvmission.core.errors import AuvMissionWarning
from auvmission.terrain.synthetic import make_site

ROOT = Path(__file__).resolve().parent.parent
PLAN = ["--vehicle", "bluerov2", "--budget", "400", "--iterations", "300", "--restarts", "1"]


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def kinds(root) -> dict:
    """kind -> number of entries under a cache root."""
    out = {}
    for e in SiteCache(root).list_entries():
        out[e.kind] = out.get(e.kind, 0) + 1
    return out


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    folder = tmp_path_factory.mktemp("site")
    bathy, _ = make_site(rows=60, cols=60, seed=0).save(folder)
    return Path(bathy)


@pytest.fixture(scope="module")
def planned(site, tmp_path_factory):
    """``plan`` cold and warm on one --cache-dir, and with --no-cache."""
    root = tmp_path_factory.mktemp("plans")
    cache = root / "cache"
    res = {}
    for name, extra in (("cold", ["--cache-dir", cache]),
                        ("warm", ["--cache-dir", cache]),
                        ("off", ["--cache-dir", root / "unused", "--no-cache"])):
        if name == "warm":
            # a warm plan refits nothing: no feature space, no held-out fit
            from auvmission.featurespace.space import FeatureSpace

            mp = pytest.MonkeyPatch()
            mp.setattr(FeatureSpace, "fit", lambda *a, **k: pytest.fail("refitted a space"))
            mp.setattr(pipeline, "held_out_fits", lambda *a, **k: pytest.fail("refitted"))
            mp.setattr(pipeline, "geometric_features", lambda *a: pytest.fail("recomputed"))
        try:
            r = run("plan", site, *PLAN, "-o", root / f"{name}.geojson", *extra)
        finally:
            if name == "warm":
                mp.undo()
        assert r.exit_code == 0, r.output
        res[name] = json.loads((root / f"{name}.geojson").read_text())
    return root, cache, res


def _without_times(obj):
    """A plan file less what differs between any two runs: when it was made, how long it took."""
    props = dict(obj["features"][0]["properties"])
    props.pop("created")
    metrics = {k: v for k, v in props.pop("metrics").items() if k != "time_s"}
    return obj["features"][0]["geometry"], metrics, props


def test_plan_is_the_same_cold_warm_and_without_the_cache(planned):
    root, cache, res = planned
    cold = _without_times(res["cold"])
    assert _without_times(res["warm"]) == cold
    assert _without_times(res["off"]) == cold
    assert cold[1]["held_out"]["n_fits"] == 5
    assert kinds(cache) == {"features": 1, "space": 1, "heldout": 1}
    assert not (root / "unused").exists()  # --no-cache wrote nothing


def test_export_file_is_byte_identical_cold_warm_and_without_the_cache(site, tmp_path,
                                                                      monkeypatch):
    cache = tmp_path / "cache"
    monkeypatch.setenv("AUVMISSION_CACHE", str(tmp_path / "env-cache"))
    outs = []
    for name, extra in (("cold", ["--cache-dir", cache]), ("warm", ["--cache-dir", cache]),
                        ("off", ["--no-cache"])):
        out = tmp_path / f"{name}.waypoints"
        r = run("export", site, *PLAN, "-o", out, *extra)
        assert r.exit_code == 0, r.output
        outs.append(out.read_bytes())
    assert outs[0] == outs[1] == outs[2]
    assert kinds(cache) == {"features": 1, "space": 1}  # export scores no held-out fits
    assert not (tmp_path / "env-cache").exists()  # --no-cache wrote nothing, not even there


def test_the_environment_names_the_default_folder(planned, monkeypatch, tmp_path):
    _, cache, _ = planned
    monkeypatch.setenv("AUVMISSION_CACHE", str(cache))
    assert SiteCache().root == cache and pipeline.cache_dir() == cache
    r = run("cache", "list")
    assert r.exit_code == 0 and str(cache) in r.output and "3 entries" in r.output


def test_entries_are_keyed_by_what_changes_them(site, planned, tmp_path):
    import shutil

    cache_root = tmp_path / "cache"
    shutil.copytree(planned[1], cache_root)
    c = SiteCache(cache_root)
    # the same site and seed: every entry is found
    p0 = pipeline.build_problem(site, "bluerov2", 400, cache=c)
    assert (c.hits, c.misses) == (2, 0)
    pipeline.cached_held_out_fits(p0, seed=0, cache=c)
    assert (c.hits, c.misses) == (3, 0)
    # another seed: another feature space on the same features
    pipeline.build_problem(site, "bluerov2", 400, seed=1, cache=c)
    assert (c.hits, c.misses) == (4, 1)
    # an area crop: another site
    from auvmission.terrain.bathymetry import Bathymetry

    x0, y0, x1, y1 = Bathymetry.open(site).bounds
    box = f"{x0},{y0},{x0 + 0.8 * (x1 - x0)},{y0 + 0.8 * (y1 - y0)}"
    pipeline.build_problem(site, "bluerov2", 300, area=box, cache=c)
    assert (c.hits, c.misses) == (4, 3)
    pipeline.build_problem(site, "bluerov2", 300, area=box, cache=c)
    assert (c.hits, c.misses) == (6, 3)
    # the held-out settings: another entry (computed by a stand-in, to stay fast)
    calls = []

    def fake(problem, seed=0, n_fits=5, n_centres=10, k_sweep=()):
        calls.append(n_fits)
        return {"n_fits": n_fits}

    mp = pytest.MonkeyPatch()
    mp.setattr(pipeline, "held_out_fits", fake)
    try:
        assert pipeline.cached_held_out_fits(p0, seed=0, cache=c, n_fits=6) == {"n_fits": 6}
        assert pipeline.cached_held_out_fits(p0, seed=0, cache=c, n_fits=6) == {"n_fits": 6}
        pipeline.cached_held_out_fits(p0, seed=7, cache=c, n_fits=6)
    finally:
        mp.undo()
    assert calls == [6, 6]  # the second with seed 7: the first was found
    assert kinds(cache_root) == {"features": 2, "space": 3, "heldout": 3}


def test_another_band_is_another_site(site, tmp_path):
    import rasterio

    with rasterio.open(site) as src:
        prof, z = src.profile, src.read(1)
    prof.update(count=2)
    two = tmp_path / "two.tif"
    with rasterio.open(two, "w", **prof) as dst:
        dst.write(z, 1)
        dst.write(z * 0.9, 2)
    c = SiteCache(tmp_path / "cache")
    from auvmission.terrain.bathymetry import Bathymetry

    f1 = pipeline.cached_geometric_features(Bathymetry.open(two, band=1), c)
    f2 = pipeline.cached_geometric_features(Bathymetry.open(two, band=2), c)
    assert c.misses == 2 and not np.array_equal(f1.data, f2.data, equal_nan=True)
    again = pipeline.cached_geometric_features(Bathymetry.open(two, band=2), c)
    assert c.hits == 1 and np.array_equal(again.data, f2.data, equal_nan=True)


def test_keys_are_canonical():
    a = {"site": {"sha": "ab", "band": 1}, "seed": 0}
    b = {"seed": 0, "site": {"band": 1, "sha": "ab"}}
    assert make_key("space", a) == make_key("space", b)
    assert make_key("space", a) != make_key("features", a)
    for change in ({"seed": 1}, {"site": {"sha": "ab", "band": 2}}, {"values": "depth"}):
        assert make_key("space", {**a, **change}) != make_key("space", a)
    assert len(make_key("space", a)) == 64


def _corrupt(path: Path, how: str, other: Path | None = None):
    data = path.read_bytes()
    if how == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif how == "header":
        path.write_bytes(b"garbage\n" + data)
    elif how == "another key":
        path.write_bytes(other.read_bytes())
    elif how == "unpicklable":
        import hashlib

        payload = b"\x80\x05not a pickle at all"
        head = json.loads(data.split(b"\n", 2)[1])
        head.update(size=len(payload), sha256=hashlib.sha256(payload).hexdigest())
        path.write_bytes(cache_mod.MAGIC + json.dumps(head).encode() + b"\n" + payload)


@pytest.mark.parametrize("how", ["truncated", "header", "another key", "unpicklable"])
def test_a_damaged_entry_is_deleted_and_computed_again(site, tmp_path, how):
    from auvmission.terrain.bathymetry import Bathymetry

    c = SiteCache(tmp_path / "cache")
    bathy = Bathymetry.open(site)
    first = pipeline.cached_geometric_features(bathy, c)
    (entry,) = c.list_entries()
    other = c.store("features", "f" * 64, "another entry")
    _corrupt(entry.path, how, other)
    with pytest.warns(CacheWarning, match="damaged") as rec:
        again = pipeline.cached_geometric_features(bathy, c)
    assert len([w for w in rec if issubclass(w.category, CacheWarning)]) == 1
    assert c.misses == 2 and c.hits == 0
    assert np.array_equal(again.data, first.data, equal_nan=True)
    assert again.names == first.names and again.tags == first.tags
    # written again, whole: the next read finds it without a warning
    with warnings.catch_warnings():
        warnings.simplefilter("error", CacheWarning)
        pipeline.cached_geometric_features(bathy, c)
    assert c.hits == 1


def test_warnings_of_a_computation_are_raised_again_when_it_is_reused(tmp_path):
    c = SiteCache(tmp_path)
    calls = []

    def compute():
        calls.append(1)
        warnings.warn("the space is degenerate", AuvMissionWarning)
        return 42

    for _ in range(2):
        with pytest.warns(AuvMissionWarning, match="degenerate"):
            assert c.get_or_compute("space", {"x": 1}, compute) == 42
    assert calls == [1]


def test_a_disabled_cache_computes_every_time_and_writes_nothing(tmp_path):
    c = SiteCache.from_options(tmp_path / "c", no_cache=True)
    calls = []
    for _ in range(2):
        c.get_or_compute("space", {"x": 1}, lambda: calls.append(1) or 1)
    assert calls == [1, 1] and not (tmp_path / "c").exists()
    assert SiteCache.disabled().get_or_compute("space", {}, lambda: 5) == 5


_WRITER = """
import sys, time
import numpy as np
from auvmission.core.cache import SiteCache
c = SiteCache(sys.argv[1])
value = np.arange(1_000_000, dtype=np.float64)  # 8 MB: writes that take a while
start = float(sys.argv[2])
while time.time() < start:
    time.sleep(0.005)
for _ in range(10):
    c.store("features", "0" * 64, value, site={"name": "x.tif"})
    found, payload = c.load("features", "0" * 64)
    assert found and np.array_equal(payload["value"], value)
print("ok")
"""


def test_two_processes_writing_one_entry_at_once_both_succeed(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    start = time.time() + 1.5
    procs = [subprocess.Popen([sys.executable, "-W", "error::UserWarning", "-c", _WRITER,
                               str(tmp_path / "cache"), str(start)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=env) for _ in range(2)]
    for p in procs:
        out, err = p.communicate(timeout=120)
        assert p.returncode == 0 and out.strip() == "ok", err
    entries = SiteCache(tmp_path / "cache").list_entries()
    assert [e.kind for e in entries] == ["features"] and not entries[0].damaged
    assert not [p for p in (tmp_path / "cache").rglob(".tmp-*")]  # no leftovers


def test_the_oldest_entries_are_pruned_past_the_size_limit(tmp_path):
    c = SiteCache(tmp_path, max_bytes=0)
    blob = np.zeros(100_000)  # 800 kB
    paths = [c.store("space", f"{i}" * 64, blob) for i in range(3)]
    for i, p in enumerate(paths):
        os.utime(p, (1000 + i, 1000 + i))  # 0 the least recently used
    c.max_bytes = int(2.5 * 800_000)
    new = c.store("space", "9" * 64, blob)
    left = {e.path for e in c.list_entries()}
    assert left == {paths[2], new}


def test_cache_list_and_clear(planned, tmp_path):
    _, cache, _ = planned
    work = tmp_path / "copy"
    import shutil

    shutil.copytree(cache, work)
    r = run("cache", "list", "--cache-dir", work)
    assert r.exit_code == 0, r.output
    lines = r.output.splitlines()
    assert lines[0] == f"site cache: {work}"
    assert {ln.split()[0] for ln in lines[2:-1]} == {"features", "space", "heldout"}
    assert lines[1].split() == ["kind", "site", "size", "age"]
    for ln in lines[2:-1]:  # the raster's name, its SHA-256's start, a size, an age
        assert "synthetic_seed0_bathy.tif (" in ln, r.output
        assert ln.split()[-3] in ("B", "kB", "MB") and ln.split()[-1] in ("s", "min"), ln
    assert "3 entries" in lines[-1]
    r = run("cache", "clear", "--kind", "space", "--cache-dir", work)
    assert r.exit_code == 0 and "deleted 1 entry" in r.output
    assert kinds(work) == {"features": 1, "heldout": 1}
    (work / "mine.txt").write_text("not the cache's")
    r = run("cache", "clear", "--cache-dir", work)
    assert r.exit_code == 0 and "deleted 2 entries" in r.output
    assert kinds(work) == {} and (work / "mine.txt").exists()
    r = run("cache", "list", "--cache-dir", work)
    assert r.exit_code == 0 and "no entries" in r.output


def test_a_cache_dir_that_is_a_file_is_one_line(site, tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    r = run("cache", "list", "--cache-dir", f)
    assert r.exit_code == 2 and "Traceback" not in r.output
    r = run("cache", "clear", "--kind", "nope", "--cache-dir", tmp_path)
    assert r.exit_code == 2 and "Traceback" not in r.output
