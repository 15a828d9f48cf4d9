"""``auvmission evaluate --campaign``: one dive of 2B against two dives of B."""

from __future__ import annotations

import json

import numpy as np
from cli_helpers import CROP, assert_clean_error, run

from auvmission.terrain.bathymetry import Bathymetry
from auvmission.evaluate.campaign import compare_one_and_two_dives, default_candidates
from auvmission.pipeline import build_problem


def test_default_candidates_are_flyable_launches():
    problem = build_problem(CROP, "sparus2", 500)
    c = default_candidates(problem)
    assert 1 <= len(c) <= 4
    assert problem.constraints.state_valid(c, along_m=0.0).all()
    x0, y0, x1, y1 = problem.bathymetry.bounds
    quadrant = {(int(x > (x0 + x1) / 2), int(y > (y0 + y1) / 2)) for x, y in c}
    assert len(quadrant) == len(c)  # one per quadrant


def test_one_dive_of_2b_against_two_of_b_over_seeds():
    problem = build_problem(CROP, "sparus2", 300)
    cands = default_candidates(problem)[:2]
    res = compare_one_and_two_dives(problem, ["rrt"], runs=2, candidates=cands, iterations=20,
                                    restarts=1)
    for r in res.runs["rrt"]:
        assert r["one"]["length_m"] <= 600 + 1e-6 and r["two"]["length_m"] <= 600 + 1e-6
        assert len(r["one"]["launch_candidates"]) == 1
        assert len(r["two"]["launch_candidates"]) == 2
        for arm in ("one", "two"):
            assert 0 < r[arm]["m_c_held_out"] <= 1 and r[arm]["m_k_held_out"] > 0
    assert res.runs["rrt"][0]["seed"] != res.runs["rrt"][1]["seed"]
    assert "two dives of B" in res.to_markdown()


def test_evaluate_campaign_cli(tmp_path):
    b = Bathymetry.open(CROP)
    lon, lat = b.xy_to_lonlat([356700.0, 357100.0], [4679000.0, 4678700.0])
    cands = tmp_path / "c.csv"
    cands.write_text("lat,lon\n" + "".join(f"{a},{o}\n" for a, o in zip(lat, lon)))
    out = tmp_path / "res"
    res = run("evaluate", CROP, "--campaign", "--launch-candidates", cands, "--budget", 300,
              "--planners", "rrt", "--runs", 1, "--iterations", 20, "--restarts", 1, "-o", out)
    assert res.exit_code == 0, res.output
    rec = json.loads((out / "campaign.json").read_text())
    assert len(rec["candidates"]) == 2
    np.testing.assert_allclose(rec["candidates"][0], [356700.0, 4679000.0], atol=1e-3)
    assert set(rec["summary"]["rrt"]) == {"one", "two"}
    assert "| M_K held-out |" in (out / "campaign.md").read_text()
    res = run("evaluate", CROP, "--campaign", "--budgets", "400,800", "-o", tmp_path / "r2")
    assert_clean_error(res, "--budgets")
    res = run("evaluate", CROP, "--launch-candidates", cands, "--budget", 400,
              "-o", tmp_path / "r3")
    assert_clean_error(res, "--campaign")
