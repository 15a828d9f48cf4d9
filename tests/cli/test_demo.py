"""The steps of `make demo` run end to end (on a small site; the full demo is not a test)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
from lxml import etree
from lxml import html as lxml_html
from pymavlink import mavwp

from auvmission.terrain.bathymetry import Bathymetry
from auvmission.core.geo import to_lonlat

ROOT = Path(__file__).resolve().parents[2]


def _site_field(crop_path, folder):
    """A launch in the middle of the crop and a no-go zone 100 m north-east of it."""
    b = Bathymetry.open(crop_path)
    x0, y0, x1, y1 = b.bounds
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    lon, lat = to_lonlat(b.crs, np.array([cx]), np.array([cy]))
    ring = np.array([(cx + 100, cy + 100), (cx + 200, cy + 100), (cx + 200, cy + 200),
                     (cx + 100, cy + 200), (cx + 100, cy + 100)])
    rl, rb = to_lonlat(b.crs, ring[:, 0], ring[:, 1])
    zones = folder / "zones.geojson"
    zones.write_text(json.dumps({"type": "Feature", "properties": {"name": "moorings"},
                                 "geometry": {"type": "Polygon",
                                              "coordinates": [[[float(a), float(c)]
                                                               for a, c in zip(rl, rb)]]}}))
    return f"{float(lat[0]):.7f},{float(lon[0]):.7f}", zones


def test_demo_script_on_a_small_site(tmp_path, crop_path):
    out = tmp_path / "demo"
    launch, zones = _site_field(crop_path, tmp_path)
    env = dict(os.environ, PY=sys.executable, BATHY=str(crop_path), BUDGET="600",
               ITERATIONS="150", RESTARTS="1", OUT=str(out), MPLBACKEND="Agg", LAUNCH=launch,
               AVOID=str(zones))
    res = subprocess.run(["bash", str(ROOT / "samples" / "demo.sh")], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert "Traceback" not in res.stderr
    for step in ("1. The site", "2. Plan", "3. Export", "4. The same survey", "5. Pre-dive",
                 "6. Figures"):
        assert step in res.stdout
    plan = json.loads((out / "plan.geojson").read_text())
    props = plan["features"][0]["properties"]
    assert props["length_m"] <= 600 + 1e-6
    assert props["launch"] and props["recover"] and props["field"]["zones"]
    assert props["transit_length_m"] > 0
    root = etree.parse(str(out / "dive_sparus2.xml")).getroot()
    assert root[0].tag == "version"
    assert mavwp.MAVWPLoader().load(str(out / "dive_bluerov2.waypoints")) > 2
    assert (out / "waypoints.csv").read_text().startswith("seq,")
    assert json.loads((out / "validation_sparus2.json").read_text())["verdict"] == "PASS"
    report = lxml_html.fromstring((out / "report.html").read_text())
    assert report.body[0].text_content().startswith("PASS")
    assert len(report.xpath("//img[starts-with(@src, 'data:image/png;base64,')]")) == 2
    for png in ("profile_sparus2.png", "plan_map.png", "plan_map_zoom.png",
                "feature_distance.png"):
        img = mpimg.imread(out / png)
        assert img.shape[0] > 300 and img.shape[1] > 300
