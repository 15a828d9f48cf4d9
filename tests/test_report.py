"""The pre-dive report (HTML): parsed with lxml, every finding and every number of the JSON
report in it (exact in ``data-value``, shown with its unit and the digits it is good to, no float
noise), nothing referenced outside the file; the pilot's page (verdict, go/no-go numbers with
their units, numbered findings, limits) for a phone and for any print; the appendix (the
waypoints as the vehicle numbers them, the files with their SHA-256); the figures sized for
print, their legends over no data, the findings numbered on them and the zones named."""

from __future__ import annotations

import base64
import json
import re
from decimal import Decimal
from pathlib import Path

import numpy as np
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


@pytest.fixture(scope="module")
def failing(site, crop_path):
    """`validate --json --profile --report` of the failing dive: (page, JSON, profile PNG)."""
    folder, _, bad = site
    out, js, png = folder / "fail.html", folder / "fail.json", folder / "profile.png"
    res = run("validate", bad, "--bathy", crop_path, "--vehicle", "bluerov2", "--json", js,
              "--profile", png, "--report", out)
    assert res.exit_code == 1, res.output
    return out.read_text(), json.loads(js.read_text()), png


@pytest.fixture(scope="module")
def full(site, crop_path, tmp_path_factory):
    """The failing dive rendered with everything the report can be given: no-go zones (one near
    the track, one far), an operating area, the launch and the recovery points, the mission, a
    forced export, and a rise finding beside the clamped rise of the totals."""
    from shapely.geometry import box

    from auvmission.formats import read
    from auvmission.mission.findings import Finding
    from auvmission.motion.field import FieldGeometry, Zone
    from auvmission.predive.report import render
    from auvmission.predive.validate import bathymetry_for_mission, validate
    from auvmission.vehicle.profile import load_vehicle

    _, _, bad = site
    folder = tmp_path_factory.mktemp("full")
    zones_file = folder / "zones.geojson"
    zones_file.write_text('{"type": "FeatureCollection", "features": []}\n')
    area_file = folder / "area.geojson"
    area_file.write_text('{"type": "FeatureCollection", "features": [], "area": 1}\n')
    m = read(bad)
    b = bathymetry_for_mission(m, crop_path)
    v = load_vehicle("bluerov2")
    from auvmission.core.geo import from_lonlat

    x, y = from_lonlat(b.crs, np.array([w.lon for w in m.waypoints]),
                       np.array([w.lat for w in m.waypoints]))
    xy = np.column_stack([x, y])
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    near = Zone("north pier", box(hi[0] + 60, lo[1], hi[0] + 140, hi[1]), str(zones_file),
                sha256_file(zones_file))
    far = Zone("far wreck", box(hi[0] + 3000, hi[1] + 3000, hi[0] + 3100, hi[1] + 3100),
               str(zones_file), sha256_file(zones_file))
    area = box(lo[0] - 150, lo[1] - 150, hi[0] + 400, hi[1] + 150)
    fg = FieldGeometry(crs=b.crs, area=area, zones=(near, far), buffer_m=5.0,
                       area_source=str(area_file), zones_source=str(zones_file),
                       area_sha256=sha256_file(area_file))
    launch, recover = (float(xy[0, 0] + 3.0), float(xy[0, 1])), (float(xy[-1, 0]),
                                                                  float(xy[-1, 1]))
    rep = validate(m, b, v, source=str(bad), field=fg, launch=launch, recover=recover,
                   recover_radius_m=20.0)
    rep.findings.append(Finding("rise_too_steep", "error", "profile asks for a 24.5 % rise; the "
                                "vehicle climbs at most 15.0 %", 24.5, 15.0, waypoint=2,
                                along_track_m=12.0, end_along_track_m=30.0, item=3))
    text = render(rep, b, v, fg, mission_path=bad, mission=m, forced=True, launch=launch,
                  recover=recover)
    return {"text": text, "tree": lhtml.fromstring(text), "report": rep, "mission": m,
            "vehicle": v, "field": fg, "bathy": b, "bad": bad, "zones_file": zones_file,
            "area_file": area_file, "launch": launch, "recover": recover}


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


NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?", re.I)


