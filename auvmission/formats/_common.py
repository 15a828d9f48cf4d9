"""Shared pieces of the mission writers and readers."""

from __future__ import annotations

import json
import math
from pathlib import Path

from pyproj.exceptions import CRSError, ProjError

from ..core.errors import MissionFormatError
from ..core.geo import WGS84, transform_xy
from ..mission.findings import ERROR, Finding

#: Decimal places written for degrees (>= 8 required: 1e-9 deg is about 0.1 mm).
DEG_DECIMALS = 9
#: Decimal places written for metres, seconds and m/s.
M_DECIMALS = 4


def fdeg(v: float) -> str:
    return f"{float(v):.{DEG_DECIMALS}f}"


def fnum(v: float | None, decimals: int = M_DECIMALS) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    out = f"{float(v):.{decimals}f}"
    return "0." + "0" * decimals if out == "-0." + "0" * decimals else out


def stem(source) -> str:
    if not source:
        return "mission"
    return Path(str(source)).stem or "mission"


def fail(source, where: str, problem: str, fix: str = "") -> MissionFormatError:
    """A one-line reader error: ``source: where: problem; fix``."""
    msg = f"{source}: {where}: {problem}" if where else f"{source}: {problem}"
    return MissionFormatError(msg + (f"; {fix}" if fix else ""))


def assign_kinds(records: list[dict]) -> None:
    """Kinds for records read from a format that does not store them.

    A leading surface record is the start, a trailing one the end; the first underwater record
    is a transit (the descent) and the rest survey legs; other surface records are transits.
    """
    n = len(records)
    first_under = True
    for i, r in enumerate(records):
        if r["mode"] == "surface":
            r["kind"] = "start" if i == 0 else ("end" if i == n - 1 else "transit")
        else:
            r["kind"] = "transit" if first_under else "survey"
            first_under = False


def check_finite(value: float, source, where: str, what: str) -> float:
    if not math.isfinite(value):
        raise fail(source, where, f"{what} is not a finite number")
    return value


def short(v, n: int = 40) -> str:
    """``repr(v)``, cut to ``n`` characters for a message (a number of 4000 digits, a long
    string)."""
    text = repr(v)
    return text if len(text) <= n else text[:n - 3] + "..."


def json_float(v) -> float:
    """The JSON number ``v`` (an int or a float) as a float, an integer beyond any float as
    infinity of its sign (``float(v)`` raises OverflowError), so that the reader's finite checks
    refuse it."""
    try:
        return float(v)
    except OverflowError:
        return math.inf if v > 0 else -math.inf


