"""The pre-dive report in a real browser: Chromium headless prints it to A4 (a PASS with three
findings: the pilot's page on one page, then the appendix), lays it out at a phone's 412 px
without the page scrolling sideways, and renders it with every host name unresolvable and no
request made. Skipped where no Chromium is installed (Debian: ``apt-get install chromium``;
or set CHROMIUM to the browser's path) or ``pypdf`` is missing."""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import SAMPLE, export_bluerov2_dive

from auvmission.cli.main import cli

CHROMIUM = os.environ.get("CHROMIUM") or shutil.which("chromium") \
    or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(not CHROMIUM, reason="no Chromium: apt-get install chromium, "
                                "or set CHROMIUM to the browser")
ZONES = SAMPLE.parent / "duxbury_no_go.geojson"
#: The demo's launch and recovery point (samples/demo.sh) and the track its plan flies.
LAUNCH = (42.243922, -70.705927)
TRACK = [LAUNCH, (42.243445, -70.706955), (42.242757, -70.707736), (42.242894, -70.708933),
         (42.242921, -70.710145), (42.242948, -70.711356), (42.242618, -70.712483),
         (42.241834, -70.711886), (42.240963, -70.711581), (42.240512, -70.712630),
         (42.239632, -70.712378), (42.239567, -70.713586), (42.240353, -70.714178),
         (42.240915, -70.713231), (42.240285, -70.712365), (42.240876, -70.711451),
         (42.241500, -70.710577), (42.242124, -70.709703), (42.241425, -70.708939),
         (42.240726, -70.708174), (42.240298, -70.707109), (42.240905, -70.706214),
         (42.241781, -70.706499), (42.242510, -70.705788), (42.243400, -70.705976), LAUNCH]
#: Every host name unresolvable: a page that fetched anything would show it.
OFFLINE = '--host-resolver-rules=MAP * ~NOTFOUND'
#: Written into a report's copy: its layout width, its scroll width, what sticks out of the
#: page (not inside a box of its own that scrolls) and every resource fetched, posted to the
#: page framing it at 412 px.
PROBE = """<script>
window.addEventListener("load", function () {
  var d = document.documentElement, out = [];
  document.querySelectorAll("body *").forEach(function (e) {
    var b = e.getBoundingClientRect();
    if (b.right <= d.clientWidth + 0.5) return;
    for (var s = e.parentElement; s && s !== document.body; s = s.parentElement)
      if (getComputedStyle(s).overflowX === "auto") return;
    out.push(e.tagName + "." + e.className);
  });
  var fetched = performance.getEntriesByType("resource").map(function (r) { return r.name; })
    .filter(function (n) { return n.indexOf("data:") !== 0; });
  parent.postMessage(JSON.stringify({width: d.clientWidth, scroll: d.scrollWidth,
    inner: window.innerWidth, out: out.slice(0, 20), fetched: fetched,
    viewport: !!document.querySelector('meta[name="viewport"]')}), "*");
});
</script>"""
FRAME = """<!DOCTYPE html><html><body style="margin:0">
<iframe src="probe.html" style="width:412px;height:900px;border:0"></iframe>
<pre id="probe"></pre><script>window.addEventListener("message", function (e) {
  document.getElementById("probe").textContent = e.data; });</script></body></html>"""


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def chromium(tmp, *args, timeout=90):
    profile = Path(tmp) / "chromium-profile"
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
           "--disable-extensions", f"--user-data-dir={profile}", OFFLINE, *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def print_pdf(html_path, tmp):
    pdf = Path(tmp) / (Path(html_path).stem + ".pdf")
    res = chromium(tmp, f"--print-to-pdf={pdf}", "--no-pdf-header-footer",
                   Path(html_path).resolve().as_uri())
    assert pdf.is_file() and pdf.stat().st_size > 10_000, res.stderr[-2000:]
    pypdf = pytest.importorskip("pypdf", reason="pypdf (the test extra) counts the pages")
    return [p.extract_text() or "" for p in pypdf.PdfReader(pdf).pages]


def at_412px(html_path, tmp):
    """What :data:`PROBE` saw of the report laid out 412 CSS px wide: in a 412 px frame (a
    headless window is never narrower than 500 px), as a phone's layout viewport is with the
    page's ``<meta name="viewport">``."""
    folder = Path(tmp) / ("phone-" + Path(html_path).stem)
    folder.mkdir()
    text = Path(html_path).read_text()
    (folder / "probe.html").write_text(text.replace("</body>", PROBE + "</body>"))
    (folder / "frame.html").write_text(FRAME)
    res = chromium(tmp, "--window-size=800,1000", "--virtual-time-budget=10000", "--dump-dom",
                   (folder / "frame.html").as_uri())
    m = re.search(r'<pre id="probe">(.*?)</pre>', res.stdout, re.S)
    assert m and m.group(1).strip(), res.stderr[-2000:]
    return json.loads(html.unescape(m.group(1)))


