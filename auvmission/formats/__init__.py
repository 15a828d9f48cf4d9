"""Mission file formats: one registry keyed by format name and file extension.

Each entry of :data:`FORMATS` (a :class:`~auvmission.formats._common.Format`) has
``write_text(mission, vehicle=None, **opts) -> str``, ``read_text(text, source) -> Mission``,
``extensions``, ``options`` (the writer's keyword options) and the capabilities its module
declares: how its files are recognised, the rules of the vehicle's software it is checked
against, what it carries and how a vehicle flying it behaves. Code outside this package asks an
entry (:func:`get`, :func:`of`) for those instead of comparing format names, so that a format is
added with its module alone (its ``REGISTERED`` entries are found, :func:`_registered`). :func:`write` and :func:`read` add the
file handling: atomic writes that never replace a file without ``overwrite=True``, and readers
that name the line or element of any error.
"""

from __future__ import annotations

import importlib
import pkgutil
from pathlib import Path

from ..core.errors import InputError, MissionFormatError, VehicleError
from ..core.io import atomic_write
from ..mission.model import Mission
from . import _common

#: Modules of this package that hold no format of their own.
_NOT_FORMATS = ("lint",)


def _registered() -> dict:
    """Every entry of the package's format modules (their ``REGISTERED`` tuples), by name, in
    their declared ``order``: a new format is one new module, nothing to edit here."""
    entries = []
    for info in pkgutil.iter_modules(__path__):
        if info.name.startswith("_") or info.name in _NOT_FORMATS:
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        for f in getattr(module, "REGISTERED", ()):
            if not isinstance(f, _common.Format):
                raise TypeError(f"{module.__name__}.REGISTERED holds {f!r}, not a Format")
            entries.append(f)
    entries.sort(key=lambda f: (f.order, f.name))
    out = {}
    for f in entries:
        if f.name in out:
            raise TypeError(f"two mission formats are named {f.name!r}")
        out[f.name] = f
    return out


#: The formats by name, in their registry order. Where the content of a file is looked at
#: (:func:`sniff`), the first entry whose ``sniff`` accepts it is its format.
FORMATS = _registered()
#: Format of each extension when neither --format nor the vehicle decides (.xml: COLA2 v2).
EXTENSIONS = {}
for _name, _f in FORMATS.items():
    for _ext in _f.extensions:
        EXTENSIONS.setdefault(_ext, _name)
#: The formats a vehicle profile may give as its ``default_format`` (not the map formats).
VEHICLE_FORMATS = tuple(_name for _name, _f in FORMATS.items() if _f.vehicle_loads)


def _known() -> str:
    return ", ".join(FORMATS)


def get(fmt: str):
    """The registry entry of ``fmt`` (case-insensitive)."""
    name = str(fmt).strip().lower()
    if name not in FORMATS:
        raise MissionFormatError(f"unknown mission format {fmt!r}; choose one of {_known()}")
    return FORMATS[name]


def of(mission):
    """The registry entry of the format ``mission`` was read from; None for a mission made
    from a plan (or given a format name that is not registered)."""
    return FORMATS.get(str(getattr(mission, "source_format", None) or "").strip().lower())


def format_for(path, fmt=None, vehicle=None) -> str:
    """The format to write: ``fmt``, else the extension of ``path``, else the vehicle's default.

    An extension several formats share (``.xml``) goes to the vehicle's default format when that
    is one of them (``cola2-v1`` for a COLA2 3.x vehicle), else to the first registered.
    """
    if fmt:
        return get(fmt).name
    ext = Path(str(path)).suffix.lower() if path else ""
    if ext in EXTENSIONS:
        default = getattr(vehicle, "default_format", None) if vehicle is not None else None
        if default in FORMATS and ext in FORMATS[default].extensions:
            return default
        return EXTENSIONS[ext]
    if vehicle is not None and getattr(vehicle, "default_format", None):
        return get(vehicle.default_format).name
    raise MissionFormatError(
        f"{path}: cannot tell the mission format from the extension {ext or '(none)'!r}; give a "
        f"format (one of {_known()}) or use one of {', '.join(sorted(EXTENSIONS))}")


def check_vehicle_can_take(mission: Mission, fmt: str, vehicle) -> None:
    """Refuse (VehicleError, with the reason) a mission the vehicle's software cannot fly as ``fmt``.

    Altitude legs need ``[software] altitude_mode``, and ``terrain_frame`` in a format whose
    altitude legs are MAVLink frame 10 (``needs_terrain_frame``). Formats no vehicle loads (the
    map formats GeoJSON and KML) are never refused.
    """
    f = get(fmt)
    if vehicle is None or not f.vehicle_loads:
        return
    alt = [i for i, w in enumerate(mission.waypoints) if w.mode == "altitude"]
    if not alt:
        return
    if not getattr(vehicle, "altitude_mode", False):
        raise VehicleError(
            f"vehicle {vehicle.name} flies depths only ([software] altitude_mode = false) but the "
            f"mission has {len(alt)} altitude legs (first: waypoint {alt[0]}); make the mission "
            "in depth mode")
    if f.needs_terrain_frame and not getattr(vehicle, "terrain_frame", False):
        raise VehicleError(
            f"vehicle {vehicle.name} has no MAVLink terrain frame 10 ([software] terrain_frame = "
            f"false), which {f.name} needs for the mission's {len(alt)} altitude legs (first: "
            f"waypoint {alt[0]}); make the mission in depth mode")


