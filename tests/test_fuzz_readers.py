"""Fuzzing the readers: whatever a mutated file holds, a reader returns or raises one of our typed
errors (:class:`~auvmission.core.errors.AuvMissionError`), one line long, and returns quickly.

The seeds are valid files written by our own writers (a mission in every format, a ``.plan`` with
a geofence and a rally point) and the shipped samples (``samples/duxbury_no_go.geojson``, the
vehicle profiles). Hypothesis mutates them structurally: JSON is parsed and its nodes replaced
(other JSON values, NaN/Infinity tokens, huge numbers, deep nesting), deleted, duplicated,
wrapped or renamed; XML elements are dropped, duplicated, moved, renamed or given junk text,
comments and entities; the lines and fields of ``.waypoints`` and CSV files are replaced,
dropped, duplicated and their characters flipped; TOML values change type and magnitude; then
any file may be truncated or get bytes that are not UTF-8.

Runs are deterministic (``derandomize``, no example database). ``AUVMISSION_FUZZ_EXAMPLES=n``
runs n examples per test instead (a longer hunt, e.g. 2000, before a release).
"""

from __future__ import annotations

import copy
import datetime as dt
import json
import math
import os
import signal
import threading
import time
import tomllib
from contextlib import contextmanager
from functools import cache
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lxml import etree

from auvmission import formats
from auvmission.core.errors import AuvMissionError
from auvmission.formats.lint import lint_file
from auvmission.formats.mavlink import plan_recovery_point
from auvmission.motion.field import (field_geometry, plan_geofence_field, read_area, read_zones,
                                     FieldGeometry, Zone)
from auvmission.vehicle.profile import load_vehicle
from formats.mission_samples import CRS, random_mission

ROOT = Path(__file__).resolve().parents[1]
#: Examples per test (per seed where a test is parametrised by seed).
EXAMPLES = int(os.environ.get("AUVMISSION_FUZZ_EXAMPLES", "0")) or None
#: A reader still running after this long hangs (the test fails; each call takes milliseconds).
CALL_LIMIT_S = 10.0


