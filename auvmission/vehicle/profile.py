"""Vehicle profiles: the limits a survey plan must respect, read from one TOML file per vehicle.

A profile names every number with its unit (``cruise_speed_m_s``, ``max_rise_pct``). Profiles
shipped with auvmission live in the top-level ``vehicles/`` folder; a user's own profile is loaded
from its path (``--vehicle my_auv.toml``). Anything unexpected in a file (an unknown key, a missing
key, a key without a unit, a wrong type, an impossible value) is a :class:`VehicleError` that names
the file, the key and the fix.

File layout::

    name = "sparus2"                 # optional; defaults to the file name
    description = "..."
    cruise_speed_m_s = 1.0
    max_turn_rate_deg_s = 10.0
    survey_altitude_m = 3.0
    min_safe_altitude_m = 1.5
    min_operating_depth_m = 2.0
    max_depth_m = 200.0
    max_rise_pct = 15.0
    max_descent_pct = 30.0
    endurance_h = 8.0                # or endurance_m, or the battery below (one of the three)
    reserve_pct = 20.0
    descent_speed_m_s = 0.3          # vertical speed diving in place at the start
    ascent_speed_m_s = 0.3           # vertical speed surfacing at the end
    acceleration_m_s2 = 0.25         # mean acceleration from rest to cruise speed (and braking)
    battery_capacity_wh = 1400.0     # optional, with the two powers (then no endurance_*)
    cruise_power_w = 130.0           # propulsion draw at cruise speed
    hotel_power_w = 45.0             # everything else (computers, sensors, lights off)
    waypoint_tolerance_m = 3.0
    max_leg_length_m = 750.0
    nav_drift_pct = 1.0              # horizontal error growth, % of the distance since the fix
    initial_position_error_m = 5.0   # GPS fix at the surface, at launch
    zone_buffer_m = 10.0             # clearance kept from no-go zones
    default_format = "cola2"
    actions = []                     # or [[actions]] tables with id = "..." and params = [...]

    [software]
    altitude_mode = true             # the vehicle can fly legs at an altitude above the seabed
    terrain_frame = false            # MAVLink frame 10 (terrain altitude) supported
    stops_at_waypoints = false       # optional (default true): the vehicle brakes to each waypoint

    [payload]                        # optional: the imaging payload (see PayloadSpec)
    fov_along_deg = 50.0
    fov_across_deg = 65.0
    overlap_pct = 60.0
    image_rate_hz = 2.0              # or trigger_distance_m (one of the two)
    max_altitude_m = 6.0             # images above this altitude are unusable
    power_w = 20.0                   # optional (default 0): extra draw while imaging
    camera_control = "actions"       # how the camera is really triggered (CAMERA_CONTROLS)
    start_actions = [{ id = "/sparus2/bag_recorder/enable_logs" }]   # COLA2 vehicles
    stop_actions = [{ id = "/sparus2/bag_recorder/disable_logs" }]
    # mavlink_command = "DO_SET_CAM_TRIGG_DIST"   # MAVLink vehicles, camera_control = "autopilot"
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass, fields
from dataclasses import replace as _replace
from pathlib import Path

from .. import formats
from ..core.errors import VehicleError
from .energy import plannable_length_m

#: Mission formats a profile may name as its default: those of the format registry a vehicle
#: loads (the map formats geojson and kml are not a default_format).
KNOWN_FORMATS = formats.VEHICLE_FORMATS

_PACKAGE_DIR = Path(__file__).resolve().parent.parent  # the package: vehicle/profile.py is in it
#: Folders searched, in order, for a profile given by bare name.
VEHICLE_DIRS = (_PACKAGE_DIR.parent / "vehicles", _PACKAGE_DIR / "vehicles_data")

# key -> (unit shown to users, base name without the unit suffix, lower bound, bound is strict)
_NUMBERS = {
    "cruise_speed_m_s": ("m/s", "cruise_speed", 0.0, True),
    "max_turn_rate_deg_s": ("deg/s", "max_turn_rate", 0.0, True),
    "survey_altitude_m": ("m", "survey_altitude", 0.0, True),
    "min_safe_altitude_m": ("m", "min_safe_altitude", 0.0, True),
    "min_operating_depth_m": ("m", "min_operating_depth", 0.0, False),
    "max_depth_m": ("m", "max_depth", 0.0, True),
    "max_rise_pct": ("%", "max_rise", 0.0, True),
    "max_descent_pct": ("%", "max_descent", 0.0, True),
    "reserve_pct": ("%", "reserve", 0.0, False),
    "waypoint_tolerance_m": ("m", "waypoint_tolerance", 0.0, True),
    "max_leg_length_m": ("m", "max_leg_length", 1.0, False),  # shorter legs are no survey
    "nav_drift_pct": ("%", "nav_drift", 0.0, False),
    "initial_position_error_m": ("m", "initial_position_error", 0.0, False),
    "zone_buffer_m": ("m", "zone_buffer", 0.0, False),
    "descent_speed_m_s": ("m/s", "descent_speed", 0.0, True),
    "ascent_speed_m_s": ("m/s", "ascent_speed", 0.0, True),
    "acceleration_m_s2": ("m/s^2", "acceleration", 0.0, True),
}
#: The battery: all three or none (then an endurance_* key).
_BATTERY = {
    "battery_capacity_wh": ("Wh", "battery_capacity", 0.0, True),
    "cruise_power_w": ("W", "cruise_power", 0.0, True),
    "hotel_power_w": ("W", "hotel_power", 0.0, False),
}
_PAYLOAD_NUMBERS = {
    "fov_along_deg": ("deg", "fov_along", 0.0, True),
    "fov_across_deg": ("deg", "fov_across", 0.0, True),
    "overlap_pct": ("%", "overlap", 0.0, False),
    "max_altitude_m": ("m", "max_altitude", 0.0, True),
    "power_w": ("W", "power", 0.0, False),
    "image_rate_hz": ("Hz", "image_rate", 0.0, True),
    "trigger_distance_m": ("m", "trigger_distance", 0.0, True),
}
_PAYLOAD_KEYS = set(_PAYLOAD_NUMBERS) | {"mavlink_command", "start_actions", "stop_actions",
                                         "camera_control"}
#: How a camera is really triggered (``[payload] camera_control``):
#:
#: * ``actions``: the mission's start and stop actions switch it (COLA2);
#: * ``autopilot``: the autopilot's camera library, by a trigger distance the mission commands
#:   (ArduPilot: ``DO_SET_CAM_TRIGG_DIST``, taken as whole metres);
#: * ``mission``: the mission file says where to image (CSV's ``imaged`` column), the vehicle's
#:   own software reads it;
#: * ``interval``: the camera's own timer, ``image_rate_hz`` images a second from before the dive
#:   to after the surfacing, whatever the mission says (no mission command);
#: * ``none``: no survey images are taken.
#:
#: Which of them a vehicle can have, which one it gets where its profile does not say, which
#: MAVLink commands switch the camera (``mavlink_command``; README, "Switching the payload")
#: and whether the start and stop actions do: its default format's registry entry in
#: :mod:`auvmission.formats` says (``camera_controls``, ``camera_default``, ``camera_commands``,
#: ``camera_actions``).
CAMERA_CONTROLS = ("actions", "autopilot", "mission", "interval", "none")
_ENDURANCE = {
    "endurance_m": ("m", "endurance", 0.0, True),
    "endurance_h": ("h", "endurance", 0.0, True),
}
#: The physical upper bound of a number (inclusive) and why, by key (any table): beyond it a
#: value is a typo or a unit slip, refused with the range in the message. Together with the
#: lower bounds above, the range each number may take.
_DEEPEST_M = (11000.0, "the deepest ocean is about 10 935 m")
_UPPER = {
    "cruise_speed_m_s": (10.0, "no AUV cruises faster than about 10 m/s (19 knots)"),
    "descent_speed_m_s": (10.0, "no AUV dives faster than about 10 m/s"),
    "ascent_speed_m_s": (10.0, "no AUV surfaces faster than about 10 m/s"),
    "acceleration_m_s2": (10.0, "about 1 g"),
    "max_turn_rate_deg_s": (360.0, "give the sustained yaw rate, at most a turn a second"),
    "survey_altitude_m": _DEEPEST_M,
    "min_safe_altitude_m": _DEEPEST_M,
    "min_operating_depth_m": _DEEPEST_M,
    "max_depth_m": _DEEPEST_M,
    "max_altitude_m": _DEEPEST_M,
    "waypoint_tolerance_m": (1000.0, "a waypoint radius of kilometres would skip whole legs"),
    "max_leg_length_m": (100_000.0, "100 km, longer than any dive's leg"),
    "nav_drift_pct": (50.0, "a drift of more than half the distance travelled is no navigation"),
    "initial_position_error_m": (10_000.0, "10 km, beyond any surface fix"),
    "zone_buffer_m": (10_000.0, "10 km, wider than any dive site"),
    "battery_capacity_wh": (1e6, "1 MWh, far beyond any AUV's battery"),
    "cruise_power_w": (1e6, "1 MW"),
    "hotel_power_w": (1e6, "1 MW"),
    "endurance_m": (1e8, "100 000 km"),
    "endurance_h": (1e5, "over 11 years"),
    "power_w": (1e6, "1 MW"),
    "image_rate_hz": (1000.0, "no survey camera stores more than 1000 images a second"),
    "trigger_distance_m": (1000.0, "images a kilometre apart do not overlap"),
}
#: The most legs the vehicle's whole endurance may make in legs of ``max_leg_length_m`` (at
#: least 1 m, :data:`_NUMBERS`): a plan is split into legs no longer, and more is a unit slip.
MAX_ENDURANCE_LEGS = 1_000_000
_STRINGS = ("name", "description", "default_format")
_TOP_KEYS = set(_NUMBERS) | set(_ENDURANCE) | set(_BATTERY) | set(_STRINGS) | \
    {"software", "actions", "payload"}
_SOFTWARE_KEYS = ("altitude_mode", "terrain_frame", "stops_at_waypoints")
_SOFTWARE_OPTIONAL = {"stops_at_waypoints": True}
_ACTION_KEYS = ("id", "params")
_BASES = {}
for _k, (_u, _b, _lo, _st) in {**_NUMBERS, **_ENDURANCE, **_BATTERY}.items():
    _BASES.setdefault(_b, []).append(_k)


@dataclass(frozen=True)
class ActionSpec:
    """A vehicle action run after a survey leg (COLA2: an ``action_id`` service and parameters)."""

    id: str
    params: tuple[str, ...] = ()


@dataclass(frozen=True)
class PayloadSpec:
    """The imaging payload: a downward camera, how often it can image and how the vehicle
    software switches it on and off (:mod:`auvmission.vehicle.payload` computes with it)."""

    fov_along_deg: float
    fov_across_deg: float
    overlap_pct: float
    max_altitude_m: float
    power_w: float = 0.0
    image_rate_hz: float | None = None  # one of these two
    trigger_distance_m: float | None = None
    mavlink_command: str | None = None  # MAVLink vehicles
    start_actions: tuple[ActionSpec, ...] = ()  # COLA2 vehicles
    stop_actions: tuple[ActionSpec, ...] = ()
    #: how the camera is really triggered: one of :data:`CAMERA_CONTROLS`
    camera_control: str = "actions"

    @property
    def triggered_by_mission(self) -> bool:
        """Whether the mission switches the camera (start/stop actions, trigger commands or the
        file's own flags): only then do the survey legs alone get imaged."""
        return self.camera_control in ("actions", "autopilot", "mission")


@dataclass(frozen=True)
class VehicleProfile:
    """The limits of one vehicle. Every length is in metres, every speed in m/s."""

    name: str
    description: str
    source: str
    cruise_speed_m_s: float
    max_turn_rate_deg_s: float
    survey_altitude_m: float
    min_safe_altitude_m: float
    min_operating_depth_m: float
    max_depth_m: float
    max_rise_pct: float
    max_descent_pct: float
    endurance_m: float
    reserve_fraction: float
    waypoint_tolerance_m: float
    max_leg_length_m: float
    default_format: str
    altitude_mode: bool
    terrain_frame: bool
    actions: tuple[ActionSpec, ...] = ()
    endurance_h: float | None = None  # the time the profile gave, when it gave a time
    #: horizontal navigation error growth, % of the distance travelled since the last fix
    nav_drift_pct: float = 0.0
    #: horizontal position error at the fix (GPS at the surface, at launch), m
    initial_position_error_m: float = 0.0
    #: default clearance kept from no-go zones (``--avoid-buffer``), m
    zone_buffer_m: float = 0.0
    #: vertical speeds of the dive and the surfacing (m/s) and the mean acceleration (m/s^2)
    descent_speed_m_s: float = 0.0
    ascent_speed_m_s: float = 0.0
    acceleration_m_s2: float = 0.0
    #: whether the vehicle software brakes to each waypoint before the next leg
    stops_at_waypoints: bool = True
    #: the battery (Wh) and the draws (W); None when the profile gives an endurance instead
    battery_capacity_wh: float | None = None
    cruise_power_w: float | None = None
    hotel_power_w: float | None = None
    payload: PayloadSpec | None = None

    @property
    def format_entry(self):
        """The registry entry (:mod:`auvmission.formats`) of :attr:`default_format`: what the
        vehicle's software does with the missions it loads."""
        return formats.get(self.default_format)

    @property
    def endurance_s(self) -> float:
        """Time the battery lasts at cruise speed (s)."""
        return self.endurance_m / self.cruise_speed_m_s

    @property
    def usable_endurance_m(self) -> float:
        """Distance the vehicle may travel at cruise speed: the endurance less the reserve."""
        return self.endurance_m * (1.0 - self.reserve_fraction)

    @property
    def plannable_length_m(self) -> float:
        """The longest budget a plan may have: the usable endurance, less what the payload
        draws while imaging (:func:`auvmission.vehicle.energy.plannable_length_m`)."""
        return plannable_length_m(self)

    @property
    def min_turn_radius_m(self) -> float:
        """Radius of the tightest turn at cruise speed: speed / turn rate (rad/s)."""
        return self.cruise_speed_m_s / math.radians(self.max_turn_rate_deg_s)

    @property
    def max_rise(self) -> float:
        """Maximum rise along track as a fraction (metres up per metre along)."""
        return self.max_rise_pct / 100.0

    @property
    def max_descent(self) -> float:
        """Maximum descent along track as a fraction (metres down per metre along)."""
        return self.max_descent_pct / 100.0

    # ------------------------------------------------------------------ printing
    def summary_line(self) -> str:
        """One line for ``auvmission vehicles``."""
        return (
            f"{self.name}: {self.cruise_speed_m_s:g} m/s, survey at {self.survey_altitude_m:g} m "
            f"altitude, rated {self.max_depth_m:g} m, rise <= {self.max_rise_pct:g} %, "
            f"usable {self.usable_endurance_m / 1000:.1f} km, format {self.default_format}"
        )

    def describe(self) -> list[tuple[str, str, str]]:
        """Every field as ``(name, value, unit)`` rows, derived quantities included."""
        rows = [
            ("name", self.name, ""),
            ("description", self.description, ""),
            ("source", self.source, ""),
            ("cruise_speed_m_s", f"{self.cruise_speed_m_s:g}", "m/s"),
            ("max_turn_rate_deg_s", f"{self.max_turn_rate_deg_s:g}", "deg/s"),
            ("min_turn_radius_m", f"{self.min_turn_radius_m:.2f}", "m (derived)"),
            ("survey_altitude_m", f"{self.survey_altitude_m:g}", "m above the seabed"),
            ("min_safe_altitude_m", f"{self.min_safe_altitude_m:g}", "m above the seabed"),
            ("min_operating_depth_m", f"{self.min_operating_depth_m:g}", "m below the surface"),
            ("max_depth_m", f"{self.max_depth_m:g}", "m below the surface"),
            ("max_rise_pct", f"{self.max_rise_pct:g}", "% along track"),
            ("max_descent_pct", f"{self.max_descent_pct:g}", "% along track"),
        ]
        if self.battery_capacity_wh is not None:
            rows += [
                ("battery_capacity_wh", f"{self.battery_capacity_wh:g}", "Wh"),
                ("cruise_power_w", f"{self.cruise_power_w:g}", "W (propulsion at cruise speed)"),
                ("hotel_power_w", f"{self.hotel_power_w:g}", "W (everything else)"),
                ("endurance_h", f"{self.endurance_s / 3600:.2f}", "h (derived)"),
            ]
        elif self.endurance_h is not None:
            rows.append(("endurance_h", f"{self.endurance_h:g}", "h"))
        rows += [
            ("endurance_m", f"{self.endurance_m:.0f}", "m"),
            ("reserve_pct", f"{self.reserve_fraction * 100:g}", "%"),
            ("usable_endurance_m", f"{self.usable_endurance_m:.0f}", "m (derived)"),
            ("waypoint_tolerance_m", f"{self.waypoint_tolerance_m:g}", "m"),
            ("max_leg_length_m", f"{self.max_leg_length_m:g}", "m"),
            ("nav_drift_pct", f"{self.nav_drift_pct:g}", "% of the distance since the fix"),
            ("initial_position_error_m", f"{self.initial_position_error_m:g}", "m at launch"),
            ("zone_buffer_m", f"{self.zone_buffer_m:g}", "m from no-go zones"),
            ("descent_speed_m_s", f"{self.descent_speed_m_s:g}", "m/s (the dive)"),
            ("ascent_speed_m_s", f"{self.ascent_speed_m_s:g}", "m/s (the surfacing)"),
            ("acceleration_m_s2", f"{self.acceleration_m_s2:g}", "m/s^2"),
            ("default_format", self.default_format, ""),
            ("altitude_mode", str(self.altitude_mode).lower(), "bool"),
            ("terrain_frame", str(self.terrain_frame).lower(), "bool"),
            ("stops_at_waypoints", str(self.stops_at_waypoints).lower(), "bool"),
        ]
        p = self.payload
        if p is not None:
            rows += [
                ("payload.fov_along_deg", f"{p.fov_along_deg:g}", "deg"),
                ("payload.fov_across_deg", f"{p.fov_across_deg:g}", "deg"),
                ("payload.overlap_pct", f"{p.overlap_pct:g}", "% along track"),
            ]
            if p.image_rate_hz is not None:
                rows.append(("payload.image_rate_hz", f"{p.image_rate_hz:g}", "Hz"))
            else:
                rows.append(("payload.trigger_distance_m", f"{p.trigger_distance_m:g}", "m"))
            rows += [
                ("payload.max_altitude_m", f"{p.max_altitude_m:g}", "m above the seabed"),
                ("payload.power_w", f"{p.power_w:g}", "W while imaging"),
            ]
            rows.append(("payload.camera_control", p.camera_control, CAMERA_CONTROL_TEXT[
                p.camera_control]))
            if p.mavlink_command:
                rows.append(("payload.mavlink_command", p.mavlink_command, ""))
            for what, acts in (("start_actions", p.start_actions), ("stop_actions", p.stop_actions)):
                for i, a in enumerate(acts):
                    rows.append((f"payload.{what}[{i}]", f"{a.id} {list(a.params)}", ""))
        else:
            rows.append(("payload", "none", ""))
        if self.actions:
            for i, a in enumerate(self.actions):
                rows.append((f"actions[{i}]", f"{a.id} {list(a.params)}", ""))
        else:
            rows.append(("actions", "none", ""))
        return rows

    def to_dict(self) -> dict:
        """Plain dict of the stored fields (actions as dicts), e.g. for JSON."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "actions":
                v = [{"id": a.id, "params": list(a.params)} for a in v]
            elif f.name == "payload" and v is not None:
                v = {k: ([{"id": a.id, "params": list(a.params)} for a in x]
                         if k.endswith("_actions") else x) for k, x in vars(v).items()}
            out[f.name] = v
        out["usable_endurance_m"] = self.usable_endurance_m
        out["min_turn_radius_m"] = self.min_turn_radius_m
        return out


# ---------------------------------------------------------------------- loading
def list_vehicles() -> list[str]:
    """Names of the shipped profiles (sorted)."""
    names = set()
    for d in VEHICLE_DIRS:
        if d.is_dir():
            names.update(p.stem for p in d.glob("*.toml"))
    return sorted(names)


def _find(name: str) -> Path | None:
    for d in VEHICLE_DIRS:
        p = d / f"{name}.toml"
        if p.is_file():
            return p
    return None


def load_vehicle(name_or_path) -> VehicleProfile:
    """Load a profile by shipped name (``"sparus2"``) or from a TOML file path."""
    if isinstance(name_or_path, VehicleProfile):
        return name_or_path
    text = str(name_or_path)
    looks_like_path = (
        isinstance(name_or_path, Path) or text.endswith(".toml") or "/" in text or "\\" in text
    )
    if looks_like_path:
        path = Path(text).expanduser()
        if not path.is_file():
            raise VehicleError(
                f"{path}: vehicle profile not found; give an existing TOML file or one of: "
                f"{', '.join(list_vehicles()) or '(none shipped)'}"
            )
    else:
        path = _find(text)
        if path is None:
            raise VehicleError(
                f"unknown vehicle {text!r}; available: {', '.join(list_vehicles()) or '(none)'} "
                "(or give the path of your own .toml profile)"
            )
    return _parse(path)


def _err(path, key, problem, fix):
    where = f"{path}: key '{key}'" if key else f"{path}"
    return VehicleError(f"{where}: {problem}; {fix}")


def _unknown_key_fix(key: str, known) -> str:
    # A unit missing or in the wrong unit: the key's base name matches a known key's base.
    for base, keys in _BASES.items():
        if key == base or (key.startswith(base + "_") and key not in keys):
            units = " or ".join(f"'{k}' ({({**_NUMBERS, **_ENDURANCE, **_BATTERY})[k][0]})" for k in keys)
            if key == base:
                return f"the key name has no unit; use {units}"
            return f"unsupported unit in the key name; use {units}"
    close = difflib.get_close_matches(key, list(known), n=1, cutoff=0.6)
    if close:
        return f"unknown key; did you mean '{close[0]}'?"
    return f"unknown key; remove it (known keys: {', '.join(sorted(known))})"


def _number(path, data, key, spec):
    unit, _base, lo, strict = spec
    v = data[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _err(path, key, f"expected a number in {unit}, got {type(v).__name__} {v!r}",
                   f"write e.g. {key} = 1.0")
    try:
        v = float(v)
    except OverflowError:  # a TOML integer beyond any float
        v = math.inf if v > 0 else -math.inf
    if not math.isfinite(v):
        raise _err(path, key, f"{v} is not a finite number", "give a finite value")
    hi, why = _UPPER.get(key, (None, ""))
    need = f"{'greater than' if strict else 'at least'} {lo:g}" + \
        (f" and at most {hi:g} {unit} ({why})" if hi is not None else "")
    if (strict and v <= lo) or (not strict and v < lo):
        raise _err(path, key, f"impossible value {v:g} {unit}", f"it must be {need}")
    if hi is not None and v > hi:
        raise _err(path, key, f"implausible value {v:g} {unit}", f"it must be {need}")
    return v


def _parse(path: Path) -> VehicleProfile:
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise VehicleError(f"{path}: not valid TOML ({exc}); fix the syntax at that line") from exc
    except UnicodeDecodeError as exc:
        raise VehicleError(f"{path}: not UTF-8 text (byte {exc.start}); save the profile as "
                           "UTF-8 TOML") from None
    except RecursionError:
        raise VehicleError(f"{path}: arrays or tables nested too deeply to be a vehicle profile; "
                           "check the file is the profile you meant") from None
    except ValueError as exc:  # int_max_str_digits: an integer of over 4300 digits
        raise VehicleError(f"{path}: a number the TOML reader refuses "
                           f"({str(exc).split(':')[0][:80]}); give the value in a few digits") \
            from None
    except OSError as exc:
        raise VehicleError(f"{path}: cannot read ({exc.strerror}); check the path") from exc

    for key in data:
        if key not in _TOP_KEYS:
            raise _err(path, key, f"'{key}' is not a profile key", _unknown_key_fix(key, _TOP_KEYS))

    required = [k for k in _NUMBERS] + ["description", "default_format", "software"]
    for key in required:
        if key not in data:
            raise _err(path, key, "missing", f"add '{key}' to the profile")
    end_keys = [k for k in _ENDURANCE if k in data]
    bat_keys = [k for k in _BATTERY if k in data]
    if bat_keys and len(bat_keys) < len(_BATTERY):
        missing = [k for k in _BATTERY if k not in data][0]
        raise _err(path, missing, "missing (the battery needs battery_capacity_wh, "
                   "cruise_power_w and hotel_power_w)", f"add '{missing}' or remove the other two")
    if bat_keys and end_keys:
        raise _err(path, end_keys[0], "an endurance and a battery given",
                   "keep the battery (the endurance follows from it) or the endurance, not both")
    if not end_keys and not bat_keys:
        raise _err(path, "endurance_m", "missing (no endurance given)",
                   "add 'endurance_m' (distance), 'endurance_h' (time at cruise speed) or the "
                   "battery (battery_capacity_wh, cruise_power_w, hotel_power_w)")
    if len(end_keys) > 1:
        raise _err(path, "endurance_h", "both endurance_m and endurance_h given",
                   "keep only one of them")

    for key in _STRINGS:
        if key in data and not isinstance(data[key], str):
            raise _err(path, key, f"expected a string, got {type(data[key]).__name__}",
                       f'write it in quotes, e.g. {key} = "..."')
    name = data.get("name", path.stem).strip()
    if not name:
        raise _err(path, "name", "empty name", "give a non-empty name or remove the key")

    nums = {k: _number(path, data, k, spec) for k, spec in _NUMBERS.items()}
    battery = {k: _number(path, data, k, spec) for k, spec in _BATTERY.items() if k in data}
    if battery:
        hours = battery["battery_capacity_wh"] / (battery["cruise_power_w"]
                                                   + battery["hotel_power_w"])
        endurance_m = hours * 3600.0 * nums["cruise_speed_m_s"]
        endurance_h = None
    else:
        ekey = end_keys[0]
        evalue = _number(path, data, ekey, _ENDURANCE[ekey])
        if ekey == "endurance_h":
            endurance_m = evalue * 3600.0 * nums["cruise_speed_m_s"]
            endurance_h = evalue
        else:
            endurance_m = evalue
            endurance_h = None

    if nums["min_safe_altitude_m"] > nums["survey_altitude_m"]:
        raise _err(path, "min_safe_altitude_m",
                   f"{nums['min_safe_altitude_m']:g} m is above survey_altitude_m "
                   f"({nums['survey_altitude_m']:g} m)",
                   "make the minimum safe altitude at most the survey altitude")
    if nums["max_depth_m"] <= nums["min_operating_depth_m"]:
        raise _err(path, "max_depth_m",
                   f"{nums['max_depth_m']:g} m is not below min_operating_depth_m "
                   f"({nums['min_operating_depth_m']:g} m)",
                   "the rated depth must be deeper than the minimum operating depth")
    if nums["reserve_pct"] >= 100.0:
        raise _err(path, "reserve_pct", f"impossible value {nums['reserve_pct']:g} %",
                   "a reserve must be below 100 % of the endurance")
    legs = endurance_m / nums["max_leg_length_m"]
    if legs > MAX_ENDURANCE_LEGS:
        raise _err(path, "max_leg_length_m",
                   f"the endurance of {endurance_m:.4g} m makes {legs:.3g} legs of "
                   f"{nums['max_leg_length_m']:g} m, more than {MAX_ENDURANCE_LEGS:,}",
                   f"give at least {endurance_m / MAX_ENDURANCE_LEGS:.3g} m (is the unit "
                   "metres?), or check the endurance")

    fmt = data["default_format"].strip().lower()
    if fmt not in KNOWN_FORMATS:
        raise _err(path, "default_format", f"unknown format {data['default_format']!r}",
                   f"use one of: {', '.join(KNOWN_FORMATS)}")

    sw = data["software"]
    _check_table(path, sw, "software", _SOFTWARE_KEYS,
                 "write [software] with altitude_mode = true|false and terrain_frame = true|false")
    for key in _SOFTWARE_KEYS:
        if key not in sw and key in _SOFTWARE_OPTIONAL:
            continue
        if key not in sw:
            raise _err(path, f"software.{key}", "missing", f"add {key} = true|false under [software]")
        if not isinstance(sw[key], bool):
            raise _err(path, f"software.{key}", f"expected true or false, got {sw[key]!r}",
                       "write a TOML boolean (lowercase, no quotes)")

    actions = _actions(path, data.get("actions", []), "actions")
    payload = _payload(path, data["payload"], fmt, nums) if "payload" in data else None

    return VehicleProfile(
        name=name,
        description=data["description"].strip(),
        source=str(path),
        cruise_speed_m_s=nums["cruise_speed_m_s"],
        max_turn_rate_deg_s=nums["max_turn_rate_deg_s"],
        survey_altitude_m=nums["survey_altitude_m"],
        min_safe_altitude_m=nums["min_safe_altitude_m"],
        min_operating_depth_m=nums["min_operating_depth_m"],
        max_depth_m=nums["max_depth_m"],
        max_rise_pct=nums["max_rise_pct"],
        max_descent_pct=nums["max_descent_pct"],
        endurance_m=endurance_m,
        reserve_fraction=nums["reserve_pct"] / 100.0,
        waypoint_tolerance_m=nums["waypoint_tolerance_m"],
        max_leg_length_m=nums["max_leg_length_m"],
        default_format=fmt,
        altitude_mode=sw["altitude_mode"],
        terrain_frame=sw["terrain_frame"],
        actions=actions,
        endurance_h=endurance_h,
        nav_drift_pct=nums["nav_drift_pct"],
        initial_position_error_m=nums["initial_position_error_m"],
        zone_buffer_m=nums["zone_buffer_m"],
        descent_speed_m_s=nums["descent_speed_m_s"],
        ascent_speed_m_s=nums["ascent_speed_m_s"],
        acceleration_m_s2=nums["acceleration_m_s2"],
        stops_at_waypoints=sw.get("stops_at_waypoints", _SOFTWARE_OPTIONAL["stops_at_waypoints"]),
        battery_capacity_wh=battery.get("battery_capacity_wh"),
        cruise_power_w=battery.get("cruise_power_w"),
        hotel_power_w=battery.get("hotel_power_w"),
        payload=payload,
    )


def _actions(path, raw_actions, where) -> tuple:
    """``[[actions]]``-style tables (id, params) as ActionSpecs."""
    if not isinstance(raw_actions, list):
        raise _err(path, where, "expected a list of tables with id and params",
                   f"write [[{where}]] tables with id and params, or {where} = []")
    actions = []
    for i, a in enumerate(raw_actions):
        key = f"{where}[{i}]"
        if not isinstance(a, dict):
            raise _err(path, key, "expected a table", "write [[actions]] with id = \"...\" and params = [...]")
        for k in a:
            if k not in _ACTION_KEYS:
                raise _err(path, f"{key}.{k}", "not an action key", "use only id and params")
        aid = a.get("id")
        if not isinstance(aid, str) or not aid.strip():
            raise _err(path, f"{key}.id", "missing or empty action id",
                       "give the vehicle's real service name, e.g. id = \"/vehicle/service\"")
        params = a.get("params", [])
        if not isinstance(params, list) or any(
            isinstance(p, (dict, list)) or (isinstance(p, str) and not p.strip()) for p in params
        ):
            raise _err(path, f"{key}.params", "expected a list of non-empty strings or numbers",
                       "write params = [\"value\", ...] or params = []")
        actions.append(ActionSpec(aid.strip(), tuple(_param_text(p) for p in params)))
    return tuple(actions)


def _check_table(path, raw, name, known, how):
    """``[name]`` is a table of only the ``known`` keys."""
    if not isinstance(raw, dict):
        raise _err(path, name, f"expected a [{name}] table", how)
    for key in raw:
        if key not in known:
            raise _err(path, f"{name}.{key}", f"not a [{name}] key",
                       f"remove it (known: {', '.join(known)})")


def _payload(path, raw, fmt, nums) -> PayloadSpec:
    """The ``[payload]`` table (see :class:`PayloadSpec` and the README's vehicle keys)."""
    _check_table(path, raw, "payload", sorted(_PAYLOAD_KEYS),
                 "write [payload] with the camera's fov_along_deg, fov_across_deg, ...")
    for key in ("fov_along_deg", "fov_across_deg", "overlap_pct", "max_altitude_m"):
        if key not in raw:
            raise _err(path, f"payload.{key}", "missing", f"add '{key}' under [payload]")
    rate_keys = [k for k in ("image_rate_hz", "trigger_distance_m") if k in raw]
    if len(rate_keys) != 1:
        raise _err(path, "payload.image_rate_hz",
                   "both image_rate_hz and trigger_distance_m given" if rate_keys else
                   "missing (no image rate or trigger distance)",
                   "give the camera's image_rate_hz or a fixed trigger_distance_m, one of them")
    v = {k: _number(path, raw, k, spec) for k, spec in _PAYLOAD_NUMBERS.items() if k in raw}
    for key in ("fov_along_deg", "fov_across_deg"):
        if v[key] >= 180.0:
            raise _err(path, f"payload.{key}", f"impossible field of view {v[key]:g} deg",
                       "a downward camera's field of view is below 180 deg")
    if v["overlap_pct"] >= 100.0:
        raise _err(path, "payload.overlap_pct", f"impossible overlap {v['overlap_pct']:g} %",
                   "the overlap between consecutive images must be below 100 %")
    if v["max_altitude_m"] < nums["survey_altitude_m"]:
        raise _err(path, "payload.max_altitude_m",
                   f"{v['max_altitude_m']:g} m is below survey_altitude_m "
                   f"({nums['survey_altitude_m']:g} m)",
                   "the survey altitude must be one where the images are usable")
    spec = PayloadSpec(
        fov_along_deg=v["fov_along_deg"], fov_across_deg=v["fov_across_deg"],
        overlap_pct=v["overlap_pct"], max_altitude_m=v["max_altitude_m"],
        power_w=v.get("power_w", 0.0), image_rate_hz=v.get("image_rate_hz"),
        trigger_distance_m=v.get("trigger_distance_m"))
    # the spacing the overlap needs at the survey altitude, against what the camera can do
    along = 2.0 * nums["survey_altitude_m"] * math.tan(math.radians(spec.fov_along_deg) / 2.0)
    need = along * (1.0 - spec.overlap_pct / 100.0)
    if spec.image_rate_hz is not None:
        fastest = nums["cruise_speed_m_s"] / spec.image_rate_hz
        if fastest > need + 1e-9:
            raise _err(path, "payload.image_rate_hz",
                       f"at {nums['cruise_speed_m_s']:g} m/s, {spec.image_rate_hz:g} images/s are "
                       f"{fastest:.2f} m apart, more than the {need:.2f} m the {spec.overlap_pct:g} % "
                       f"overlap needs at the survey altitude",
                       "lower the cruise speed or the overlap, or raise the survey altitude")
    elif spec.trigger_distance_m > need + 1e-9:
        raise _err(path, "payload.trigger_distance_m",
                   f"images {spec.trigger_distance_m:g} m apart overlap less than "
                   f"{spec.overlap_pct:g} % at the survey altitude (at most {need:.2f} m)",
                   f"give at most {need:.2f} m, or lower the overlap")
    # how the vehicle software switches it: only what that software runs
    cmd = raw.get("mavlink_command")
    entry = formats.get(fmt)
    commands = entry.camera_commands
    mav = bool(commands)  # the mission carries MAVLink camera commands
    cola2 = entry.camera_actions  # the mission switches the camera with the COLA2 actions
    control = _camera_control(path, raw, entry)
    spec = _replace(spec, camera_control=control)
    if control == "autopilot":
        _whole_metre_spacing(path, spec, nums, need)
    elif control == "interval" and spec.image_rate_hz is None:
        raise _err(path, "payload.camera_control", "interval triggering without an image rate",
                   "give the camera's image_rate_hz (its timer), not a trigger_distance_m")
    if mav and control != "autopilot":
        if cmd is not None:
            raise _err(path, "payload.mavlink_command",
                       f"a camera command with camera_control = {control!r}",
                       "remove it: the mission only carries camera commands where the "
                       'autopilot\'s camera library runs them (camera_control = "autopilot")')
    elif cmd is not None:
        if not mav:
            raise _err(path, "payload.mavlink_command", f"a MAVLink command for a {fmt} vehicle",
                       "remove it (COLA2 vehicles switch the payload with start_actions / "
                       "stop_actions)")
        if not isinstance(cmd, str) or cmd.strip().upper().removeprefix("MAV_CMD_") \
                not in commands:
            raise _err(path, "payload.mavlink_command", f"{cmd!r} is not a camera command the "
                       "vehicle runs in a mission",
                       f"use one of: {', '.join(commands)}")
        spec = _replace(spec, mavlink_command=cmd.strip().upper().removeprefix("MAV_CMD_"))
    elif mav:
        raise _err(path, "payload.mavlink_command", "missing",
                   'add mavlink_command = "DO_SET_CAM_TRIGG_DIST" (what the camera library runs '
                   'in AUTO)')
    for key in ("start_actions", "stop_actions"):
        if cola2 and control != "actions":
            if key in raw:
                raise _err(path, f"payload.{key}",
                           f"COLA2 actions with camera_control = {control!r}",
                           'remove them, or use camera_control = "actions"')
            continue
        if key in raw and not cola2:
            raise _err(path, f"payload.{key}", f"COLA2 actions for a {fmt} vehicle",
                       "remove it" + (" (MAVLink vehicles use mavlink_command)" if mav else ""))
        if cola2:
            acts = _actions(path, raw.get(key, []), f"payload.{key}")
            if not acts:
                raise _err(path, f"payload.{key}", "missing or empty",
                           f"give the vehicle's real service names, e.g. {key} = "
                           f'[{{ id = "/vehicle/service" }}]: COLA2 rejects a mission whose '
                           "action services do not exist")
            spec = _replace(spec, **{key: acts})
    return spec


#: What each camera control means, for ``vehicles show``.
CAMERA_CONTROL_TEXT = {
    "actions": "switched by the mission's start/stop actions",
    "autopilot": "the autopilot's camera library, at the mission's trigger distance (whole m)",
    "mission": "the mission file's imaged flags, read by the vehicle's software",
    "interval": "the camera's own timer at image_rate_hz, the whole dive",
    "none": "no survey images",
}


def _camera_control(path, raw, entry) -> str:
    """``[payload] camera_control``: how the camera is really triggered on this vehicle, one of
    those its default format (registry ``entry``) can have."""
    allowed, fmt = entry.camera_controls, entry.name
    value = raw.get("camera_control")
    if value is None:
        if entry.camera_default is None:
            raise _err(path, "payload.camera_control", "missing", entry.camera_missing_fix)
        return entry.camera_default
    if not isinstance(value, str) or value.strip().lower() not in CAMERA_CONTROLS:
        raise _err(path, "payload.camera_control", f"unknown value {value!r}",
                   f"use one of: {', '.join(allowed)}")
    value = value.strip().lower()
    if value not in allowed:
        raise _err(path, "payload.camera_control", f"{value!r} is not one a {fmt} vehicle has",
                   f"use one of: {', '.join(allowed)}")
    return value


def _whole_metre_spacing(path, spec, nums, need):
    """ArduPilot's camera library takes the trigger distance as whole metres
    (``AP_Camera::set_trigger_distance(uint32_t)``): the spacing the overlap needs is rounded
    down to whole metres, and under 1 m it cannot be commanded at all."""
    if spec.trigger_distance_m is not None:
        if spec.trigger_distance_m != math.floor(spec.trigger_distance_m):
            raise _err(path, "payload.trigger_distance_m",
                       f"{spec.trigger_distance_m:g} m is not a whole number of metres",
                       "the autopilot's camera library takes whole metres (it would use "
                       f"{math.floor(spec.trigger_distance_m):g} m): give "
                       f"{max(math.floor(spec.trigger_distance_m), 1):g}")
        return
    if math.floor(need + 1e-9) < 1.0:
        along_needed = 1.0 / (1.0 - spec.overlap_pct / 100.0)
        k = 2.0 * math.tan(math.radians(spec.fov_along_deg) / 2.0)
        ks = k * nums["survey_altitude_m"]  # 0 for a field of view of 1e-300 deg
        overlap_max = 100.0 * (1.0 - 1.0 / ks) if ks > 0 else -math.inf
        alt_needed = along_needed / k * 100 if k > 0 else math.inf
        fixes = [f"raise survey_altitude_m to at least {math.ceil(alt_needed) / 100:.2f} m"
                 if math.isfinite(alt_needed) else "widen fov_along_deg"]
        if overlap_max > 0:
            fixes.insert(0, f"lower overlap_pct to at most {math.floor(overlap_max * 10) / 10:g} %")
        raise _err(path, "payload.overlap_pct",
                   f"the {spec.overlap_pct:g} % overlap needs images {need:.4f} m apart at the "
                   f"survey altitude, and the autopilot's camera library triggers at whole metres "
                   "(at least 1 m)", " or ".join(fixes))
    fastest = nums["cruise_speed_m_s"] / spec.image_rate_hz
    spacing = math.floor(need + 1e-9)
    if spacing < fastest - 1e-9:
        raise _err(path, "payload.image_rate_hz",
                   f"images every {spacing:g} m at {nums['cruise_speed_m_s']:g} m/s are "
                   f"{nums['cruise_speed_m_s'] / spacing:.2f} a second, more than the camera's "
                   f"{spec.image_rate_hz:g}", "lower the cruise speed or use a faster camera")


def _param_text(p) -> str:
    if isinstance(p, bool):
        return str(p).lower()
    return str(p)
