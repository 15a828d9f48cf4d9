"""A planner is one file: the registry finds a module dropped into the planners package (or a
third-party planner declared as an entry point) with no list to edit, the CLI plans with it, and
the shared conformance suite, which iterates the registry, runs it."""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap
from importlib import metadata
from pathlib import Path

import pytest
from click.testing import CliRunner

import auvmission.planners as planners_pkg
from auvmission.cli.main import cli
from auvmission.planners import base, get_planner, planner_names
from auvmission.planners.plan import SurveyPlan
from auvmission.terrain.synthetic import make_site

ROOT = Path(__file__).resolve().parents[2]

#: A new planner, written exactly as a built-in one is (relative imports into the package): a
#: random transect under another name, so that it passes the conformance suite.
PLANNER_FILE = '''
"""An example planner in a file of its own: no other file names it."""

from .base import Checks, Param, register
from .transects import RandomTransect


@register
class ExampleTransect(RandomTransect):
    """A random straight transect, under another name."""

    name = "example"
    parameters = {**RandomTransect.parameters,
                  "note": Param("x", "a parameter of its own, shown by --help", str)}
    checks = Checks(iterations=1, beats_transects_on=None)
'''

#: A helper module beside it registers nothing, and so adds no planner.
HELPER_FILE = '''
"""Helpers of the example planner."""

HELPER = 1
'''

#: A private module is not imported at all.
PRIVATE_FILE = '''
raise RuntimeError("a private module must not be imported by discovery")
'''


def write_planner_folder(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "example_planner.py").write_text(textwrap.dedent(PLANNER_FILE))
    (folder / "example_helpers.py").write_text(textwrap.dedent(HELPER_FILE))
    (folder / "_example_private.py").write_text(textwrap.dedent(PRIVATE_FILE))
    return folder


@pytest.fixture
def registry(monkeypatch):
    """The registry as it is now, put back afterwards with the package's ``__path__`` and the
    modules the test added."""
    base.discover()
    before = set(sys.modules)
    monkeypatch.setattr(base, "PLANNERS", dict(base.PLANNERS))
    monkeypatch.setattr(base, "_found", {**base._found, "modules": set(base._found["modules"])})
    monkeypatch.setattr(planners_pkg, "__path__", list(planners_pkg.__path__))
    yield base
    for name in set(sys.modules) - before:
        if name.startswith(("auvmission.planners.example", "ep_example")):
            del sys.modules[name]
            if name.startswith("auvmission.planners."):
                vars(planners_pkg).pop(name.rpartition(".")[2], None)


@pytest.fixture
def example_folder(tmp_path, registry):
    """A folder with the example planner's file, searched as part of the planners package."""
    folder = write_planner_folder(tmp_path / "more_planners")
    planners_pkg.__path__.append(str(folder))
    return folder


def test_the_builtin_planners_are_found_without_a_list():
    assert {"rrt", "mcts", "templates", "transect", "tsp"} <= set(planner_names())
    # the toolkit and helper modules register nothing
    assert all(isinstance(base.PLANNERS[n], type) and issubclass(base.PLANNERS[n], base.Planner)
               for n in planner_names())


def test_a_planner_in_a_new_file_is_found(example_folder):
    assert "example" not in base.PLANNERS
    names = planner_names()
    assert "example" in names
    p = get_planner("example", note="y")
    assert type(p).__module__ == "auvmission.planners.example_planner"
    assert p.params["note"] == "y"
    assert "auvmission.planners._example_private" not in sys.modules
    assert "auvmission.planners.example_helpers" in sys.modules  # imported, registered nothing
    assert len(names) == len(set(names))
    assert "example (default 10000 iterations per start):" in base.describe_parameters()


