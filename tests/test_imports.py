"""The package's import structure: no cycle between its modules, and no import of the package's
own modules hidden inside a function (such imports only dodge cycles). Third-party imports
inside functions are allowed: optional extras (torch) and heavy libraries the CLI should not pay
for at start-up."""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "auvmission"


def _modules() -> dict:
    out = {}
    for p in PKG.rglob("*.py"):
        parts = p.relative_to(PKG.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = p
    return out


MODULES = _modules()


def _targets(mod: str, node) -> list:
    """The package modules an import statement in ``mod`` imports."""
    is_pkg = MODULES[mod].name == "__init__.py"
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    elif node.level:
        base = mod.split(".") if is_pkg else mod.split(".")[:-1]
        base = base[:len(base) - (node.level - 1)]
        pkg = ".".join(base + ([node.module] if node.module else []))
        names = [f"{pkg}.{a.name}" if f"{pkg}.{a.name}" in MODULES else pkg for a in node.names]
    else:
        names = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in MODULES
                 else node.module for a in node.names]
    return [n for n in names if n in MODULES]


def _imports(mod: str):
    """(module-level targets, [(function, target), ...] of imports inside functions)."""
    tree = ast.parse(MODULES[mod].read_text())
    top, inner = set(), []

    def visit(node, func):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                visit(child, child.name)
            elif isinstance(child, (ast.Import, ast.ImportFrom)):
                for t in _targets(mod, child):
                    if func is None:
                        top.add(t)
                    else:
                        inner.append((func, t))
            else:
                visit(child, func)

    visit(tree, None)
    return top, inner


def test_no_import_cycle():
    graph = {m: _imports(m)[0] - {m} for m in MODULES}
    # a package's __init__ importing its own submodules is not a cycle through the package
    state, stack = {}, []

    def dfs(m):
        state[m] = "open"
        stack.append(m)
        for t in sorted(graph[m]):
            if t.startswith(m + "."):
                continue
            if state.get(t) == "open":
                cycle = stack[stack.index(t):] + [t]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if t not in state:
                dfs(t)
        stack.pop()
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            dfs(m)


def test_no_package_import_hidden_in_a_function():
    hidden = []
    for m in sorted(MODULES):
        if m.startswith("auvmission.cli"):
            continue  # commands import the library lazily for start-up time
        for func, target in _imports(m)[1]:
            hidden.append(f"{m}.{func} imports {target}")
    assert hidden == []


def test_light_commands_do_not_load_the_compiled_kernels(tmp_path):
    """`auvmission --help`, `info` and `export` of a saved plan start without numba (whose
    import and first compiled call take about half a second): checked in a fresh interpreter."""
    import subprocess
    import sys

    from click.testing import CliRunner

    from auvmission.cli.main import cli

    root = PKG.parent
    crop = root / "tests" / "data" / "duxbury_hull_5m_200x200.tif"
    plan = tmp_path / "plan.geojson"
    res = CliRunner().invoke(cli, ["plan", str(crop), "--vehicle", "bluerov2", "--budget", "400",
                                   "--iterations", "100", "--restarts", "1", "-o", str(plan)])
    assert res.exit_code == 0, res.output
    code = (
        "import sys\n"
        "from click.testing import CliRunner\n"
        "from auvmission.cli.main import cli\n"
        "crop, plan, out = sys.argv[1:]\n"
        "for args in (['--help'], ['info', crop], ['export', plan, '--vehicle', 'bluerov2',\n"
        "                                          '-o', out]):\n"
        "    res = CliRunner().invoke(cli, args)\n"
        "    assert res.exit_code == 0, res.output\n"
        "print('numba' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code, str(crop), str(plan),
                          str(tmp_path / "dive.waypoints")], capture_output=True, text=True,
                         timeout=120, cwd=root)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "dive.waypoints").exists()
    assert out.stdout.strip() == "False"


