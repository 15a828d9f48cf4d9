"""Dive time and energy against the battery and its reserve.

The dive's duration comes from the validator's replay (:func:`auvmission.predive.validate.validate`,
module notes there): the track at each leg's speed, the dive and the surfacing at the profile's
vertical speeds, the acceleration from rest and the braking, and the turns. Its energy:

    E = (cruise_power_w + hotel_power_w) * duration + payload.power_w * imaging time

propulsion is counted at its cruise draw for the whole dive (the dive, the surfacing, the turns
and the hovering at stops draw thrust too), the payload's draw while it images. The battery's
reserve (``reserve_pct``) must be left at the end: a dive that eats into it is the error
``energy_reserve``. A profile that gives an endurance (``endurance_h`` or ``endurance_m``)
instead of a battery is checked the same way in time: the battery lasts the endurance at cruise
speed, and the dive may use all of it but the reserve (its energy in Wh is then unknown).
"""

from __future__ import annotations

import math

import numpy as np


def dive_energy(vehicle, duration_s: float, imaging_s: float = 0.0) -> dict:
    """Energy of a dive of ``duration_s`` (imaging for ``imaging_s``) and its margin.

    Keys: ``energy_wh`` (None without a battery in the profile), ``battery_wh``,
    ``usable_wh`` (the battery less the reserve), ``energy_used_pct`` (of the battery),
    ``usable_pct`` (100 - reserve), ``margin_wh`` and ``margin_pct`` (left above the reserve;
    negative: into it), ``margin_s`` (dive time left above the reserve at the dive's mean draw).
    """
    reserve = float(vehicle.reserve_fraction)
    usable_pct = 100.0 * (1.0 - reserve)
    duration_s = float(duration_s)
    if getattr(vehicle, "battery_capacity_wh", None) is not None:
        battery = float(vehicle.battery_capacity_wh)
        power = float(vehicle.cruise_power_w) + float(vehicle.hotel_power_w)
        payload = getattr(vehicle, "payload", None)
        extra = float(payload.power_w) if payload is not None else 0.0
        energy = (power * duration_s + extra * float(imaging_s)) / 3600.0
        used_pct = 100.0 * energy / battery
        usable = battery * (1.0 - reserve)
        margin_wh = usable - energy
        mean_w = energy * 3600.0 / duration_s if duration_s > 0 else power
        margin_s = margin_wh * 3600.0 / mean_w if mean_w > 0 else float("inf")
        return {"energy_wh": energy, "battery_wh": battery, "usable_wh": usable,
                "energy_used_pct": used_pct, "usable_pct": usable_pct, "margin_wh": margin_wh,
                "margin_pct": usable_pct - used_pct, "margin_s": margin_s}
    endurance_s = float(vehicle.endurance_s)
    used_pct = 100.0 * duration_s / endurance_s
    return {"energy_wh": None, "battery_wh": None, "usable_wh": None,
            "energy_used_pct": used_pct, "usable_pct": usable_pct, "margin_wh": None,
            "margin_pct": usable_pct - used_pct,
            "margin_s": endurance_s * (1.0 - reserve) - duration_s}


def describe(totals: dict) -> str:
    """One line: the energy, the battery use and the margin above the reserve."""
    used, usable, margin = totals["energy_used_pct"], totals["usable_pct"], totals["margin_pct"]
    where = "above" if margin >= 0 else "INTO"
    if totals.get("energy_wh") is not None:
        return (f"energy {totals['energy_wh']:.0f} Wh of {totals['battery_wh']:.0f} Wh "
                f"({used:.1f} %; {usable:.0f} % usable), margin {abs(totals['margin_wh']):.0f} Wh "
                f"({abs(margin):.1f} %, {abs(totals['margin_s']) / 60:.0f} min) {where} the reserve")
    return (f"battery {used:.1f} % of the endurance ({usable:.0f} % usable), margin "
            f"{abs(margin):.1f} % ({abs(totals['margin_s']) / 60:.0f} min) {where} the reserve")


def path_duration_s(vehicle, lengths_m, turns_rad=None, vertical_m=(0.0, 0.0)) -> float:
    """The planners' estimate of a dive's time, the validator's duration model (module notes
    of :mod:`auvmission.predive.validate`) on the straight legs: each leg of ``lengths_m`` at
    cruise speed; from rest at the start and to rest at the end (``v / 2a`` each); where the
    vehicle ``stops_at_waypoints``, at each waypoint between two legs the stop, the yaw through
    its heading change (``turns_rad``, one per waypoint between legs) and the start; the dive and
    the surfacing in place (``vertical_m``: their depths) at the vertical speeds. The replay's
    turn arcs only shorten the track."""
    lengths = np.asarray(lengths_m, dtype=float)
    moving = lengths[lengths > 0]
    v = float(vehicle.cruise_speed_m_s)
    a = max(float(vehicle.acceleration_m_s2), 1e-9)
    total = float(moving.sum()) / v
    if moving.size:
        total += 2 * v / (2 * a)
    if getattr(vehicle, "stops_at_waypoints", False) and moving.size > 1:
        total += (moving.size - 1) * 2 * v / (2 * a)
        if turns_rad is not None:
            total += float(np.nansum(np.abs(turns_rad))) / math.radians(vehicle.max_turn_rate_deg_s)
    dive, surface = (max(float(z), 0.0) for z in vertical_m)
    total += dive / float(vehicle.descent_speed_m_s) + surface / float(vehicle.ascent_speed_m_s)
    return total


def path_energy(vehicle, lengths_m, turns_rad=None, vertical_m=(0.0, 0.0)) -> dict:
    """:func:`dive_energy` of :func:`path_duration_s`, the payload imaging the whole way."""
    duration = path_duration_s(vehicle, lengths_m, turns_rad, vertical_m)
    imaging = duration if getattr(vehicle, "payload", None) is not None else 0.0
    return dive_energy(vehicle, duration, imaging)


def plannable_length_m(vehicle) -> float:
    """The longest path whose energy leaves the battery's reserve: legs at cruise speed with the
    payload imaging the whole way, nothing else (no dive, no stops; the planners' path check
    adds them, :func:`path_energy`). At most the usable endurance."""
    v = float(vehicle.cruise_speed_m_s)
    usable = float(vehicle.usable_endurance_m)
    if getattr(vehicle, "battery_capacity_wh", None) is None:
        return usable  # an endurance in time: the payload's draw is inside it
    payload = getattr(vehicle, "payload", None)
    power = float(vehicle.cruise_power_w) + float(vehicle.hotel_power_w) + \
        (float(payload.power_w or 0.0) if payload is not None else 0.0)
    joules = float(vehicle.battery_capacity_wh) * (1.0 - float(vehicle.reserve_fraction)) * 3600.0
    return min(usable, joules / power * v)
