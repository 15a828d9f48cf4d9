"""The pre-dive report (HTML): parsed with lxml, every finding and every number of the JSON
report in it, nothing referenced outside the file."""

from __future__ import annotations

import base64
import json
import re

import pytest
from click.testing import CliRunner
from conftest import export_bluerov2_dive
from lxml import html as lhtml

from auvmission.cli.main import cli
from auvmission.core.io import sha256_file


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def site(crop_path, tmp_path_factory):
    folder = tmp_path_factory.mktemp("report")
    dive = export_bluerov2_dive(crop_path, folder, "--report", folder / "export.html")
    lines = dive.read_text().splitlines()
    n = [i for i, ln in enumerate(lines) if ln.split("\t")[3:4] == ["16"]][2]
    f = lines[n].split("\t")
    f[10] = "-60.000000"  # below the seafloor: errors with places
    lines[n] = "\t".join(f)
    bad = folder / "bad.waypoints"
    bad.write_text("\n".join(lines) + "\n")
    return folder, dive, bad


def numbers(obj, key=None):
    """(key, number) of every number in a JSON document."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from numbers(v, k)
    elif isinstance(obj, list):
        for v in obj:
            yield from numbers(v, key)
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        yield key, obj


def check_page(text, doc, mission_file, bathy_file):
    tree = lhtml.fromstring(text)
    body = tree.body
    first = body[0]
    assert "verdict" in first.get("class") and first.text_content().startswith(doc["verdict"])
    # self-contained: no URL outside the file
    assert not re.search(r"https?://", text, re.I)
    assert not re.search(r"(?:src|href)\s*=\s*[\"'](?!data:|#)", text, re.I)
    for el in tree.iter():
        for attr in ("src", "href"):
            v = el.get(attr)
            assert v is None or v.startswith(("data:", "#")), (el.tag, attr, v[:40])
    assert not tree.xpath("//script[@src] | //link | //iframe | //object")
    imgs = tree.xpath("//img")
    assert len(imgs) == 2
    for img in imgs:
        data = base64.b64decode(img.get("src").split(",", 1)[1])
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    page = tree.text_content()
    assert sha256_file(mission_file) in page and sha256_file(bathy_file) in page
    assert re.search(r"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d UTC", page)
    assert "Vehicle limits used" in page and "max_depth_m" in page
    # every number of the JSON report, exactly in data-value and as shown
    cells = {}
    for td in tree.xpath("//td[@data-value]"):
        cells.setdefault(td.get("data-value"), []).append(td.text_content())
    for key, v in numbers(doc):
        exact = json.dumps(v)
        assert exact in cells, (key, v)
        tol = 1e-7 if key in ("lat", "lon") else 5e-6 * max(1.0, abs(v))
        assert any(abs(float(t) - v) <= tol for t in cells[exact]), (key, v, cells[exact])
    # every finding: its row holds its rule, message, severity and every number of it
    rows = tree.xpath("//tr[@class='error' or @class='warning']")
    for f in doc["findings"]:
        match = [r for r in rows if f["message"] in r.text_content() and f["rule"] in
                 r.text_content()]
        want = {json.dumps(v) for _, v in numbers(f)}
        assert any(want <= {td.get("data-value") for td in r.xpath("./td[@data-value]")}
                   for r in match), f
    return tree


def test_validate_report_of_a_failing_dive(site, crop_path, tmp_path):
    _, _, bad = site
    out, js = tmp_path / "report.html", tmp_path / "report.json"
    res = run("validate", bad, "--bathy", crop_path, "--vehicle", "bluerov2", "--json", js,
              "--report", out)
    assert res.exit_code == 1, res.output
    doc = json.loads(js.read_text())
    assert doc["verdict"] == "FAIL" and doc["findings"]
    assert all(f["lat"] is not None for f in doc["findings"] if f["rule"] != "endurance")
    check_page(out.read_text(), doc, bad, crop_path)


def test_export_report_of_the_written_file(site, crop_path, tmp_path):
    folder, dive, _ = site
    js = tmp_path / "pass.json"
    res = run("validate", dive, "--bathy", crop_path, "--vehicle", "bluerov2", "--json", js)
    assert res.exit_code == 0, res.output
    doc = json.loads(js.read_text())
    text = (folder / "export.html").read_text()
    # the export's gate replayed the same file: the same report, the same numbers
    tree = check_page(text, doc, dive, crop_path)
    assert tree.body[0].text_content().startswith("PASS")


def test_every_key_of_the_report_is_rendered(site, crop_path):
    """Numbers added to the report dict later (payload, energy) appear without changes."""
    from auvmission.formats import read
    from auvmission.predive.report import render
    from auvmission.predive.validate import bathymetry_for_mission, validate_file
    from auvmission.vehicle.profile import load_vehicle

    _, dive, _ = site
    m = read(dive)
    b = bathymetry_for_mission(m, crop_path)
    rep = validate_file(dive, b, load_vehicle("bluerov2"), mission=m)
    base = rep.to_dict

    def extended():
        d = base()
        d["energy"] = {"battery_wh": 812.345678, "per_leg_wh": [10.5, 20.25]}
        d["payload"] = {"images": 1234, "camera": {"trigger_m": 1.75}}
        d["totals"]["imaged_area_m2"] = 98765.4321
        return d

    rep.to_dict = extended
    text = render(rep, b, load_vehicle("bluerov2"), mission_path=dive)
    check_page(text, extended(), dive, crop_path)
    page = lhtml.fromstring(text).text_content()
    assert "energy" in page and "battery_wh" in page and "trigger_m" in page


def test_report_embeds_the_profile_validate_drew(site, crop_path, tmp_path):
    import base64

    from lxml import html as lhtml

    _, _, bad = site
    out, png = tmp_path / "report.html", tmp_path / "profile.png"
    res = run("validate", bad, "--bathy", crop_path, "--vehicle", "bluerov2", "--profile", png,
              "--report", out)
    assert res.exit_code == 1, res.output
    srcs = [img.get("src") for img in lhtml.fromstring(out.read_text()).iter("img")
            if img.get("alt") == "dive profile"]
    assert srcs == ["data:image/png;base64," + base64.b64encode(png.read_bytes()).decode("ascii")]