def shown_as(text, v) -> bool:
    """Whether ``text`` (a shown number) is ``v`` to the digits shown: within half its last
    digit."""
    m = NUMBER.match(text.strip())
    if not m:
        return False
    exp = Decimal(m.group(0)).as_tuple().exponent
    return abs(float(m.group(0)) - v) <= 0.5 * 10.0 ** exp * (1 + 1e-9) + 1e-12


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
    assert not tree.xpath("//script | //link | //iframe | //object")
    imgs = tree.xpath("//img")
    assert len(imgs) == 2
    for img in imgs:
        data = base64.b64decode(img.get("src").split(",", 1)[1])
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    page = tree.text_content()
    assert sha256_file(mission_file) in page and sha256_file(bathy_file) in page
    assert re.search(r"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d UTC", page)
    assert "Vehicle limits used" in page and "max_depth_m" in page
    # no float noise, no exponent anywhere in what is shown (hashes aside)
    shown = " ".join(tree.xpath("//body//text()[not(ancestor::style) and "
                                "not(ancestor::*[contains(@class, 'hash')])]"))
    assert not re.search(r"\d[eE][-+]?\d", shown), re.search(r".{30}\d[eE][-+]?\d.{30}", shown)
    # every number of the JSON report, exactly in data-value and shown to its digits
    cells = {}
    for el in tree.xpath("//*[@data-value]"):
        cells.setdefault(el.get("data-value"), []).append(el.text_content())
    for key, v in numbers(doc):
        exact = json.dumps(v)
        assert exact in cells, (key, v)
        assert any(shown_as(t, v) for t in cells[exact]), (key, v, cells[exact])
    # every finding: numbered in the table, its row holds its rule, message and severity as
    # text, and its rows (the table's, the appendix's) every number of it
    rows = tree.xpath("//table[@class='findings']//tr[@data-finding]")
    assert [r.get("data-finding") for r in rows] == [str(i + 1) for i in
                                                     range(len(doc["findings"]))]
    for n, (f, r) in enumerate(zip(doc["findings"], rows), start=1):
        assert r.xpath("./td")[0].text_content() == str(n)
        assert f["message"] in r.text_content() and f["rule"] in r.text_content()
        assert r.xpath("./td[@class='sev']")[0].text_content() == f["severity"]
        want = {json.dumps(v) for _, v in numbers(f)}
        have = {el.get("data-value") for el in tree.xpath(f"//tr[@data-finding='{n}']"
                                                            "//*[@data-value]")}
        assert want <= have, (f, want - have)
    return tree


# ------------------------------------------------------------------------------ whole pages
def test_validate_report_of_a_failing_dive(failing, crop_path, site):
    text, doc, _ = failing
    assert doc["verdict"] == "FAIL" and doc["findings"]
    assert all(f["lat"] is not None for f in doc["findings"] if f["rule"] != "endurance")
    check_page(text, doc, site[2], crop_path)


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
    assert not tree.xpath("//*[@class='forced']")  # not forced


def test_every_key_of_the_report_is_rendered(site, crop_path):
    """Numbers added to the report dict later (payload, energy, a tide) appear without
    changes, the water level among the go/no-go numbers."""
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
        d["water_level_m"] = 0.8125
        d["tide_range_m"] = 3.1
        return d

    rep.to_dict = extended
    text = render(rep, b, load_vehicle("bluerov2"), mission_path=dive)
    tree = check_page(text, extended(), dive, crop_path)
    page = tree.text_content()
    assert "energy" in page and "battery_wh" in page and "trigger_m" in page
    water = _go_row(tree, "Water level")
    assert "0.81 m above datum" in water and "tide range 3.10 m" in water


def test_report_embeds_the_profile_validate_drew(failing):
    from auvmission.predive.report import _png_size_mm

    text, _, png = failing
    imgs = [img for img in lhtml.fromstring(text).iter("img") if img.get("alt") == "dive profile"]
    data = png.read_bytes()
    assert [i.get("src") for i in imgs] == ["data:image/png;base64,"
                                            + base64.b64encode(data).decode("ascii")]
    # shown at the size it was drawn for: printed 1:1, its text at the size it was set in
    w_mm, _ = _png_size_mm(data)
    assert 150 <= w_mm <= 190
    assert imgs[0].get("style") == f"width: {w_mm:.1f}mm"


# ------------------------------------------------------------------------------ the pilot's page
def _go_row(tree, label) -> str:
    rows = [r for r in tree.xpath("//table[contains(@class, 'gonogo')]//tr")
            if r.xpath("./th") and r.xpath("./th")[0].text_content() == label]
    assert rows, label
    return text_of(rows[0].xpath("./td")[0])


def text_of(el) -> str:
    """An element's text, a number's non-breaking space before its unit as a space."""
    return el.text_content().replace("\u00a0", " ")