def fuzz(n):
    """The settings of every fuzz test: ``n`` examples, deterministic, no database, a deadline
    far above a reader's milliseconds (a loaded machine must not make it flaky)."""
    return settings(max_examples=EXAMPLES or n, deadline=dt.timedelta(seconds=5),
                    derandomize=True, database=None, print_blob=False,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


# ---------------------------------------------------------------------- calling a reader
class _Hang(BaseException):
    """A reader that did not return within :data:`CALL_LIMIT_S` (not an Exception, so that no
    reader's ``except Exception`` can turn it into a typed error)."""


@contextmanager
def _time_limit(seconds):
    usable = (hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()
              and signal.getitimer(signal.ITIMER_REAL)[0] == 0)  # never replace someone's alarm
    if not usable:
        yield
        return

    def hang(signum, frame):
        raise _Hang(f"the reader still runs after {seconds:g} s")

    old = signal.signal(signal.SIGALRM, hang)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def check(fn, *args, **kwargs):
    """Call a reader: it returns, or raises an AuvMissionError whose message is one non-empty
    line; any other exception fails the test (Hypothesis then shows the smallest file that
    raises it)."""
    t0 = time.perf_counter()
    try:
        with _time_limit(CALL_LIMIT_S):
            fn(*args, **kwargs)
    except AuvMissionError as exc:
        msg = str(exc)
        assert msg.strip(), f"{fn.__name__} raised {type(exc).__name__} without a message"
        assert "\n" not in msg, f"{fn.__name__}: the message is not one line: {msg!r}"
    took = time.perf_counter() - t0
    assert took < CALL_LIMIT_S, f"{fn.__name__} took {took:.1f} s"


# ---------------------------------------------------------------------- seeds
@cache
def seeds() -> dict:
    """name -> (text, extension) of every seed file."""
    from shapely.geometry import box

    mixed = random_mission(11, n=7, modes=("depth", "altitude"), mid_surface=True,
                           extra_transits=True)
    deep = random_mission(5, n=6, modes=("depth",), mid_surface=True)
    for m in (mixed, deep):  # imaged survey legs: COLA2 actions, MAVLink camera commands...
        for i, w in enumerate(m.waypoints):
            w.imaging = i > 0 and w.kind == "survey"
    sparus, camera = load_vehicle("sparus2"), load_vehicle("bluerov2-camera")
    zones_file = ROOT / "samples" / "duxbury_no_go.geojson"
    zones = read_zones(zones_file, CRS)
    x0, y0, x1, y1 = zones[0].geometry.union(zones[1].geometry).bounds
    area = box(x0 - 500, y0 - 500, x1 + 500, y1 + 500).difference(
        box(x0 - 400, y0 - 400, x0 - 300, y0 - 300))  # with a hole (an exclusion polygon)
    fg = FieldGeometry(CRS, area=area, zones=tuple(zones), buffer_m=5.0)
    w = deep.waypoints[-1]
    plan = json.loads(formats.write_text(deep, "qgc-plan", camera, field=fg,
                                         recover=(w.lat, w.lon)))
    plan["geoFence"]["circles"].append({"circle": {"center": [42.2400, -70.7000], "radius": 40.0},
                                        "inclusion": False, "version": 1})
    # zones as our own field record writes them: a MultiPolygon with a hole, in a collection
    multi = FieldGeometry(CRS, zones=(Zone("both", zones[0].geometry.union(
        zones[1].geometry.buffer(20.0)).union(area.difference(area.buffer(-50.0)))),)).to_record()
    collection = {"type": "Feature", "properties": {"name": "both"},
                  "geometry": {"type": "GeometryCollection",
                               "geometries": [multi["zones"][0]["geometry"],
                                              json.loads(zones_file.read_text())["features"][0]
                                              ["geometry"]]}}
    return {
        "geojson": (formats.write_text(mixed, "geojson"), ".geojson"),
        "kml": (formats.write_text(mixed, "kml"), ".kml"),
        "cola2": (formats.write_text(mixed, "cola2", sparus), ".xml"),
        "cola2-v1": (formats.write_text(mixed, "cola2-v1"), ".xml"),
        "waypoints": (formats.write_text(deep, "mavlink", camera), ".waypoints"),
        "plan": (json.dumps(plan, indent=4), ".plan"),
        "csv": (formats.write_text(mixed, "csv"), ".csv"),
        "csv-utm": (formats.write_text(mixed, "csv", crs="utm"), ".csv"),
        "zones": (zones_file.read_text(), ".geojson"),
        "zones-collection": (json.dumps(collection), ".geojson"),
        "sparus2": ((ROOT / "vehicles" / "sparus2.toml").read_text(), ".toml"),
        "bluerov2-camera": ((ROOT / "vehicles" / "bluerov2-camera.toml").read_text(), ".toml"),
    }


#: The names of :func:`seeds` (known before the seeds are made, when the tests are collected).
SEEDS = ("geojson", "kml", "cola2", "cola2-v1", "waypoints", "plan", "csv", "csv-utm", "zones",
         "zones-collection", "sparus2", "bluerov2-camera")


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


def _write(folder, data: bytes, ext: str) -> Path:
    p = folder / f"fuzzed{ext}"
    p.write_bytes(data)
    return p


# ---------------------------------------------------------------------- values
#: Strings that mean something to one reader or another, or to float() and int().
JUNK = ["", " ", "nan", "NaN", "inf", "-inf", "Infinity", "1e999", "-1e999", "1e-400", "0", "-0",
        "-1", "1", "2", "3", "10", "16", "21", "178", "1.5", "0x10", "1_000", "\u0661\u0662",
        "True", "true", "False", "false", "None", "null", "depth", "altitude", "surface",
        "survey", "transit", "start", "end", "section", "goto", "park", "waypoint", "Plan",
        "SimpleItem", "ComplexItem", "Feature", "FeatureCollection", "Polygon", "MultiPolygon",
        "GeometryCollection", "Point", "LineString", "EPSG:4326", "EPSG:32619", "EPSG:4978",
        "EPSG:5773", "EPSG:3857", "EPSG:32661", "EPSG:4269", "+proj=geocent", "utm", "latlon",
        "cola2", "cola2-v1", "mavlink", "qgc-plan", "csv", "geojson", "actions", "autopilot",
        "interval", "none", "mission", "DO_SET_CAM_TRIGG_DIST", "\ufeff", "\u00e9", "\u2028",
        "a" * 300, "9" * 400, "1." + "0" * 30 + "1", "9" * 30 + ".5", "1.0e999", "-1.5e400", "1e308"]
#: Raw tokens put into a file where one of these strings was (JSON and TOML cannot say them).
TOKENS = {"@@BIGINT@@": "1" + "0" * 5000, "@@BIG@@": "1" + "0" * 400, "@@HUGE@@": "1e999",
          "@@NAN@@": "NaN", "@@NEGINF@@": "-Infinity", "@@TINY@@": "1e-400",
          "@@DEEP@@": "[" * 5000 + "]" * 5000, "@@DEEPOBJ@@": '{"a":' * 3000 + "1" + "}" * 3000}
NUMBERS = [0, -1, 1, 2, 3, 7, 10, 16, 21, 178, 2 ** 31, -2 ** 63, 10 ** 20, 10 ** 400, -90.0001,
           90.0001, -180.0001, 180.0001, 90.0, -180.0, 1e308, -1e308, 5e-324, -0.0, 0.5]

#: Values at the edges of what a number can be, for any node.
EXTREMES = [10 ** 400, -10 ** 400, 1e308, -1e308, math.nan, math.inf, -math.inf, 5e-324, -0.0,
            True, None, "@@BIGINT@@", "@@DEEP@@", ""]
junk_text = st.one_of(st.sampled_from(JUNK), st.text(max_size=8))
junk_number = st.one_of(st.sampled_from(NUMBERS), st.integers(),
                        st.floats(allow_nan=True, allow_infinity=True))


def _leaves(toml: bool):
    base = [junk_number, junk_text, st.booleans(), st.sampled_from(list(TOKENS))]
    if toml:  # TOML has dates and times, and no null
        return st.one_of(*base, st.datetimes(), st.dates(), st.times())
    return st.one_of(st.none(), *base)


def _values(keys, toml=False):
    return st.recursive(_leaves(toml), lambda kids: st.one_of(
        st.lists(kids, max_size=4),
        st.dictionaries(st.sampled_from(keys) | st.text(max_size=4), kids, max_size=3)),
        max_leaves=6)


def _keys_of(doc) -> list:
    out, todo = set(), [doc]
    while todo:
        node = todo.pop()
        if isinstance(node, dict):
            out.update(str(k) for k in node)
            todo.extend(node.values())
        elif isinstance(node, list):
            todo.extend(node)
    return sorted(out) or ["type"]


# ---------------------------------------------------------------------- mutating trees
def _pick(draw, doc) -> list:
    """A path to a node of ``doc``, any node as likely as any other (most are the leaves: the
    numbers and strings the readers check)."""
    paths, todo = [], [[]]
    while todo:
        path = todo.pop()
        paths.append(path)
        node = _get(doc, path)
        if isinstance(node, dict):
            todo.extend(path + [k] for k in node)
        elif isinstance(node, list):
            todo.extend(path + [i] for i in range(len(node)))
    return paths[draw(st.integers(0, len(paths) - 1))]


def _get(doc, path):
    for k in path:
        doc = doc[k]
    return doc


def _mutate_tree(draw, doc, values, keys):
    """``doc`` with one node replaced, deleted, duplicated, wrapped, renamed, retyped..."""
    path = _pick(draw, doc)
    node = _get(doc, path)
    parent = _get(doc, path[:-1]) if path else None
    if isinstance(node, (dict, list)):  # the structure
        op = draw(st.sampled_from(["replace", "delete", "delete", "duplicate", "empty", "wrap",
                                   "unwrap", "rename", "add_key", "reverse", "extreme"]))
    else:  # a value: mostly another value of the edges of its kind, or of another kind
        op = draw(st.sampled_from(["extreme", "extreme", "extreme", "replace", "replace", "scale",
                                   "retype", "delete", "wrap", "rename"]))

    def put(v):
        nonlocal doc
        if parent is None:
            doc = v
        else:
            parent[path[-1]] = v

    if op == "replace":
        put(draw(values))
    elif op == "extreme":
        put(draw(st.sampled_from(EXTREMES)))
    elif op == "delete" and parent is not None:
        del parent[path[-1]]
    elif op == "duplicate" and isinstance(parent, list):
        parent.insert(path[-1], copy.deepcopy(node))
    elif op == "empty":
        put(draw(st.sampled_from([{}, [], "", 0])))
    elif op == "wrap":
        put([node])
    elif op == "unwrap" and isinstance(node, (list, dict)) and node:
        put(node[0] if isinstance(node, list) else next(iter(node.values())))
    elif op == "rename" and isinstance(parent, dict):
        new = draw(st.sampled_from(keys) | st.text(max_size=4))
        del parent[path[-1]]
        parent[new] = node
    elif op == "add_key" and isinstance(node, dict):
        node[draw(st.sampled_from(keys) | st.text(max_size=4))] = draw(values)
    elif op == "reverse" and isinstance(node, list):
        node.reverse()
    elif op == "scale" and isinstance(node, (int, float)) and not isinstance(node, bool):
        factor = draw(st.sampled_from([-1, 0, 10, 1e6, 1e300, -1e300, 1e-300, 10 ** 30]))
        try:
            put(node * factor)
        except OverflowError:  # an integer beyond any float, times a float
            put(-node)
    elif op == "retype":  # the same value, another type: "3" for 3, 1 for true, [3] for "3"...
        if isinstance(node, bool):
            put(int(node))
        elif isinstance(node, (int, float)):
            put(str(node))
        elif isinstance(node, str):
            try:
                put(float(node))
            except ValueError:
                put(len(node))
        elif node is None:
            put(draw(st.sampled_from(["null", 0, False])))
    else:
        put(draw(values))
    return doc


def _tokens(text: str) -> str:
    for key, raw in TOKENS.items():
        text = text.replace(json.dumps(key), raw)
    return text


@st.composite
def finished(draw, text: str) -> bytes:
    """``text`` as the bytes of a file, maybe truncated or with bytes that are not UTF-8."""
    data = text.encode("utf-8")
    op = draw(st.sampled_from(["none"] * 12 + ["truncate", "truncate", "byte", "bom", "crlf",
                                                "utf16", "nul"]))
    if op == "truncate":
        data = data[:draw(st.integers(0, len(data)))]
    elif op == "byte":
        i = draw(st.integers(0, len(data)))
        data = data[:i] + draw(st.sampled_from([b"\xff", b"\xc3", b"\xed\xa0\x80", b"\x80"])) \
            + data[i:]
    elif op == "bom":
        data = b"\xef\xbb\xbf" + data
    elif op == "crlf":
        data = data.replace(b"\n", b"\r\n")
    elif op == "utf16":
        data = text.encode("utf-16")
    elif op == "nul":
        i = draw(st.integers(0, len(data)))
        data = data[:i] + b"\x00" + data[i:]
    return data


@st.composite
def mutated_json(draw, text: str) -> bytes:
    doc = json.loads(text)
    keys = _keys_of(doc)
    values = _values(keys)
    for _ in range(draw(st.integers(1, 3))):
        doc = _mutate_tree(draw, doc, values, keys)
    out = _tokens(json.dumps(doc, indent=draw(st.sampled_from([None, 1]))))
    return draw(finished(out))


# ---------------------------------------------------------------------- mutating XML
def _xml_text(el, value):
    try:
        el.text = value
    except ValueError:  # lxml refuses control characters: the file stays as it was
        pass


@st.composite
def mutated_xml(draw, text: str) -> bytes:
    root = etree.fromstring(text.encode("utf-8"))
    tags = sorted({el.tag for el in root.iter() if isinstance(el.tag, str)})
    entity = False
    for _ in range(draw(st.integers(1, 3))):
        els = list(root.iter())
        el = els[draw(st.integers(0, len(els) - 1))]
        parent = el.getparent()
        op = draw(st.sampled_from(["drop", "drop", "duplicate", "text", "text", "tag", "attr",
                                   "move", "comment", "clear", "entity", "tail"]))
        if op == "drop" and parent is not None:
            parent.remove(el)
        elif op == "duplicate" and parent is not None:
            parent.insert(parent.index(el), copy.deepcopy(el))
        elif op == "text":
            _xml_text(el, draw(junk_text))
        elif op == "tag" and isinstance(el.tag, str):
            new = draw(st.sampled_from(tags + ["junk", "version", "mission_step", "maneuver"]))
            el.tag = new if "}" in el.tag or "}" not in new else new.split("}")[1]
        elif op == "attr" and isinstance(el.tag, str):
            try:
                el.set(draw(st.sampled_from(["type", "name", "junk"])), draw(junk_text))
            except ValueError:
                pass
        elif op == "move" and parent is not None:
            others = [o for o in root.iter() if o is not el and el not in o.iterancestors()
                      and isinstance(o.tag, str)]
            parent.remove(el)
            if others:
                others[draw(st.integers(0, len(others) - 1))].append(el)
        elif op == "comment" and isinstance(el.tag, str):
            el.insert(draw(st.integers(0, len(el))), etree.Comment("fuzz"))
        elif op == "clear" and isinstance(el.tag, str):
            el.clear()
        elif op == "entity" and isinstance(el.tag, str):
            el.append(etree.Entity("lol9"))
            entity = True
        elif op == "tail":
            try:
                el.tail = draw(junk_text)
            except ValueError:
                pass
    out = etree.tostring(root, encoding="unicode")
    if entity or draw(st.booleans()):
        # a declaration, then maybe entities that expand to gigabytes (the readers must not)
        lol = "".join(f'<!ENTITY lol{i + 1} "' + f"&lol{i};" * 10 + '">' for i in range(9))
        dtd = f'<!DOCTYPE {etree.QName(root).localname} [<!ENTITY lol0 "lol">{lol}]>\n'
        out = draw(st.sampled_from(['<?xml version="1.0" encoding="UTF-8"?>\n',
                                    '<?xml version="1.0" encoding="UTF-16"?>\n',
                                    '<?xml version="1.0" encoding="ISO-8859-1"?>\n', ""])) \
            + (dtd if entity else "") + out
    return draw(finished(out))


# ---------------------------------------------------------------------- mutating text
@st.composite
def mutated_lines(draw, text: str, sep: str) -> bytes:
    lines = text.split("\n")
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, max(len(lines) - 1, 0)))
        op = draw(st.sampled_from(["field", "field", "field", "del_field", "add_field",
                                   "del_line", "dup_line", "swap", "insert", "flip", "flip",
                                   "insert_char", "delete_char", "separator", "blank", "comment"]))
        if not lines:
            lines = [""]
        line = lines[i]
        fields = line.split(sep)
        j = draw(st.integers(0, max(len(fields) - 1, 0)))
        if op == "field":
            fields[j] = draw(st.one_of(junk_text, junk_number.map(str), st.sampled_from(
                ["1.0e999", "-1.5e400", "nan", "inf", "1e999", "1" * 5000, "-0", "0.5", "0x10",
                 "", '"', '"a,b"', "\t"])))
            lines[i] = sep.join(fields)
        elif op == "del_field":
            del fields[j]
            lines[i] = sep.join(fields)
        elif op == "add_field":
            fields.insert(j, draw(junk_text))
            lines[i] = sep.join(fields)
        elif op == "del_line":
            del lines[i]
        elif op == "dup_line":
            lines.insert(i, line)
        elif op == "swap":
            k = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[k] = lines[k], lines[i]
        elif op == "insert":
            lines.insert(i, draw(st.one_of(junk_text, st.just("x" * 200_000))))
        elif op in ("flip", "insert_char", "delete_char"):
            k = draw(st.integers(0, len(line)))
            c = draw(st.sampled_from(list("0123456789.-+eE,\t \"#;|x") + ["\r", "\x00", "\u00a0"]))
            if op == "flip":
                lines[i] = line[:k] + c + line[k + 1:]
            elif op == "insert_char":
                lines[i] = line[:k] + c + line[k:]
            else:
                lines[i] = line[:k] + line[k + 1:]
        elif op == "separator":
            lines[i] = line.replace(sep, draw(st.sampled_from([" ", ";", ",", "\t", "  "])))
        elif op == "blank":
            lines.insert(i, "")
        elif op == "comment":
            lines.insert(i, "# fuzz")
    return draw(finished("\n".join(lines)))