def check_vehicle_loads(fmt: str, vehicle, given: bool = False, force: bool = False,
                        path=None) -> str | None:
    """Refuse (VehicleError) a format ``vehicle``'s software cannot load at all: one vehicles
    load (``vehicle_loads``) of another ``family`` than the vehicle's default format (COLA2 XML
    for an ArduSub vehicle). The map formats (``family == "map"``, never loaded by a vehicle)
    and the interchange tables (``interchange``: CSV) are always allowed. ``given``: the user named the format (``--format``); with ``force`` too
    it is allowed, and the warning to print is returned. None: nothing to say. ``path``: the
    file to be written, named in the message where its extension chose the format."""
    f = get(fmt)
    default = getattr(vehicle, "default_format", None) if vehicle is not None else None
    if not default or not f.vehicle_loads or f.family == "map" or f.interchange:
        return None
    own = get(default)
    if f.family == own.family:
        return None
    name = getattr(vehicle, "name", default)
    if given and force:
        return (f"{f.name} is a {f.family} format, which the {own.family} software of vehicle "
                f"{name} cannot load: written as asked (--format {f.name} --force); do not load "
                "it onto this vehicle")
    loads = [e for e in FORMATS.values() if e.vehicle_loads and e.family == own.family]
    exts = sorted({x for e in loads for x in e.extensions})
    maps = [e.name for e in FORMATS.values() if e.family == "map" or e.interchange]
    how = (f"--format {f.name}" if given else
           f"the extension of {path}" if path is not None else f"format {f.name}")
    raise VehicleError(
        f"vehicle {name} runs {own.family} software, which loads "
        f"{', '.join(e.name for e in loads)}: it cannot load {f.name} (a {f.family} format, "
        f"from {how}); write {' or '.join(exts)} (or --format {own.name})"
        + (f", a map or interchange format ({', '.join(maps)})" if maps else "")
        + f", or give --format {f.name} --force to write it anyway")


def write_text(mission: Mission, fmt: str, vehicle=None, **opts) -> str:
    f = get(fmt)
    unknown = sorted(set(opts) - set(f.options))
    if unknown:
        allowed = ", ".join(f.options) or "none"
        raise InputError(f"option {unknown[0]!r} does not apply to format {f.name} (its options: {allowed})")
    check_vehicle_can_take(mission, f.name, vehicle)
    return f.write_text(mission, vehicle, **opts)


def write(mission: Mission, path, fmt=None, vehicle=None, overwrite: bool = False, **opts) -> str:
    """Write ``mission`` to ``path`` atomically; returns the format name used."""
    name = format_for(path, fmt, vehicle)
    text = write_text(mission, name, vehicle, **opts)
    with atomic_write(path, overwrite=overwrite) as fh:
        fh.write(text)
    return name


def sniff(text: str) -> str | None:
    """Guess a format from a file's first characters (for unknown extensions): the first
    registered format whose ``sniff`` accepts them, None when none does."""
    head = text.lstrip("\ufeff \t\r\n")[:2000]
    for name, f in FORMATS.items():
        if f.sniff is not None and f.sniff(head):
            return name
    return None


def read(path, fmt=None) -> Mission:
    """Read a mission file of any registered format (from ``fmt``, the extension or its content)."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such mission file")
    if p.is_dir():
        raise InputError(f"{p}: is a folder; give a mission file")
    raw = p.read_bytes()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise MissionFormatError(f"{p}: not UTF-8 text (byte {exc.start}); expected a mission file") from None
    if fmt:
        name = get(fmt).name
    else:
        ext = p.suffix.lower()
        # .json may be GeoJSON or a QGroundControl plan saved under another name: look inside
        name = (sniff(text) or "geojson") if ext == ".json" else (EXTENSIONS.get(ext) or sniff(text))
        if name is None:
            raise MissionFormatError(
                f"{p}: cannot tell the mission format; give one of {_known()}")
    return FORMATS[name].read_text(text, str(p))


__all__ = ["FORMATS", "EXTENSIONS", "VEHICLE_FORMATS", "get", "of", "format_for",
           "check_vehicle_can_take", "check_vehicle_loads", "write", "write_text", "read", "sniff"]
