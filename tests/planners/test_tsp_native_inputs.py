"""What goes into OR-Tools is checked before the call: a bad routing index is a CHECK failure
inside the native library (SIGABRT, exit 134), which no Python code can catch. A route whose
leg into the recovery point fails the checks used to drop the recovery node and hand OR-Tools
an end depot as an optional node."""

import subprocess
import sys

import numpy as np
import pytest

from auvmission.core.errors import PlanningError
from auvmission.planners.cluster_tsp import _solve

L = np.array([[0, 10, 20, 30], [10, 0, 10, 20], [20, 10, 0, 10], [30, 20, 10, 0]], float)


def test_the_end_node_inside_a_cluster_is_solved_not_aborted():
    # nodes 1..3; the route must end at node 3, which belongs to cluster 1 like node 2
    route, n_sol, _, _ = _solve(L, np.array([0, 1, 1]), set(), 1000, 1.0, None, end_node=3)
    assert route[0] == 0 and route[-1] == 3 and n_sol >= 1
    assert 1 in route  # cluster 0 is only reachable through node 1


@pytest.mark.parametrize("banned, end, fragment", [
    ({1}, 1, "recovery point was dropped"),
    ({7}, 1, "outside"),
    (set(), 9, "not one of the 3 nodes"),
])
def test_bad_routing_inputs_are_our_error(banned, end, fragment):
    with pytest.raises(PlanningError, match=fragment):
        _solve(L, np.array([-1, 0, 1]), banned, 1000, 1.0, None, end_node=end)


def test_the_field_dive_that_aborted_is_one_line(tmp_path):
    """The shape seen in the field: a Sparus II on a 0.5 m site, launch and recovery at the same
    point, every way out too steep. Run in a subprocess: an abort must not take pytest down."""
    from auvmission.terrain.synthetic import make_site

    bathy, _ = make_site(rows=500, cols=500, cell_size_m=0.5, seed=3).save(tmp_path)
    out = tmp_path / "plan.geojson"
    res = subprocess.run(
        [sys.executable, "-m", "auvmission", "plan", str(bathy), "--vehicle", "sparus2",
         "--planner", "tsp", "--launch", "358155.5,4679905.8", "--recover", "launch",
         "--budget", "200", "--iterations", "300", "--restarts", "1", "--seed", "5",
         "--param", "time_limit_s=1", "-o", str(out)],
        capture_output=True, text=True, timeout=300)
    assert res.returncode == 2, (res.returncode, res.stderr[-2000:])
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error: ")]
    assert len(errors) == 1 and "found no feasible plan" in errors[0], res.stderr[-2000:]
    assert "Check failed" not in res.stderr and "Traceback" not in res.stderr
    assert not out.exists()