# ---------------------------------------------------------------------- mutating TOML
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else "inf" if v == math.inf else "-inf" \
            if v == -math.inf else repr(v)
    if isinstance(v, (dt.datetime, dt.date, dt.time)):
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(x)}"
                               for k, x in v.items()) + "}"
    return json.dumps(str(v), ensure_ascii=False)


def toml_text(doc) -> str:
    """TOML of ``doc``: its tables as [sections], everything else inline."""
    if not isinstance(doc, dict):
        return _toml_value(doc) + "\n"
    top = [f"{json.dumps(str(k))} = {_toml_value(v)}" for k, v in doc.items()
           if not isinstance(v, dict)]
    for k, v in doc.items():
        if isinstance(v, dict):
            top.append(f"\n[{json.dumps(str(k))}]")
            top += [f"{json.dumps(str(a))} = {_toml_value(b)}" for a, b in v.items()]
    return "\n".join(top) + "\n"


@st.composite
def mutated_toml(draw, text: str) -> bytes:
    if draw(st.integers(0, 3)) == 0:  # the text itself: characters, lines, truncation
        return draw(mutated_lines(text, " = "))
    doc = tomllib.loads(text)
    keys = _keys_of(doc)
    values = _values(keys, toml=True)
    for _ in range(draw(st.integers(1, 3))):
        doc = _mutate_tree(draw, doc, values, keys)
    return draw(finished(_tokens(toml_text(doc))))


