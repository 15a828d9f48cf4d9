import dataclasses

import pytest

from auvmission import formats
from auvmission.core.errors import InputError, MissionFormatError, OutputExistsError, VehicleError
from auvmission.vehicle.profile import load_vehicle

from mission_samples import DATA, assert_same_mission, random_mission


def test_registry_entries():
    assert set(formats.FORMATS) == {"cola2", "cola2-v1", "mavlink", "qgc-plan", "csv", "geojson", "kml"}
    for f in formats.FORMATS.values():
        assert callable(f.write_text) and callable(f.read_text) and f.extensions


def test_format_for_order_fmt_extension_vehicle():
    sparus, rov = load_vehicle("sparus2"), load_vehicle("bluerov2")
    assert formats.format_for("dive.xml", "csv", sparus) == "csv"
    assert formats.format_for("dive.xml", None, None) == "cola2"
    assert formats.format_for("dive.waypoints", None, sparus) == "mavlink"
    assert formats.format_for("dive.plan", None, None) == "qgc-plan"
    assert formats.format_for("dive.geojson", None, None) == "geojson"
    assert formats.format_for("dive", None, rov) == "mavlink"
    assert formats.format_for("dive.bin", None, sparus) == "cola2"
    old = dataclasses.replace(sparus, default_format="cola2-v1")
    assert formats.format_for("dive.xml", None, old) == "cola2-v1"
    with pytest.raises(MissionFormatError, match="unknown mission format"):
        formats.format_for("dive.xml", "kmz", None)
    with pytest.raises(MissionFormatError, match="cannot tell"):
        formats.format_for("dive.bin", None, None)


def test_write_is_atomic_and_never_overwrites(tmp_path):
    m = random_mission(0, modes=("depth",))
    p = tmp_path / "dive.xml"
    assert formats.write(m, p) == "cola2"
    first = p.read_text()
    with pytest.raises(OutputExistsError):
        formats.write(random_mission(1, modes=("depth",)), p)
    assert p.read_text() == first
    formats.write(random_mission(1, modes=("depth",)), p, overwrite=True)
    assert p.read_text() != first
    assert sorted(x.name for x in tmp_path.iterdir()) == ["dive.xml"]


@pytest.mark.parametrize("ext", [".xml", ".waypoints", ".plan", ".csv", ".geojson", ".kml"])
def test_write_read_every_extension(tmp_path, ext):
    m = random_mission(5, modes=("depth",))
    path = tmp_path / f"m{ext}"
    name = formats.write(m, path, vehicle=load_vehicle("bluerov2") if ext in (".waypoints", ".plan") else None)
    back = formats.read(path)
    assert back.source_format == name
    assert_same_mission(m, back)


def test_read_sniffs_unknown_extensions(tmp_path):
    m = random_mission(6, modes=("depth",))
    for fmt in formats.FORMATS:
        p = tmp_path / f"{fmt}.txt"
        p.write_text(formats.write_text(m, fmt))
        assert formats.read(p).source_format == fmt
    plan = tmp_path / "qgc.json"
    plan.write_text(formats.write_text(m, "qgc-plan"))
    assert formats.read(plan).source_format == "qgc-plan"


def test_refuses_what_the_vehicle_cannot_fly(tmp_path):
    m = random_mission(7, modes=("altitude",))
    generic = load_vehicle("generic")
    with pytest.raises(VehicleError, match="depths only"):
        formats.write(m, tmp_path / "a.csv", vehicle=generic)
    with pytest.raises(VehicleError, match="terrain frame"):
        formats.write(m, tmp_path / "a.waypoints", vehicle=dataclasses.replace(
            load_vehicle("bluerov2"), altitude_mode=True))
    assert not list(tmp_path.iterdir())
    formats.write(m, tmp_path / "a.xml", vehicle=load_vehicle("sparus2"))


def test_read_errors(tmp_path):
    with pytest.raises(InputError, match="no such"):
        formats.read(tmp_path / "missing.xml")
    p = tmp_path / "x.bin"
    p.write_bytes(b"\xff\xfe\x00junk")
    with pytest.raises(MissionFormatError, match="UTF-8"):
        formats.read(p)
    q = tmp_path / "x.dat"
    q.write_text("hello")
    with pytest.raises(MissionFormatError, match="cannot tell"):
        formats.read(q)
    truncated = tmp_path / "t.waypoints"
    truncated.write_text((DATA / "pymavlink_saved.waypoints").read_text()[:200])
    with pytest.raises(MissionFormatError, match="line"):
        formats.read(truncated)


def test_vehicle_formats_are_the_registry_formats_vehicles_load():
    from auvmission import formats
    from auvmission.vehicle.profile import KNOWN_FORMATS

    assert set(KNOWN_FORMATS) == {n for n, f in formats.FORMATS.items() if f.vehicle_loads}
