"""Formats own their capabilities: every registered format reads back what it writes within its
declared precision, nothing outside ``auvmission/formats`` compares format names, and the
vehicle loader takes its formats and camera controls from the registry."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from auvmission import formats
from auvmission.core.errors import VehicleError
from auvmission.formats._common import approx_distance_m
from auvmission.vehicle.profile import CAMERA_CONTROLS, KNOWN_FORMATS, load_vehicle

from mission_samples import random_mission

PKG = Path(formats.__file__).resolve().parent.parent
GENERIC = PKG.parent / "vehicles" / "generic.toml"


# ---------------------------------------------------------------------- round trip
@pytest.mark.parametrize("seed", [3, 4])
@pytest.mark.parametrize("name", list(formats.FORMATS))
def test_every_format_reads_back_what_it_writes(tmp_path, name, seed):
    """A mission with a descent transit, survey legs and a surfacing in the middle, in every
    vertical mode the format carries, written and read back: the same waypoints, positions
    within the format's ``precision_m`` and depths and altitudes within its
    ``depth_precision_m``."""
    f = formats.get(name)
    modes = tuple(m for m in ("depth", "altitude") if m in f.vertical_modes)
    assert modes, f"{name} carries neither depths nor altitudes"
    m = random_mission(seed, n=10, modes=modes, mid_surface="surface" in f.vertical_modes)
    assert {w.kind for w in m.waypoints} >= {"start", "transit", "survey", "end"}
    path = tmp_path / f"dive{f.extensions[0]}"
    assert formats.write(m, path, fmt=name) == name
    back = formats.read(path, fmt=name)
    assert back.source_format == name
    assert len(back.waypoints) == len(m.waypoints)
    for i, (a, b) in enumerate(zip(m.waypoints, back.waypoints)):
        assert (b.mode, b.kind) == (a.mode, a.kind), f"{name} waypoint {i}"
        off = approx_distance_m(a.lat, a.lon, b.lat, b.lon)
        assert off <= f.precision_m, f"{name} waypoint {i}: {off:.2e} m off"
        for attr in {"depth": ("depth_m",), "altitude": ("altitude_m",)}.get(a.mode, ()):
            want, got = getattr(a, attr), getattr(b, attr)
            assert abs(got - want) <= f.depth_precision_m, f"{name} waypoint {i}: {attr}"


def test_every_format_declares_its_capabilities():
    for name, f in formats.FORMATS.items():
        assert f.name == name and f.extensions and f.family
        assert set(f.vertical_modes) <= {"depth", "altitude", "surface"}
        assert 0 < f.precision_m <= 1e-3 and 0 < f.depth_precision_m <= 1e-3
        assert f.numbering_word
        assert set(f.camera_controls) <= set(CAMERA_CONTROLS)
        if f.vehicle_loads:  # a profile's payload has one of its camera controls
            assert f.camera_controls
            assert f.camera_default in f.camera_controls or (
                f.camera_default is None and f.camera_missing_fix)
        else:
            assert not f.camera_controls and not f.uploadable
        for fn in (f.sniff, f.lint, f.recovery_point, f.geofence, f.items_text):
            assert fn is None or callable(fn)


def test_each_format_sniffs_its_own_files(tmp_path):
    """The content decides where the extension does not: every format's own output is taken
    for that format, or (a format without a sniff, such as COLA2 v1) for one whose reader
    gives back that format."""
    m = random_mission(6, modes=("depth",))
    for name, f in formats.FORMATS.items():
        text = formats.write_text(m, name)
        guessed = formats.sniff(text)
        if f.sniff is not None:
            assert guessed == name
        p = tmp_path / f"{name}.txt"
        p.write_text(text)
        assert formats.read(p).source_format == name


# ---------------------------------------------------------------------- no names outside
def _format_names_compared(tree) -> list:
    """(line, name) of each string constant equal to a registered format name that is compared
    (``==``, ``!=``, ``in``, ``not in``, alone or in a tuple, list or set), used as a
    ``startswith``/``endswith`` prefix, or a key of a dict literal."""
    names = set(formats.FORMATS)

    def consts(node):
        items = node.elts if isinstance(node, (ast.Tuple, ast.List, ast.Set)) else [node]
        return [x for x in items if isinstance(x, ast.Constant) and x.value in names]

    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Compare):
            for side in (node.left, *node.comparators):
                out += consts(side)
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                and node.func.attr in ("startswith", "endswith", "removeprefix", "removesuffix"):
            for arg in node.args:
                out += consts(arg)
        elif isinstance(node, ast.Dict):
            out += [k for k in node.keys if k is not None and consts(k)]
        elif isinstance(node, ast.MatchValue):
            out += consts(node.value)
    return sorted((c.lineno, c.value) for c in out)


def test_no_format_name_is_compared_outside_the_formats_package():
    found = []
    for p in sorted(PKG.rglob("*.py")):
        rel = p.relative_to(PKG.parent)
        if rel.parts[1] == "formats":
            continue
        for line, name in _format_names_compared(ast.parse(p.read_text(), str(p))):
            found.append(f"{rel}:{line}: {name!r}")
    assert found == [], ("compared with a format name; ask the format's registry entry "
                         "(formats.get(name), formats.of(mission)) for the capability instead:\n"
                         + "\n".join(found))


def test_the_scan_finds_each_kind_of_comparison():
    src = ('a == "mavlink"\nb in ("cola2", "csv")\nc.startswith("cola2")\nd = {"kml": 1}\n'
           'e != "qgc-plan"\nf = "geojson"\n')
    assert _format_names_compared(ast.parse(src)) == [
        (1, "mavlink"), (2, "cola2"), (2, "csv"), (3, "cola2"), (4, "kml"), (5, "qgc-plan")]


# ---------------------------------------------------------------------- the vehicle loader
def test_vehicle_loader_knows_the_registry_formats():
    assert tuple(KNOWN_FORMATS) == formats.VEHICLE_FORMATS == tuple(
        n for n, f in formats.FORMATS.items() if f.vehicle_loads)


def _profile(tmp_path, fmt, camera_control=None):
    text = re.sub(r'(?m)^default_format = "csv".*$', f'default_format = "{fmt}"',
                  GENERIC.read_text())
    if camera_control is not None:
        text += f'camera_control = "{camera_control}"\n'
    p = tmp_path / f"{fmt}-{camera_control}.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("name", list(formats.FORMATS))
def test_a_profile_may_name_each_format_a_vehicle_loads(tmp_path, name):
    if formats.get(name).vehicle_loads:
        assert load_vehicle(_profile(tmp_path, name, "interval")).default_format == name
    else:
        with pytest.raises(VehicleError, match="unknown format"):
            load_vehicle(_profile(tmp_path, name, "interval"))


@pytest.mark.parametrize("name", formats.VEHICLE_FORMATS)
def test_the_camera_controls_a_profile_may_give_are_its_formats(tmp_path, name):
    f = formats.get(name)
    for control in CAMERA_CONTROLS:
        if control in f.camera_controls:
            continue
        with pytest.raises(VehicleError, match=f"{control!r} is not one a {name} vehicle has"):
            load_vehicle(_profile(tmp_path, name, control))
    v = load_vehicle(_profile(tmp_path, name, "interval"))
    assert v.format_entry is f and v.payload.camera_control == "interval"


# ---------------------------------------------------------------------- a format is one file
TRK = '''"""A one-line-per-waypoint track: lat lon depth (a format added as one file)."""
from ..mission.model import Mission
from ._common import Format


def write_text(mission, vehicle=None, **opts):
    return "TRK 1\\n" + "".join(f"{w.lat:.9f} {w.lon:.9f} {w.depth_m or 0.0:.4f}\\n"
                               for w in mission.waypoints)


def read_text(text, source="mission.trk"):
    rows = [line.split() for line in text.splitlines()[1:] if line.strip()]
    return Mission.from_lonlat([{"lat": float(a), "lon": float(b), "mode": "depth" if float(c) > 0
                                 else "surface", "depth_m": float(c)} for a, b, c in rows],
                               name="trk", source_format="trk")


FORMAT = Format("trk", (".trk",), "lat lon depth lines", write_text, read_text,
                family="csv", sniff=lambda head: head.startswith("TRK 1"), order=60,
                vertical_modes=("depth", "surface"), camera_controls=("interval", "none"),
                camera_default="none")
REGISTERED = (FORMAT,)
'''


def test_a_new_format_is_one_new_module(tmp_path):
    """A copy of the package with one more module in formats/ and nothing else edited: the
    registry lists it, its extension and its sniffing pick it, it writes and reads missions, and
    a vehicle profile may name it."""
    import shutil
    import subprocess
    import sys

    pkg = Path(formats.__file__).resolve().parent.parent
    shutil.copytree(pkg, tmp_path / "auvmission", ignore=shutil.ignore_patterns("__pycache__"))
    (tmp_path / "auvmission" / "formats" / "trk.py").write_text(TRK)
    code = (
        "import sys\n"
        "from auvmission import formats\n"
        "from auvmission.mission.model import Mission\n"
        "from auvmission.vehicle.profile import KNOWN_FORMATS\n"
        "assert formats.__file__.startswith(sys.argv[1]), formats.__file__\n"
        "m = Mission.from_lonlat([{'lat': 42.25, 'lon': -70.72, 'mode': 'surface'},\n"
        "                         {'lat': 42.251, 'lon': -70.72, 'mode': 'depth', 'depth_m': 12.5}])\n"
        "out = sys.argv[1] + '/dive.trk'\n"
        "formats.write(m, out)\n"
        "back = formats.read(out)\n"
        "text = open(out).read()\n"
        "print(list(formats.FORMATS)[-1], formats.format_for(out), formats.sniff(text),\n"
        "      back.source_format, back.waypoints[1].depth_m, 'trk' in KNOWN_FORMATS)\n"
    )
    res = subprocess.run([sys.executable, "-c", code, str(tmp_path)], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120,
                         env={"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"})
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["trk", "trk", "trk", "trk", "12.5", "True"]