# ---------------------------------------------------------------------- the readers
def read_mission(path, fmt=None):
    """The mission file read, then checked against its format's rules, as ``validate`` does
    with a file the reader accepts (:func:`auvmission.predive.validate.validate_file`)."""
    mission = formats.read(path, fmt)
    lint_file(path, mission.source_format)


def read_every_way(path):
    """Every reader a JSON file can meet: as a mission, as --avoid and --area, as the geofence
    and the recovery point of a .plan."""
    check(read_mission, path)
    check(read_zones, path, CRS)
    check(read_area, path, CRS)
    check(field_geometry, CRS, area=str(path), avoid=[str(path)], buffer_m=5.0)
    check(plan_geofence_field, path, CRS)
    check(formats.get("qgc-plan").geofence, path, CRS, 3.0)
    check(plan_recovery_point, path)


# ---------------------------------------------------------------------- the tests
@pytest.mark.parametrize("name", SEEDS)
def test_seeds_are_read(folder, name):
    """The seeds are valid: every mutation starts from a file the readers accept."""
    text, ext = seeds()[name]
    p = _write(folder, text.encode("utf-8"), ext)
    if ext == ".toml":
        load_vehicle(p)
    elif name.startswith("zones"):
        assert read_zones(p, CRS)
    else:
        assert formats.read(p).waypoints
    if name == "plan":
        fg = plan_geofence_field(p, CRS)
        assert fg.area is not None and len(fg.zones) == 4  # the hole, two zones, the circle
        assert plan_recovery_point(p)[2] == 1