def test_go_no_go_numbers_with_their_units(failing, full):
    text, doc, _ = failing
    tree = lhtml.fromstring(text)
    t = doc["totals"]
    assert _go_row(tree, "Duration").startswith(f"{t['duration_s'] / 60:.1f} min")
    energy = _go_row(tree, "Energy used")
    assert energy.startswith(f"{t['energy_wh']:.0f} Wh") and "%" in energy
    margin = _go_row(tree, "Energy margin")
    assert margin.startswith(f"{t['margin_wh']:.0f} Wh ({t['margin_pct']:.1f} %)")
    assert "reserve" in margin
    assert _go_row(tree, "Maximum depth").startswith(f"{t['max_depth_m']:.1f} m")
    alt = _go_row(tree, "Minimum altitude")
    assert alt.startswith(f"{t['min_altitude_m']:.1f} m") and "error: finding #1" in alt
    assert _go_row(tree, "Water level").startswith("datum (0 m)")
    # where the dive starts and ends, in lat/lon; no launch or recovery point given
    m = full["mission"]
    a, b = m.waypoints[0], m.waypoints[-1]
    assert _go_row(tree, "Launch").startswith(f"{a.lat:.6f}, {a.lon:.6f}")
    assert "no launch point given" in _go_row(tree, "Launch")
    assert _go_row(tree, "Recovery").startswith(f"{b.lat:.6f}, {b.lon:.6f}")
    assert "no recovery point given" in _go_row(tree, "Recovery")


def test_launch_and_recovery_points_in_lat_lon(full):
    from auvmission.core.geo import to_lonlat

    tree, t = full["tree"], full["report"].totals
    launch, recovery = _go_row(tree, "Launch"), _go_row(tree, "Recovery")
    assert f"start {t['launch_distance_m']:.2f} m from the launch point" in launch
    lon, lat = to_lonlat(full["bathy"].crs, np.array([full["launch"][0]]),
                         np.array([full["launch"][1]]))
    assert f"launch point {lat[0]:.6f}, {lon[0]:.6f}" in launch
    d = t["recovery_distance_m"]
    assert re.search(rf"end {d:.0f}(\.\d+)? m from the recovery point", recovery), recovery
    lon, lat = to_lonlat(full["bathy"].crs, np.array([full["recover"][0]]),
                         np.array([full["recover"][1]]))
    assert f"recovery point {lat[0]:.6f}, {lon[0]:.6f}" in recovery
    assert "north pier" in _go_row(tree, "Zones, area")


def test_numbers_have_units_and_sensible_digits():
    from auvmission.predive.report import format_number, unit_of

    assert format_number("duration_climb_s", 8.78001e-14) == "0"
    assert format_number("duration_s", 2577.8474998126985) == "2578"
    assert format_number("max_depth_m", 20.462304877475756) == "20.5"
    assert format_number("min_altitude_m", 3.0) == "3.00"
    assert format_number("min_altitude_m", 0.094) == "0.09"
    assert format_number("margin_pct", 70.0967596257007) == "70.1"
    assert format_number("energy_wh", 138.64536524019013) == "139"
    assert format_number("lat", 42.2475493123) == "42.247549"
    assert format_number("images", 2415) == "2415"
    assert format_number("clearance_m", -1e-12) == "0"
    for key, unit in (("duration_s", "s"), ("max_rise_pct", "%"), ("energy_wh", "Wh"),
                      ("imaged_area_m2", "m²"), ("cruise_speed_m_s", "m/s"), ("lat", "°"),
                      ("min_altitude_m", "m"), ("images", ""), ("waypoints", "")):
        assert unit_of(key) == unit, key


def test_every_number_has_its_unit_column(failing):
    text, doc, _ = failing
    tree = lhtml.fromstring(text)
    from auvmission.predive.report import unit_of

    for k, v in doc["totals"].items():
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            continue
        rows = [r for r in tree.xpath("//tr[th]") if r.xpath("./th")[0].text_content() == k
                and r.xpath("./td[@class='unit']")]
        assert rows, k
        assert rows[0].xpath("./td[@class='unit']")[0].text_content().startswith(unit_of(k))
    # a finding's measured and limit with theirs
    f = doc["findings"][0]
    row = tree.xpath("//table[@class='findings']//tr[@data-finding='1']")[0]
    cells = [text_of(td) for td in row.xpath("./td")]
    assert f"{f['measured']:.2f} m" in cells and f"{f['limit']:.2f} m" in cells
    rise = [r for r in lhtml.fromstring(text).xpath("//tr[@data-finding]")
            if "rise_too_steep" in r.text_content()]
    for r in rise:
        assert "%" in r.text_content()