def test_the_cli_plans_with_a_planner_in_a_new_file(example_folder, tmp_path):
    bathy, _ = make_site(rows=80, cols=80, seed=0).save(tmp_path)
    out = tmp_path / "plan.geojson"
    res = CliRunner().invoke(cli, ["plan", str(bathy), "--vehicle", "bluerov2", "--budget",
                                   "400", "--planner", "example", "--restarts", "1",
                                   "--param", "note=z", "-o", str(out)])
    assert res.exit_code == 0, res.output
    plan = SurveyPlan.load(out)
    assert plan.planner == "example" and plan.length_m <= 400 + 1e-2
    # --help names it, beside its declared parameters
    res = CliRunner().invoke(cli, ["plan", "--help"])
    assert res.exit_code == 0
    assert re.search(r"--planner TEXT\s+[^\n]*example", res.output), res.output
    assert "note: a parameter of its own" in res.output


def test_two_planners_may_not_share_a_name(registry):
    class Twin(base.Planner):
        name = "rrt"

    with pytest.raises(ValueError, match="'rrt' is taken"):
        base.register(Twin)
    assert base.PLANNERS["rrt"].__name__ == "InfoRRT"


def _entry_points(*eps):
    def entry_points(**kw):
        return [ep for ep in eps if kw.get("group") == ep.group]

    return entry_points


def test_a_planner_declared_as_an_entry_point_is_found(registry, tmp_path, monkeypatch):
    (tmp_path / "ep_example_plugin.py").write_text(textwrap.dedent('''
        from auvmission.planners.base import Checks
        from auvmission.planners.transects import RandomTransect


        class PluginTransect(RandomTransect):  # no @register: the entry point names it
            name = "plugin_example"
            checks = Checks(iterations=1, beats_transects_on=None)
    '''))
    monkeypatch.syspath_prepend(str(tmp_path))
    group = base.ENTRY_POINT_GROUP
    assert group == "auvmission.planners"
    monkeypatch.setattr(metadata, "entry_points", _entry_points(
        metadata.EntryPoint("plugin", "ep_example_plugin:PluginTransect", group),
        metadata.EntryPoint("broken", "ep_example_missing_module", group),
        metadata.EntryPoint("other", "ep_example_plugin:PluginTransect", "another.group"),
    ))
    with pytest.warns(RuntimeWarning, match="broken = ep_example_missing_module"):
        base.discover(refresh=True)
    assert "plugin_example" in planner_names()
    assert type(get_planner("plugin_example")).__name__ == "PluginTransect"
    assert {"rrt", "mcts"} <= set(planner_names())  # a broken plug-in takes nothing down


#: The shared suites that iterate the registry (``planner_names()``).
SHARED_SUITES = ("tests/planners/test_conformance.py", "tests/planners/test_checked_legs.py",
                 "tests/planners/test_field_planning.py")


def test_a_planner_in_a_new_file_goes_through_the_shared_suites(tmp_path):
    """The conformance suite (and the checked-legs and field-planning ones) iterate the
    registry: run them, in a fresh interpreter whose planners package also searches the
    example's folder, on the example planner alone."""
    folder = write_planner_folder(tmp_path / "more_planners")
    code = (
        "import sys\n"
        "import auvmission.planners as p\n"
        "p.__path__.append(sys.argv[1])\n"
        "import pytest\n"
        "sys.exit(pytest.main(['-q', '-rA', '-o', 'addopts=', '-p', 'no:cacheprovider',\n"
        "                      '-k', 'example', *sys.argv[2:]]))\n"
    )
    out = subprocess.run([sys.executable, "-c", code, str(folder), *SHARED_SUITES],
                         capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert out.returncode == 0, out.stdout + out.stderr
    passed = re.findall(r"^PASSED (\S+)", out.stdout, re.M)
    for test in ("test_conformance.py::test_budget_and_constraints[example-0]",
                 "test_conformance.py::test_tight_vehicle[example-3]",
                 "test_conformance.py::test_same_seed_same_plan[example]",
                 "test_conformance.py::test_vehicle_limits_forbid_every_leg[example]",
                 "test_checked_legs.py::test_every_returned_leg_was_checked[example-crop-1]",
                 "test_field_planning.py::test_launch_recovery_and_zone_hold[example-2]"):
        assert f"tests/planners/{test}" in passed, out.stdout
    assert all("example" in t for t in passed), passed  # the built-in planners were left out
    assert not re.search(r"\b(failed|error)", out.stdout.splitlines()[-1]), out.stdout
