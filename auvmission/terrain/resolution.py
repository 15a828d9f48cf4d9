"""What a bathymetry raster can resolve: the default expansion distance, the warnings and
refusals for budgets and legs too short for its cells, and ``info``'s line on them.

Kept apart from :mod:`auvmission.planners.problem` (which re-exports it) so that ``info`` and ``export``
of a plan use it without loading the planners' compiled kernels.
"""

from __future__ import annotations

from ..core.errors import InputError

#: Default expansion distance: budget / EXPANSION_BUDGET_DIVISOR, but at least
#: EXPANSION_MIN_CELLS cells and at most the vehicle's maximum leg length. For the paper's 2500 m
#: budget on a 5 m grid this gives 100 m legs (20 cells): long enough that one leg crosses a
#: terrain feature, short enough for ~25 decisions per plan. The paper only says the distance
#: was "set relative to the resolution of the bathymetry and to the overall budget".
EXPANSION_BUDGET_DIVISOR = 25.0
EXPANSION_MIN_CELLS = 4.0

#: Resolution. A survey the bathymetry cannot resolve is not a survey of its terrain: on ETOPO5
#: (8 km cells) a 2500 m plan falls inside two cells. Below MIN_BUDGET_CELLS cells of budget a
#: plan is refused; below RESOLVED_BUDGET_CELLS cells, or with legs shorter than
#: MIN_EXPANSION_CELLS cells, it is made with a warning that gives the numbers.
MIN_BUDGET_CELLS = 2.0
RESOLVED_BUDGET_CELLS = 20.0
MIN_EXPANSION_CELLS = 2.0


def default_expansion_m(budget_m: float, cell_size_m: float, max_leg_m: float | None = None) -> float:
    d = max(budget_m / EXPANSION_BUDGET_DIVISOR, EXPANSION_MIN_CELLS * cell_size_m)
    if max_leg_m:
        d = min(d, max_leg_m)
    return float(d)


def check_resolution(budget_m: float, cell_size_m: float, expansion_m: float | None = None) -> list:
    """Warnings (plain sentences with the numbers) when the bathymetry cannot resolve a survey of
    ``budget_m`` with legs of ``expansion_m``; an InputError when the budget spans fewer than
    :data:`MIN_BUDGET_CELLS` cells. See the resolution constants above."""
    cells = budget_m / cell_size_m
    if cells < MIN_BUDGET_CELLS:
        raise InputError(
            f"budget {budget_m:g} m spans only {cells:.2g} cell(s) of {_metres(cell_size_m)} m: "
            "the bathymetry cannot resolve such a survey; use a finer raster or a budget of at "
            f"least {_metres(RESOLVED_BUDGET_CELLS * cell_size_m)} m "
            f"({RESOLVED_BUDGET_CELLS:g} cells)"
        )
    out = []
    if cells < RESOLVED_BUDGET_CELLS:
        out.append(
            f"the {budget_m:g} m budget spans only {cells:.1f} cells of {_metres(cell_size_m)} m: "
            "the plan samples too few cells for its metrics to mean much; a finer raster, or a "
            f"budget of at least {_metres(RESOLVED_BUDGET_CELLS * cell_size_m)} m, resolves it")
    if expansion_m is not None and expansion_m < MIN_EXPANSION_CELLS * cell_size_m:
        out.append(
            f"the {expansion_m:g} m expansion distance is shorter than {MIN_EXPANSION_CELLS:g} "
            f"cells ({_metres(MIN_EXPANSION_CELLS * cell_size_m)} m): its legs cannot see the "
            "terrain change between them; raise --expansion")
    return out


def _metres(v: float) -> str:
    return f"{v:.0f}" if v >= 100 else f"{v:.3g}"


def budgets_served(cell_size_m: float) -> str:
    """One line for ``info``: the budgets a raster of ``cell_size_m`` cells can serve."""
    c = float(cell_size_m)
    return (f"{_metres(RESOLVED_BUDGET_CELLS * c)} m ({RESOLVED_BUDGET_CELLS:g} cells) or more; "
            f"shorter ones get a warning, under {_metres(MIN_BUDGET_CELLS * c)} m are refused; "
            f"legs (--expansion) of at least {_metres(MIN_EXPANSION_CELLS * c)} m")
