"""The lawnmower and broad-grid baselines and the budget equivalence (evaluate --baseline)."""

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial import cKDTree

from auvmission.cli.main import cli
from auvmission.evaluate import baselines as B
from auvmission.featurespace.heldout import held_out_fits
from auvmission.motion.legs import path_length, sample_legs
from auvmission.pipeline import build_problem
from auvmission.terrain.synthetic import make_site

SPACING = 25.0


@pytest.fixture(scope="module", params=[(3, 60, 100), (1, 60, 70)])
def site(request):
    seed, rows, cols = request.param
    s = make_site(rows=rows, cols=cols, seed=seed)
    problem = build_problem(s.bathymetry, "sparus2", 800.0, seed=0)
    return problem, B.lawnmower(problem, line_spacing_m=SPACING)


def _survey_legs(lm):
    wp = lm["waypoints"]
    kinds = np.array(lm["leg_kinds"])
    on = np.flatnonzero(kinds == "survey")
    return wp[on], wp[on + 1]


def test_every_leg_passes_the_checks(site):
    problem, lm = site
    wp = lm["waypoints"]
    assert len(wp) > 10 and len(lm["leg_kinds"]) == len(wp) - 1
    assert len(B.leg_failures(problem, wp)) == 0
    # a prefix of one dive's length is a valid dive, as the planners' paths are
    part = B.prefix(wp, problem.budget_m, problem)
    assert path_length(part) > 0.8 * problem.budget_m
    ok, failures = problem.constraints.path_valid(part)
    assert ok, failures


def test_lines_along_the_long_axis_at_the_spacing(site):
    problem, lm = site
    a, b = _survey_legs(lm)
    bearing = math.radians(lm["bearing_deg"])
    u = np.array([math.sin(bearing), math.cos(bearing)])
    v = np.array([math.cos(bearing), -math.sin(bearing)])
    d = (b - a) / np.hypot(*(b - a).T)[:, None]
    assert np.allclose(np.abs(d @ u), 1.0, atol=1e-9)  # every survey leg along the axis
    offs = np.unique(np.round(a @ v, 6))
    steps = np.diff(offs)
    assert np.allclose(steps / SPACING, np.round(steps / SPACING), atol=1e-6)
    assert np.isclose(steps.min(), SPACING)


def test_lawnmower_covers_the_flyable_area(site):
    problem, lm = site
    a, b = _survey_legs(lm)
    pts, _ = sample_legs(a, b, 2.0)
    cells = B.flyable_cells(problem)
    d, _ = cKDTree(pts).query(cells)
    covered = np.mean(d <= 0.5 * SPACING + problem.cell_size)
    # the rough synthetic terrain leaves steep bits and unflyable patches no line can fly
    assert covered > 0.35, covered
    # of the flyable line pieces, most are flown
    assert lm["pieces_dropped"] <= 0.5 * lm["pieces"]
    flown = np.hypot(*(b - a).T).sum()
    assert flown >= 0.7 * lm["pieces"] * 0.5 * lm["piece_m"]


def test_line_spacing_from_the_footprint(site):
    from auvmission.vehicle.payload import footprint_m

    problem, _ = site
    _, across = footprint_m(problem.vehicle.payload, problem.vehicle.survey_altitude_m)
    assert B.line_spacing_m(problem, 0.2) == pytest.approx(0.8 * across)
    with pytest.raises(ValueError):
        B.line_spacing_m(problem, 1.0)


def test_prefix_lengths_exact(site):
    _, lm = site
    wp = lm["waypoints"]
    total = path_length(wp)
    for L in (0.5, 37.3, 412.0, 0.5 * total, total - 1e-3):
        assert path_length(B.prefix(wp, L)) == pytest.approx(L, abs=1e-6)
        assert np.allclose(B.prefix(wp, L)[0], wp[0])
    assert path_length(B.prefix(wp, 10 * total)) == pytest.approx(total)


def test_prefix_scores_and_bisection(site):
    problem, lm = site
    wp = lm["waypoints"]
    fits = held_out_fits(problem, seed=0)
    sc = B.PrefixScorer(fits, problem.features, problem.sample_spacing_m, wp)
    for L in (60.0, 333.3, 0.4 * sc.length_m, sc.length_m):
        got = sc.score(L)
        want = fits.score(B.prefix(wp, L), problem.features, problem.sample_spacing_m)
        assert np.allclose(got["m_k"], want["m_k"], rtol=1e-9)
        assert got["m_c"] == want["m_c"]
    # a known target: the M_K of the prefix of L0 on fit 1
    L0 = 0.3 * sc.length_m
    target = sc.score(L0)["m_k"][1]
    L = B.equivalent_length(sc.score, target, sc.length_m, fit=1, tol_m=0.5)
    assert L is not None and L <= L0 + 0.5
    assert sc.score(L)["m_k"][1] <= target + 1e-12
    assert sc.score(L - 0.6)["m_k"][1] > target
    # non-increasing on a grid of prefixes
    mk = [sc.score(x)["m_k"][0] for x in np.linspace(1.0, sc.length_m, 60)]
    assert all(b <= a + 1e-9 for a, b in zip(mk, mk[1:]))
    # beyond the full survey: not reached
    assert B.equivalent_length(sc.score, -1.0, sc.length_m) is None


def test_broad_grid_of_the_budget(site):
    problem, _ = site
    wp = B.broad_grid(problem, 400.0, seed=0)
    assert path_length(wp) == pytest.approx(400.0, rel=1e-6)
    ok, failures = problem.constraints.path_valid(wp)
    assert ok, failures


def test_from_the_launch_and_back(site):
    problem, _ = site
    if problem.bathymetry.cols != 100:
        pytest.skip("one site is enough")
    cells = B.flyable_cells(problem)
    launch = cells[len(cells) // 3]
    p = build_problem(problem.bathymetry, "sparus2", 800.0, seed=0, launch=launch,
                      recover="launch")
    lm = B.lawnmower(p, line_spacing_m=SPACING)
    wp = lm["waypoints"]
    assert np.allclose(wp[0], p.start)
    assert len(B.leg_failures(p, wp)) == 0
    part = B.prefix(wp, 400.0, p)
    assert np.hypot(*(part[-1] - p.recover)) <= p.recover_radius_m + 1e-6
    ok, failures = p.constraints.path_valid(part, launch=p.start, recover=p.recover,
                                            recover_radius_m=p.recover_radius_m)
    assert ok, failures


def test_cli_writes_the_equivalence_table_and_figure(tmp_path):
    s = make_site(rows=60, cols=100, seed=3)
    tif = tmp_path / "site.tif"
    s.bathymetry.save(tif)
    out = tmp_path / "out"
    res = CliRunner().invoke(cli, [
        "evaluate", str(tif), "--baseline", "lawnmower", "--line-spacing", "30",
        "--budget", "400", "--planners", "rrt", "--iterations", "20", "--runs", "1",
        "--restarts", "1", "--transects", "3", "--jobs", "1", "--no-cache", "-o", str(out)])
    assert res.exit_code == 0, res.output
    md = (out / "results.md").read_text()
    assert "### Budget equivalence" in md and "| rrt | 400 |" in md
    data = json.loads((out / "results.json").read_text())
    eq = data["baseline_study"]["equivalence"]["rrt"]["400"]
    assert eq["m_k"]["n"] == 5  # one run x five held-out fits
    assert (out / B.EQUIVALENCE_FIGURE).stat().st_size > 1000