def test_the_clamped_rise_is_said_to_be_clamped(full):
    page = text_of(full["tree"])
    n = len(full["report"].findings)
    assert "As flown in the replay" in page
    assert f"max_rise_pct: the mission asks for 24.5 % (finding #{n})" in page


def test_for_a_phone_and_for_any_print(failing):
    text, doc, _ = failing
    tree = lhtml.fromstring(text)
    meta = tree.xpath("//meta[@name='viewport']")
    assert meta and "width=device-width" in meta[0].get("content")
    style = tree.xpath("//style")[0].text
    assert "print-color-adjust: exact" in style and "-webkit-print-color-adjust: exact" in style
    assert "@page" in style and "A4" in style
    # wide tables scroll in their own box, the page never does
    assert re.search(r"\.scroll\s*\{[^}]*overflow-x:\s*auto", style)
    for table in tree.xpath("//table[not(ancestor::table)]"):
        assert table.xpath("ancestor::div[@class='scroll']"), table.get("class")
    # colours doubled by text and borders: the verdict in a bordered box, FAIL in a double
    # one, every finding's severity written out, its row edged
    stamp = tree.xpath("//div[contains(@class, 'verdict')]/span[@class='stamp']")
    assert stamp and stamp[0].text_content() == "FAIL"
    assert re.search(r"\.verdict \.stamp \{[^}]*border: \d+px solid", style)
    assert re.search(r"\.verdict\.FAIL \.stamp \{[^}]*double", style)
    assert re.search(r"tr\.error td:first-child[^{]*\{[^}]*border-left: \d+px solid", style)
    for r in tree.xpath("//table[@class='findings']//tr[@data-finding]"):
        assert r.xpath("./td[@class='sev']")[0].text_content() in ("error", "warning")
        assert "text-transform: uppercase" in style  # ERROR, WARNING on paper


def test_the_pass_has_one_page_and_an_appendix(site):
    tree = lhtml.fromstring((site[0] / "export.html").read_text())
    appendix = tree.xpath("//div[@class='appendix']")
    assert len(appendix) == 1 and appendix[0].xpath("./h1")[0].text_content() == "Appendix"
    style = tree.xpath("//style")[0].text
    assert re.search(r"\.appendix \{ break-before: page; \}", style)
    # the pilot's page before it: verdict, go/no-go, map, profile, findings, limits, in order
    heads = [h.text_content() for h in tree.xpath("//body/h2")]
    assert heads[0] == "Go / no-go" and heads[1].startswith("Findings")
    alts = [i.get("alt") for i in tree.xpath("//body/figure/img")]
    assert alts == ["map of the track", "dive profile"]
    assert tree.xpath("//body/div[@class='keep']/h2")[0].text_content().startswith(
        "Vehicle limits used")


def test_forced_exports_are_marked(full, failing):
    from auvmission.predive.report import _banner

    mark = full["tree"].xpath("//div[contains(@class, 'verdict')]/span[@class='forced']")
    assert mark and mark[0].text_content().startswith("FORCED EXPORT: written with --force")
    assert not lhtml.fromstring(failing[0]).xpath("//*[@class='forced']")
    said = _banner({"verdict": "FAIL", "errors": 2, "warnings": 0}, "uploaded despite 2 errors")
    assert "uploaded despite 2 errors" in said


# ------------------------------------------------------------------------------ the appendix
def test_waypoint_table_numbers_waypoints_as_the_vehicle(full):
    from auvmission.vehicle.payload import leg_imaging

    m, tree = full["mission"], full["tree"]
    rows = tree.xpath("//table[@class='waypoints']//tr[@data-wp]")
    assert len(rows) == len(m.waypoints)
    cam = leg_imaging(m, full["vehicle"])
    for k, (w, r) in enumerate(zip(m.waypoints, rows)):
        cells = [text_of(td) for td in r.xpath("./td")]
        assert cells[0] == ("-" if w.item is None else str(w.item))
        assert cells[1] == str(k) and cells[2] == w.kind
        assert cells[3] == f"{w.lat:.6f}" and cells[4] == f"{w.lon:.6f}"
        assert cells[5].startswith(w.mode), (cells[5], w.mode)
        if w.mode == "depth":
            assert shown_as(cells[5].split()[1], w.depth_m) and cells[5].endswith(" m")
        assert cells[7] == ("on" if cam[k] else "off")
    # the findings carry the same item numbers
    items = {str(w.item) for w in m.waypoints if w.item is not None}
    for r in tree.xpath("//table[@class='findings']//tr[@data-finding]"):
        item = r.xpath("./td")[2].text_content()
        assert item in items or item.startswith("wp ") or item == "", item


