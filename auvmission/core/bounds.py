"""How large a plan may grow: the bounds every size that grows with the input is checked
against before anything is allocated for it.

A budget, an iteration count or a raster is one number on the command line; the memory it takes
follows from it (a path sampled every cell, a search tree of one node per iteration, the masks
of every drift band). Each size is checked against what the vehicle and the site allow, or
against a stated estimate of what it costs, and refused in one line that gives the numbers and
the fix; nothing is left to run out of memory.

* **The vehicle.** A budget beyond the vehicle's usable endurance (its endurance less the
  reserve, :attr:`~auvmission.vehicle.profile.VehicleProfile.usable_endurance_m`) cannot be flown: the
  validator would fail the dive on its energy reserve (:func:`check_endurance`).
* **The site.** ``valid cells x cell size`` (:func:`site_length_m`): a track that long, sampled
  once a cell (the problem's default sample spacing), has as many samples as the site has valid
  cells; it is the length of a lawnmower one cell apart over every valid cell. A longer budget
  could see nothing more, and with it every array sampled along a path or a template stays
  within the size of the raster (:func:`check_site`).
* **Legs.** ``budget / expansion`` at most :data:`MAX_LEGS` (:func:`check_legs`).
* **The raster.** The window read for planning at most :data:`MAX_PLAN_CELLS` cells.
* **Iterations and restarts.** At most :data:`MAX_ITERATIONS` per start and
  :data:`MAX_RESTARTS`; a planner whose search state grows with its iterations (a tree) declares
  what one iteration holds (:meth:`auvmission.planners.base.Planner.memory_estimate`), and the
  iterations must fit :data:`SEARCH_MEMORY_BYTES` (a run bounded by time alone stops there).
"""

from __future__ import annotations

import math

from .errors import InputError

#: The most legs a plan may have (budget / expansion distance). MAVLink counts mission items in
#: 16 bits, so no ArduSub mission holds more; no dive needs so many (the paper's plans have 25,
#: a Sparus II's whole endurance at the longest legs it accepts about 30).
MAX_LEGS = 65_535

#: Iterations per start: the paper's planners run 10 000 (templates 1000 candidates); a hundred
#: million is hours of planning per start on any machine, so more is a typing error.
MAX_ITERATIONS = 100_000_000
#: Independent starts: the paper keeps the best of 3; the starts run one after another.
MAX_RESTARTS = 1000
#: What the search state of one start (a planner's tree) may hold, estimated from the problem
#: before it runs: a quarter of an 8 GB laptop. The best start's state is kept while the next
#: runs, so with restarts twice this.
SEARCH_MEMORY_BYTES = 2_000_000_000

#: Points sampled along the candidates scored at once (templates, transects): their
#: coordinates, owners, state checks, whitened features and centre distances take about 250
#: bytes a point (measured: 254 MB for a batch of 250 templates of 20 km on 5 m cells, a
#: million points), so a batch holds about 750 MB at most; it has fewer candidates when they
#: are longer than that allows (on 5 m cells, templates beyond 30 km).
SAMPLES_PER_BATCH = 3_000_000

#: Memory a plan takes per raster cell: the depth, the features and their whitened table, the
#: constraint masks, the drift corridors and the planners' per-cell tables (measured: 120 bytes
#: a cell with rrt, 260 with tsp, from the peak memory of a plan on the 40 000-cell crop and the
#: 743 000-cell Duxbury sample with the geometric features; taken with room for more features).
BYTES_PER_CELL = 400
#: The most cells a raster window read for planning may have: about 8 GB at
#: :data:`BYTES_PER_CELL` (e.g. 4500 x 4500 cells).
MAX_PLAN_CELLS = 20_000_000


def _metres(v: float) -> str:
    return f"{v:.0f}" if v >= 100 else f"{v:.3g}"


def fmt_bytes(n: float) -> str:
    """``1.5 GB``, ``340 MB``: a memory size for a message."""
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n:.0f} bytes"


def check_endurance(budget_m: float, vehicle, flag: str = "--budget") -> None:
    """InputError when ``budget_m`` is beyond ``vehicle``'s usable endurance (its
    ``plannable_length_m``: the endurance less the reserve and the payload's draw)."""
    usable = float(getattr(vehicle, "plannable_length_m", vehicle.usable_endurance_m))
    if budget_m > usable * (1.0 + 1e-9):
        name = getattr(vehicle, "name", None) or "vehicle"
        payload = getattr(vehicle, "payload", None)
        less = f"less its {vehicle.reserve_fraction * 100:g} % reserve"
        if usable < float(vehicle.usable_endurance_m) * (1 - 1e-9) and payload is not None:
            less += f" and the payload's {float(payload.power_w):g} W while imaging"
        raise InputError(
            f"{flag} {budget_m:g} m is beyond the {name}'s usable endurance of {usable:.0f} m "
            f"({vehicle.endurance_m:.0f} m at cruise speed {less}); "
            f"give {flag} {math.floor(usable)} or less, or a vehicle profile with a larger battery")


def site_length_m(bathymetry) -> float:
    """The longest budget the site can use: its valid cells times the cell size (module notes)."""
    return float(int(bathymetry.valid.sum())) * float(bathymetry.cell_size)


def check_site(budget_m: float, bathymetry, flag: str = "--budget") -> None:
    """InputError when ``budget_m`` is longer than :func:`site_length_m`."""
    limit = site_length_m(bathymetry)
    if budget_m > limit:
        n = int(bathymetry.valid.sum())
        raise InputError(
            f"{flag} {budget_m:g} m is more than the site can use: its {n} valid cells of "
            f"{_metres(float(bathymetry.cell_size))} m hold {limit:.0f} m of track sampled once "
            f"a cell (a lawnmower one cell apart over all of them); give {flag} "
            f"{math.floor(limit)} or less, or a larger raster or --area")


def check_legs(budget_m: float, step_m: float) -> None:
    """InputError when a plan of ``budget_m`` in legs of ``step_m`` would have more than
    :data:`MAX_LEGS` legs."""
    legs = budget_m / step_m
    if legs > MAX_LEGS:
        raise InputError(
            f"a {budget_m:g} m budget in legs of {step_m:g} m (--expansion) makes up to "
            f"{legs:.3g} legs, more than the {MAX_LEGS} a mission can hold (MAVLink's limit); "
            f"give --expansion {budget_m / MAX_LEGS:.3g} or more, or a shorter --budget")


def check_raster_window(path, width: int, height: int, what: str = "the raster",
                        max_cells: int = MAX_PLAN_CELLS) -> None:
    """InputError when a window of ``width x height`` cells is more than ``max_cells``."""
    n = int(width) * int(height)
    if n > max_cells:
        raise InputError(
            f"{path}: {what} is {width} x {height} = {n} cells, more than the {max_cells} a plan "
            f"holds in memory (about {BYTES_PER_CELL} bytes a cell: "
            f"{fmt_bytes(n * BYTES_PER_CELL)}); "
            "crop it with --area or resample it coarser (gdalwarp -tr RES RES)")