@pytest.mark.parametrize("name", ["geojson", "plan", "zones", "zones-collection"])
@fuzz(90)
@given(data=st.data())
def test_json_files(folder, name, data):
    text, ext = seeds()[name]
    raw = data.draw(mutated_json(text), label="file")
    ext = data.draw(st.sampled_from([ext, ".json"]), label="extension")
    read_every_way(_write(folder, raw, ext))


@pytest.mark.parametrize("name", ["cola2", "cola2-v1", "kml"])
@fuzz(150)
@given(data=st.data())
def test_xml_missions(folder, name, data):
    text, ext = seeds()[name]
    raw = data.draw(mutated_xml(text), label="file")
    p = _write(folder, raw, data.draw(st.sampled_from([ext, ".txt"]), label="extension"))
    check(read_mission, p)
    if name != "kml":
        check(read_mission, p, "cola2-v1" if name == "cola2" else "cola2")


@pytest.mark.parametrize("name, sep", [("waypoints", "\t"), ("csv", ","), ("csv-utm", ",")])
@fuzz(120)
@given(data=st.data())
def test_text_missions(folder, name, sep, data):
    text, ext = seeds()[name]
    raw = data.draw(mutated_lines(text, sep), label="file")
    p = _write(folder, raw, data.draw(st.sampled_from([ext, ".txt"]), label="extension"))
    check(read_mission, p)