def test_files_recorded_by_name_and_sha256(full):
    tree = full["tree"]
    page = tree.text_content()
    v = full["vehicle"]
    files = tree.xpath("//table[@class='files']")[0].text_content()
    assert Path(v.source).name in files and sha256_file(v.source) in files
    assert str(Path(v.source).resolve()) not in page and str(Path(v.source).parent) not in page
    assert "no-go zone: north pier" in files and "no-go zone: far wreck" in files
    assert files.count(sha256_file(full["zones_file"])) == 2
    assert "operating area" in files and sha256_file(full["area_file"]) in files


# ------------------------------------------------------------------------------ the figures
@pytest.fixture(scope="module")
def figures(full):
    """The report's two figures, kept open: ``{"map": fig, "profile": fig}``."""
    from auvmission import plot
    from auvmission.predive import report as rp

    kept = {}
    real = plot._save

    def keep(fig, path, overwrite, **kw):
        kept["map" if any(a.get_aspect() == 1.0 for a in fig.axes) else "profile"] = fig
        return real(fig, path, overwrite, **kw)

    plot._save = keep
    try:
        from unittest import mock

        with mock.patch.object(plot._plt(), "close", lambda *a, **k: None):
            rp.render(full["report"], full["bathy"], full["vehicle"], full["field"],
                      mission_path=full["bad"], mission=full["mission"], launch=full["launch"],
                      recover=full["recover"])
    finally:
        plot._save = real
    assert set(kept) == {"map", "profile"}
    return kept


def _labels(fig):
    return [t.get_text() for ax in fig.axes for t in ax.texts]


def _numbers_in(labels):
    out = set()
    for lab in labels:
        for part in lab.split(","):
            part = part.strip()
            if re.fullmatch(r"\d+-\d+", part):
                a, b = map(int, part.split("-"))
                out |= set(range(a, b + 1))
            elif part.isdigit():
                out.add(int(part))
    return out


def test_findings_numbered_on_the_map_and_the_profile(full, figures):
    fs = full["report"].findings
    on_map = {n for n, f in enumerate(fs, start=1) if f.easting is not None}
    on_profile = {n for n, f in enumerate(fs, start=1) if f.along_track_m is not None}
    assert on_map and on_profile
    assert _numbers_in(_labels(figures["map"])) >= on_map
    assert _numbers_in(_labels(figures["profile"])) == on_profile


def test_the_map_frames_the_zones_near_the_track_and_names_them(full, figures):
    from auvmission.plot import map_frame

    fig = figures["map"]
    ax = [a for a in fig.axes if a.get_aspect() == 1.0][0]
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    near, far = full["field"].zones
    nb, fb = near.geometry.bounds, far.geometry.bounds
    assert x0 <= nb[0] and nb[2] <= x1 and y0 <= nb[1] and nb[3] <= y1  # all of the near zone
    assert fb[0] > x1 or fb[1] > y1  # not the zone 3 km away
    assert "north pier" in _labels(fig) and "far wreck" not in _labels(fig)
    a = full["field"].area.bounds
    assert x0 <= a[0] and a[2] <= x1  # the operating area's boundary near the track
    # the frame is the axes' shape: nothing cut, nothing stretched
    f = map_frame(np.array([[0.0, 0.0], [1000.0, 10.0]]))
    assert f[0] < 0 and f[1] > 1000 and (f[3] - f[2]) / (f[1] - f[0]) > 0.3


def test_legends_sit_outside_the_axes_and_text_prints_at_7pt(figures):
    from auvmission.plot import MM

    for name, fig in figures.items():
        fig.canvas.draw()
        r = fig.canvas.get_renderer()
        legends = [lg for lg in fig.legends] + [a.get_legend() for a in fig.axes
                                                if a.get_legend() is not None]
        assert legends, name
        data_axes = [a for a in fig.axes if a.get_xlabel() or a.get_ylabel()]
        for lg in legends:
            box = lg.get_window_extent(r)
            for ax in data_axes:
                assert not box.overlaps(ax.get_window_extent(r)), (name, ax.get_ylabel())
        w_mm = fig.get_figwidth() / MM
        assert w_mm <= 190, (name, w_mm)
        for t in fig.findobj(lambda a: hasattr(a, "get_fontsize") and hasattr(a, "get_text")):
            if t.get_visible() and t.get_text().strip():
                assert t.get_fontsize() >= 7.0, (name, t.get_text(), t.get_fontsize())
        from auvmission import plot

        plot._plt().close(fig)