def test_cache_list_and_a_geometric_plan_stay_light(tmp_path):
    """`auvmission cache list` reads only the entries' headers: no torch, scikit-learn, OR-Tools,
    rasterio or numba (not even numpy). A geometric plan, cold and then warm from the site
    cache, loads neither torch nor OR-Tools, and warm not scikit-learn either (the cached space
    labels with numpy). Each checked in a fresh interpreter."""
    import subprocess
    import sys

    from auvmission.core.cache import SiteCache

    root = PKG.parent
    cache = tmp_path / "cache"
    SiteCache(cache).store("space", "0" * 64, {"a": 1}, site={"name": "site.tif"})
    heavy = ("torch", "sklearn", "ortools", "rasterio", "numba", "numpy")
    code = (
        "import sys\n"
        "from auvmission.cli.main import cli\n"
        "try:\n"
        "    cli(['cache', 'list', '--cache-dir', sys.argv[1]])\n"
        "except SystemExit as exc:\n"
        "    assert not exc.code, exc.code\n"
        f"print(sorted(m for m in {heavy!r} if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code, str(cache)], capture_output=True,
                         text=True, timeout=120, cwd=root)
    assert out.returncode == 0, out.stderr
    assert "1 entry" in out.stdout
    assert out.stdout.strip().splitlines()[-1] == "[]"
    from auvmission.terrain.synthetic import make_site

    site, _ = make_site(rows=50, cols=50, seed=0).save(tmp_path)
    code = (
        "import sys\n"
        "from click.testing import CliRunner\n"
        "from auvmission.cli.main import cli\n"
        "site, cache, out = sys.argv[1:]\n"
        "res = CliRunner().invoke(cli, ['plan', site, '--vehicle', 'bluerov2', '--budget',\n"
        "                               '300', '--iterations', '50', '--restarts', '1',\n"
        "                               '--cache-dir', cache, '-o', out, '--overwrite'])\n"
        "assert res.exit_code == 0, res.output\n"
        "print(sorted(m for m in ('torch', 'ortools', 'sklearn') if m in sys.modules))\n"
    )
    runs = []
    for _ in range(2):  # cold, then warm: each in a fresh interpreter
        out = subprocess.run([sys.executable, "-c", code, str(site), str(tmp_path / "plan-cache"),
                              str(tmp_path / "plan.geojson")], capture_output=True, text=True,
                             timeout=300, cwd=root)
        assert out.returncode == 0, out.stderr
        runs.append(out.stdout.strip().splitlines()[-1])
    # cold fits the space with scikit-learn; warm reads it back with numpy alone
    assert runs == ["['sklearn']", "[]"], runs


#: The package's layers, lowest first: a module imports only from its own layer and the layers
#: below it. Each layer lists module-name prefixes (relative to ``auvmission``); a module belongs
#: to the layer of its longest matching prefix. The folders read in the order the data flows;
#: two low parts of folders sit below the rest of their folder because the mission model and
#: the formats need them: the payload and the energy of ``vehicle/`` (the profile above, as it
#: names the formats a vehicle loads) and the leg geometry of ``motion/`` (legs, turns, the drift
#: corridor, the field geometry; the checks above, as they read the profile).
LAYERS = (
    ("", "core", "limits"),  # "": the package's __init__ (its version)
    ("vehicle.payload", "vehicle.energy"),
    ("motion.legs", "motion.turns", "motion.corridor", "motion.field"),
    ("mission",),
    ("formats",),
    ("vehicle",),
    ("motion",),
    ("terrain",),
    ("featurespace",),
    ("plot",),
    ("predive",),
    ("planners",),
    ("pipeline", "campaign", "review"),
    ("link",),
    ("evaluate",),
    ("cli", "__main__"),
)


def _layer(module: str) -> int:
    name = module.removeprefix("auvmission").removeprefix(".")
    best, where = -1, None
    for i, prefixes in enumerate(LAYERS):
        for p in prefixes:
            if (name == p or (p and name.startswith(p + "."))) and len(p) > best:
                best, where = len(p), i
    assert where is not None, f"{module} is in no layer of LAYERS; add it"
    return where


def test_no_import_points_up_the_layers():
    """Every module imports only from its own layer or those below it (:data:`LAYERS`)."""
    up = []
    for m in sorted(MODULES):
        for t in sorted(_imports(m)[0] - {m}):
            if _layer(t) > _layer(m):
                up.append(f"{m} (layer {_layer(m)}) imports {t} (layer {_layer(t)})")
    assert up == [], "\n".join(up)


def test_the_packages_top_is_a_dozen_entries():
    """The folders a newcomer reads first: the package's top holds its subpackages and a few
    modules, not the modules that belong in them."""
    top = sorted(p.name for p in PKG.iterdir()
                 if not p.name.startswith((".", "_")) and p.name != "py.typed"
                 and (p.suffix == ".py" or (p / "__init__.py").exists()))
    assert len(top) <= 17, top
    every_layer_used = {_layer(m) for m in MODULES}
    assert every_layer_used == set(range(len(LAYERS))), "a layer of LAYERS holds no module"