@pytest.fixture(scope="module")
def reports(crop_path, tmp_path_factory):
    """A PASS with three warnings (the demo's site, zones and boat; three legs flown above the
    camera's altitude) and a FAIL, as `export` and `validate --report` make them."""
    from auvmission.core.geo import from_lonlat
    from auvmission.planners.plan import SurveyPlan
    from auvmission.terrain.bathymetry import Bathymetry

    folder = tmp_path_factory.mktemp("browser")
    b = Bathymetry.open(SAMPLE)
    lat, lon = np.array(TRACK).T
    x, y = from_lonlat(b.crs, lon, lat)
    xy = np.column_stack([x, y])
    plan = SurveyPlan(xy, b.crs, vehicle="sparus2", bathymetry_sha256=b.sha256,
                      launch=list(xy[0]), recover=list(xy[0]))
    plan.save(folder / "plan.geojson", overwrite=True)
    dive = folder / "dive.xml"
    res = run("export", folder / "plan.geojson", "--bathy", SAMPLE, "--vehicle", "sparus2",
              "--avoid", ZONES, "-o", dive)
    assert res.exit_code == 0, res.output
    steps = dive.read_text().split("<mission_step>")
    for k in (6, 13, 20):  # above the payload's 6 m: an imaging_altitude warning each
        steps[k] = re.sub(r"<final_altitude>[^<]*</final_altitude>",
                          "<final_altitude>7.0000</final_altitude>", steps[k])
    warned = folder / "dive_warned.xml"
    warned.write_text("<mission_step>".join(steps))
    passed, pjs = folder / "pass.html", folder / "pass.json"
    res = run("validate", warned, "--bathy", SAMPLE, "--vehicle", "sparus2", "--avoid", ZONES,
              "--launch", ",".join(map(str, LAUNCH)), "--recover", "launch", "--report", passed,
              "--json", pjs)
    assert res.exit_code == 0, res.output
    doc = json.loads(pjs.read_text())
    assert doc["verdict"] == "PASS" and len(doc["findings"]) == 3, doc["findings"]

    (folder / "rov").mkdir()
    rov = export_bluerov2_dive(crop_path, folder / "rov")
    lines = rov.read_text().splitlines()
    n = [i for i, ln in enumerate(lines) if ln.split("\t")[3:4] == ["16"]][2]
    f = lines[n].split("\t")
    f[10] = "-60.000000"  # below the seafloor
    lines[n] = "\t".join(f)
    bad = folder / "bad.waypoints"
    bad.write_text("\n".join(lines) + "\n")
    failed = folder / "fail.html"
    res = run("validate", bad, "--bathy", crop_path, "--vehicle", "bluerov2", "--report", failed)
    assert res.exit_code == 1, res.output
    return folder, passed, failed


def test_a_pass_prints_on_one_page_and_the_appendix(reports):
    folder, passed, _ = reports
    pages = print_pdf(passed, folder)
    # rendered with no host name resolvable: every page there, nothing missing
    assert len(pages) == 2, [p[:80] for p in pages]
    first, appendix = pages
    assert first.lstrip().startswith("PASS")
    for words in ("Go / no-go", "Duration", "Energy margin", "Maximum depth", "Minimum altitude",
                  "Launch", "Recovery", "Water level", "Findings (3)", "Vehicle limits used"):
        assert words in first, words
    assert "Appendix" not in first and appendix.lstrip().startswith("Appendix")
    assert "Waypoints" in appendix and "SHA-256" in appendix


def test_a_fail_prints_the_pilots_page_first(reports):
    folder, _, failed = reports
    pages = print_pdf(failed, folder)
    assert pages[0].lstrip().startswith("FAIL") and "Go / no-go" in pages[0]
    assert "Appendix" not in pages[0]
    assert sum(p.lstrip().startswith("Appendix") for p in pages) == 1
    # all 75 findings in a numbered table, not 15 pages of them
    assert len(pages) <= 6


@pytest.mark.parametrize("which", ["pass", "fail"])
def test_at_412px_the_page_never_scrolls_sideways(reports, which):
    folder, passed, failed = reports
    seen = at_412px(passed if which == "pass" else failed, folder)
    assert seen["inner"] == 412 and seen["viewport"]
    assert seen["scroll"] <= seen["width"], seen
    assert not seen["out"], seen  # wide tables scroll in their own box
    assert seen["fetched"] == [], seen  # nothing but the page itself and its data: images


def test_the_page_names_no_address(reports):
    _, passed, failed = reports
    for path in (passed, failed):
        text = path.read_text()
        assert not re.search(r"(?:https?|ftp|wss?):", text, re.I)
        assert not re.search(r"(?:src|href)\s*=\s*[\"'](?!data:|#)", text, re.I)