def load_json(text: str, source, fix: str):
    """``json.loads(text)``; a malformed file is a one-line MissionFormatError naming the line
    (``fix`` the advice), as is JSON that Python's reader refuses although it is well-formed:
    arrays or objects nested past its recursion limit, integers of over 4300 digits."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise fail(source, f"line {exc.lineno}", f"malformed JSON ({exc.msg})", fix) from None
    except RecursionError:
        raise fail(source, "", "JSON nested too deeply to be a mission file", fix) from None
    except ValueError as exc:  # int_max_str_digits: no number of a mission has 4300 digits
        raise fail(source, "", f"a JSON number the reader refuses "
                               f"({str(exc).split(':')[0][:80]})", fix) from None


def check_mission_crs(crs, text, source, where: str) -> None:
    """Refuse a CRS (parsed from ``text``) that cannot hold a mission's positions: one neither
    geographic (lat/lon) nor projected (metres), e.g. geocentric, vertical or engineering, and
    one that WGS 84 positions cannot be converted to or from (another planet's)."""
    fix = "give a projected CRS such as EPSG:32619 (UTM), or EPSG:4326"
    if not (crs.is_geographic or crs.is_projected):
        kind = crs.type_name[:1].lower() + crs.type_name[1:]  # "geocentric CRS"
        article = "an" if kind[:1] in "aeiou" else "a"
        raise fail(source, where, f"CRS {str(text)[:40]!r} is {article} {kind}, not "
                                  "latitude/longitude or projected metres", fix)
    try:
        transform_xy(WGS84, crs, [0.0], [0.0])
        transform_xy(crs, WGS84, [0.0], [0.0])
    except (ProjError, CRSError):
        raise fail(source, where, f"CRS {str(text)[:40]!r} cannot be converted to or from "
                                  "WGS 84 latitude/longitude", fix) from None


def check_lat_lon(lat: float, lon: float, source, where: str) -> None:
    if not (-90.0 <= lat <= 90.0) or not (-180.0 <= lon <= 180.0) or \
            not (math.isfinite(lat) and math.isfinite(lon)):
        raise fail(source, where, f"({lat}, {lon}) is not a latitude/longitude",
                   "give WGS 84 decimal degrees")


#: How far a position read back may be from the one written, with coordinates of
#: :data:`DEG_DECIMALS` decimals (half a unit of the last decimal in latitude and in longitude:
#: under 8e-5 m together).
DEG_PRECISION_M = 1e-4
#: How far a depth or altitude written with :data:`M_DECIMALS` decimals may read back.
M_PRECISION_M = 1e-4


class Format:
    """One mission format: a writer, a reader, the file extensions it owns and its capabilities.

    Code outside :mod:`auvmission.formats` asks an entry for what it needs instead of comparing
    format names. The capabilities, each an attribute of the same name:

    * ``family``: the vehicle software the format is written for (``cola2``, ``mavlink``,
      ``csv``), ``map`` for the formats made for looking at a mission (GeoJSON, KML);
    * ``vehicle_loads``: whether a vehicle loads the format, so that a profile may name it as its
      ``default_format`` (False for the map formats, which are never refused either);
    * ``interchange``: a plain table of waypoints that is written for a vehicle of any software
      family (an operator's tools import it), not only for vehicles whose default format is of
      its family (:func:`auvmission.formats.check_vehicle_loads`);
    * ``sniff(head) -> bool``: whether a file whose first characters are ``head`` (without a
      leading byte-order mark or white space) is in this format; None: never guessed from the
      content;
    * ``lint(raw, vehicle, source) -> list``: the findings for the file's bytes ``raw`` where
      they break a rule of the vehicle's software; None: the format has no such rules;
    * ``vertical_modes``: the waypoint modes the format carries;
    * ``needs_terrain_frame``: altitude legs are MAVLink terrain-frame (10) waypoints, which
      the vehicle's ``[software] terrain_frame`` must support;
    * ``precision_m``, ``depth_precision_m``: how far a position, and a depth or altitude, read
      back from a file may be from the mission written (the rounding of the file's numbers);
    * ``camera_controls``: the ``[payload] camera_control`` values a vehicle flying the format can
      have; ``camera_default`` the one a profile that does not say gets (None: a profile must
      say, and ``camera_missing_fix`` tells how);
    * ``camera_commands``: the MAVLink commands a mission can switch the camera with
      (``[payload] mavlink_command``); ``camera_actions``: whether a mission switches it with the
      vehicle's start and stop actions (``[payload] start_actions``, ``stop_actions``);
    * ``numbering_word``: the vehicle's word for the numbers of its waypoints (``step 5``,
      ``item 19``), which the reader keeps on each waypoint;
    * ``per_waypoint_tolerance``: whether the vehicle turns at each waypoint's tolerance as the
      file gives it (False: at its own waypoint radius, the profile's ``waypoint_tolerance_m``);
    * ``home_is_launch``: the file's home position is where the vehicle is launched;
    * ``recovery_point(path) -> (lat, lon, n)``: the recovery point the file carries and how many
      candidates it has (``(None, None, n)`` unless exactly one); None: the format carries none;
    * ``geofence(path, crs, buffer_m) -> FieldGeometry | None``: the operating area and no-go
      zones the file carries; None: the format carries none;
    * ``uploadable``: the mission is uploaded as it is over a MAVLink link (:mod:`auvmission.link`);
    * ``items_text(home, items, vehicle=None, home_frame=0) -> str``: the file of the MAVLink
      mission items a vehicle holds (its home, then ``(frame, command, [7 params])`` each);
      None: the format does not hold MAVLink items;
    * ``order``: its place in the registry (lower first), for shared extensions and sniffing.

    A format module lists its entries in a module-level ``REGISTERED`` tuple; the registry
    (:mod:`auvmission.formats`) finds every module of the package that has one.
    """

    def __init__(self, name, extensions, description, write_text, read_text, options=(),
                 vehicle_loads=True, *, family, sniff=None, lint=None,
                 vertical_modes=("depth", "altitude", "surface"), needs_terrain_frame=False,
                 precision_m=DEG_PRECISION_M, depth_precision_m=M_PRECISION_M,
                 camera_controls=(), camera_default=None, camera_missing_fix="",
                 camera_commands=(), camera_actions=False, numbering_word="item",
                 per_waypoint_tolerance=True, home_is_launch=False, recovery_point=None,
                 geofence=None, uploadable=False, items_text=None, order=100,
                 interchange=False):
        self.name = name
        #: the entry's place in the registry (lower first): where formats share an extension
        #: the lowest is its default, and file contents are sniffed in this order
        self.order = int(order)
        self.extensions = tuple(extensions)
        self.description = description
        self.write_text = write_text
        self.read_text = read_text
        self.options = tuple(options)
        self.vehicle_loads = vehicle_loads
        self.interchange = bool(interchange)
        self.family = family
        self.sniff = sniff
        self.lint = lint
        self.vertical_modes = tuple(vertical_modes)
        self.needs_terrain_frame = needs_terrain_frame
        self.precision_m = float(precision_m)
        self.depth_precision_m = float(depth_precision_m)
        self.camera_controls = tuple(camera_controls)
        self.camera_default = camera_default
        self.camera_missing_fix = camera_missing_fix
        self.camera_commands = tuple(camera_commands)
        self.camera_actions = camera_actions
        self.numbering_word = numbering_word
        self.per_waypoint_tolerance = per_waypoint_tolerance
        self.home_is_launch = home_is_launch
        self.recovery_point = recovery_point
        self.geofence = geofence
        self.uploadable = uploadable
        self.items_text = items_text

    def __repr__(self):
        return f"Format({self.name!r}, extensions={self.extensions})"


def xml_root(head: str) -> str | None:
    """The name (without a namespace prefix) of the first element of the XML text ``head``,
    after its declaration, comments and doctype; None when ``head`` is not XML."""
    i = 0
    while True:
        i = head.find("<", i)
        if i < 0:
            return None
        if head.startswith("<?", i) or head.startswith("<!", i):
            close = "-->" if head.startswith("<!--", i) else ">"
            end = head.find(close, i + 1)
            if end < 0:
                return None
            i = end + len(close)
            continue
        j = i + 1
        while j < len(head) and (head[j].isalnum() or head[j] in "_-.:"):
            j += 1
        return head[i + 1:j].rpartition(":")[2] or None


def format_finding(message, item=None):
    """A validator finding (rule ``format``, an error) for a broken rule of a vehicle's
    software; ``item``: the vehicle's number of the item or step."""
    return Finding("format", ERROR, message, item=item)


def approx_distance_m(lat0, lon0, lat1, lon1) -> float:
    """Horizontal distance between two nearby lat/lon points (equirectangular, metres)."""
    k = math.cos(math.radians((lat0 + lat1) / 2.0))
    return math.hypot((lon1 - lon0) * 111_320.0 * k, (lat1 - lat0) * 110_574.0)