@pytest.mark.parametrize("name", ["sparus2", "bluerov2-camera"])
@fuzz(150)
@given(data=st.data())
def test_vehicle_profiles(folder, name, data):
    text, _ = seeds()[name]
    raw = data.draw(mutated_toml(text), label="file")
    check(load_vehicle, _write(folder, raw, ".toml"))


# ---------------------------------------------------------------------- what the fuzzing found
def _json_edit(fn):
    def edit(text):
        doc = json.loads(text)
        fn(doc)
        return _tokens(json.dumps(doc))
    return edit


def _set(path, value):
    def fn(doc):
        node = doc
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
    return _json_edit(fn)


def _toml_set(key, value):
    return lambda text: "\n".join(f"{key} = {value}" if ln.split("=")[0].strip() == key else ln
                                  for ln in text.split("\n"))


_POINT = ["features", 2]
_HOME = ["mission", "plannedHomePosition"]
_PARAMS = ["mission", "items", 0, "params"]  # a NAV_WAYPOINT
_ENGCRS = 'ENGCRS["x",EDATUM["d"],CS[Cartesian,2],AXIS["x",east],AXIS["y",north],' \
          'LENGTHUNIT["metre",1]]'
#: (seed, how the file is changed, reader, a fragment of the message): each raised something
#: else than a typed error (or a message of several lines) before it was fixed.
FOUND = {
    "geojson-deep": ("geojson", lambda t: '{"type": ' + TOKENS["@@DEEP@@"] + "}", "read",
                     "nested too deeply"),
    "geojson-4301-digits": ("geojson", _set(["features", 1, "properties", "eta_s"], "@@BIGINT@@"),
                            "read", "a JSON number the reader refuses (Exceeds the limit"),
    "geojson-geometry-list": ("geojson", _set(_POINT + ["geometry"], [1, 2]), "read",
                              "features[2].geometry: not an object"),
    "geojson-depth-beyond-float": ("geojson", _set(_POINT + ["properties", "depth_m"], 10 ** 400),
                                   "read", "features[2].properties.depth_m: 10000"),
    "geojson-coordinate-beyond-float": ("geojson", _set(_POINT + ["geometry", "coordinates", 1],
                                                        10 ** 400), "read",
                                        "is not a latitude/longitude"),
    "geojson-coordinate-boolean": ("geojson", _set(_POINT + ["geometry", "coordinates", 0], True),
                                   "read", "features[2].geometry.coordinates: expected [lon, lat]"),
    "geojson-engineering-crs": ("geojson", _set(["features", 0, "properties", "crs"], _ENGCRS),
                                "read", "mission properties.crs: CRS 'ENGCRS"),
    "geojson-vehicle-number": ("geojson", _set(["features", 0, "properties", "vehicle"], 3),
                               "read", "mission properties.vehicle: 3 is not a string"),
    "kml-geocentric-crs": ("kml", lambda t: t.replace("<value>EPSG:32619<", "<value>EPSG:4978<"),
                           "read", "is a geocentric CRS"),
    "kml-nul": ("kml", lambda t: t.replace("<name>", "<name>\x00", 1), "read",
                "out of allowed range, line"),
    "cola2-nul": ("cola2", lambda t: t.replace("<version>", "<version>\x00", 1), "read",
                  "malformed XML (Invalid character: Char 0x0 out of allowed range, line"),
    "plan-deep": ("plan", lambda t: t.replace('"Plan"', TOKENS["@@DEEPOBJ@@"], 1), "read",
                  "nested too deeply"),
    "plan-deep-rally": ("plan", lambda t: t.replace('"Plan"', TOKENS["@@DEEPOBJ@@"], 1), "rally",
                        None),
    "plan-param-beyond-float": ("plan", _set(_PARAMS + [4], 10 ** 400), "read",
                                "mission.items[0].params: latitude, longitude or altitude is not "
                                "a finite number"),
    "plan-home-beyond-float": ("plan", _set(_HOME + [0], -10 ** 400), "read",
                               "mission.plannedHomePosition: (-inf, "),
    "plan-home-boolean": ("plan", _set(_HOME + [1], False), "read",
                          "mission.plannedHomePosition: expected [lat, lon, alt]"),
    "plan-rally-beyond-float": ("plan", _set(["rallyPoints", "points", 0, 0], 10 ** 400), "rally",
                                "rallyPoints.points[0]: (inf, "),
    "waypoints-seq-infinite": ("waypoints", lambda t: t.replace("\n1\t0\t", "\n1.0e999\t0\t", 1),
                               "read", "line 3: seq '1.0e999' is not a number"),
    "csv-long-field": ("csv", lambda t: t.replace("EPSG:4326", "x" * 200_000, 1), "read",
                       "line 2: not readable as CSV (field larger than field limit (131072))"),
    "csv-geocentric-crs": ("csv", lambda t: t.replace("EPSG:4326", "EPSG:4978"), "read",
                           "line 2: CRS 'EPSG:4978' is a geocentric CRS"),
    "toml-4301-digits": ("sparus2", _toml_set("max_depth_m", "1" + "0" * 5000), "vehicle",
                         "a number the TOML reader refuses (Exceeds the limit (4300 digits)"),
    "toml-deep": ("sparus2", _toml_set("actions", TOKENS["@@DEEP@@"]), "vehicle",
                  "nested too deeply"),
    "toml-latin-1": ("sparus2", lambda t: t.encode("utf-8").replace(b"Sparus II", b"Sparus \xe9"),
                     "vehicle", "not UTF-8 text (byte "),
    "toml-beyond-float": ("sparus2", _toml_set("max_depth_m", "1" + "0" * 400), "vehicle",
                          "key 'max_depth_m': inf is not a finite number"),
    "toml-field-of-view-underflow": ("bluerov2-camera", lambda t: _toml_set(
        "cruise_speed_m_s", "1e-300")(_toml_set("fov_along_deg", "1e-310")(t)), "vehicle",
        "fov_along_deg"),
}


@pytest.mark.parametrize("case", sorted(FOUND))
def test_what_the_fuzzing_found(folder, case):
    """Each file shape that once raised another exception: now a one-line typed error that
    names the file and what is wrong (``rally``: no recovery point, as for any unreadable
    file, the mission reader says why)."""
    name, edit, reader, fragment = FOUND[case]
    text, ext = seeds()[name]
    out = edit(text)
    p = _write(folder, out if isinstance(out, bytes) else out.encode("utf-8"), ext)
    fn = {"read": formats.read, "rally": plan_recovery_point, "vehicle": load_vehicle}[reader]
    if fragment is None:
        assert fn(p) == (None, None, 0)
        return
    with pytest.raises(AuvMissionError) as info:
        fn(p)
    msg = str(info.value)
    assert fragment in msg and str(p) in msg and "\n" not in msg, msg
