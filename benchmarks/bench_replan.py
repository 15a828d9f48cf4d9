"""The demo's one-step export, cold and warm, phase by phase: this checkout against another commit.

Times exactly this command, run from the checkout's root, a fresh process each time::

    auvmission export samples/duxbury_hull_5m.tif --vehicle sparus2 --budget 2500
        --launch 42.243922,-70.705927 --recover launch --avoid samples/duxbury_no_go.geojson
        -o OUT.xml --overwrite

(default iterations and restarts; ``OUT.xml`` is one path in a temporary folder, the same for
every run). *Cold*: a fresh, empty cache folder given through ``AUVMISSION_CACHE`` (which every
commit honours); *warm*: a second run with the same folder. The other commit (``--baseline``,
default ``HEAD``) is checked out in a temporary git worktree; each repeat runs the baseline's
pair and then this checkout's, so both meet the same machine load. Reported: medians over
``--repeats`` runs.

No instrumentation in the measured code is needed, so old commits can be measured too: each run
goes through a small driver (written to a temporary folder) that wraps named functions with
timers, by module and attribute, as their modules are imported (and the names other modules
imported them under), then calls the click group ``auvmission.cli.main:cli`` in-process with
``standalone_mode=False``. The phases (:data:`PHASES`):

* imports: every module loaded during the run (``auvmission.cli.main`` and all it pulls in,
  the command's lazy imports, numba on first use), timed in the import system
  (``_frozen_importlib._find_and_load``, which loads every module not loaded yet);
* raster: ``Bathymetry.open``; features: ``geometric_features``, ``encoded_for``,
  ``pipeline._load_features`` and ``.cached_geometric_features``; space: ``FeatureSpace.fit``,
  ``pipeline.fit_space``; held-out fits: ``HeldOutFits.fit`` and ``.score``, ``held_out_fits``,
  ``pipeline.cached_held_out_fits`` (the spaces they fit count here, not under space);
  planning: ``pipeline.run_planner``, ``plan_multistart``; validation: the gate,
  ``predive.export.export_plan`` (the mission built from the plan, lint, the file read back)
  and ``predive.validate.validate``, less writing; writing: ``formats.write_text`` and the
  export's ``atomic_write`` (its ``with`` body included); cache: every public function and method
  of ``auvmission.core.cache`` where that module exists (keys, reading and writing entries; what
  its ``get_or_compute`` computes counts for its own phase);
* other: the rest of the command (click, the vehicle, the problem's set-up, the summary).

Each moment of the run counts once, for the innermost phase running then (a phase nested in
itself counts once: only its outermost call), so the phases plus other add up to the total,
which is checked. A phase none of whose names a commit has (each is also tried under the
package's older flat layout) is "n/a"; one whose names are there but never called is 0. Also
checked: that the cold and the
warm runs write the same bytes, and whether the baseline writes what this checkout writes.

Scenario ``impossible``: the same export with ``--budget 300`` and a recovery point 2.6 km from
the launch: the time from after loading (total less imports and raster) to the error exit, and
the message's first line.

    python benchmarks/bench_replan.py [--repeats 3] [--baseline COMMIT | --no-baseline]
        [--scenario demo|impossible|all] [--out PATH] [--no-warmup]

Before the timed runs each checkout runs the export once with few iterations (not timed), so
that numba's kernel cache and the bytecode of a fresh worktree are in place for both; cold
means the site cache only. Writes ``benchmarks/results/replan.json`` and prints Markdown tables.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
from _common import git as _git  # noqa: E402

LAUNCH = "42.243922,-70.705927"
#: 2600 m due east of the launch, inside the raster (samples/duxbury_hull_5m.tif, EPSG:32619,
#: 5 m cells): the launch is E 359258.0 N 4678268.0, this point E 361858.0 N 4678268.0, over
#: 27.4 m of water (computed with rasterio and pyproj).
FAR_RECOVER = "42.244386,-70.674426"
SAMPLE = "samples/duxbury_hull_5m.tif"
NO_GO = "samples/duxbury_no_go.geojson"

#: The command's arguments (after ``auvmission``); OUT is replaced by the output path.
SCENARIOS = {
    "demo": ["export", SAMPLE, "--vehicle", "sparus2", "--budget", "2500", "--launch", LAUNCH,
             "--recover", "launch", "--avoid", NO_GO, "-o", "OUT", "--overwrite"],
    "impossible": ["export", SAMPLE, "--vehicle", "sparus2", "--budget", "300", "--launch",
                   LAUNCH, "--recover", FAR_RECOVER, "--avoid", NO_GO, "-o", "OUT",
                   "--overwrite"],
}
#: The untimed run before the timed ones, per checkout.
WARMUP = SCENARIOS["demo"][:-3] + ["--iterations", "200", "--restarts", "1", "-o", "OUT",
                                   "--overwrite"]

PHASES = ["imports", "raster", "features", "space", "held-out fits", "planning", "validation",
          "writing", "cache"]
CACHE_MODULE = "auvmission.core.cache"

#: (phase, "module:qualified.name", kind). kind "def": patched where it is defined and under every
#: name an auvmission module imported it as; "local": only that module's name (the lookup the
#: export makes), as a context manager whose ``with`` body counts too. The flat layout of older
#: commits (auvmission.bathymetry, auvmission.space, ...) is tried as well.
TARGETS = [
    ("raster", "auvmission.terrain.bathymetry:Bathymetry.open", "def"),
    ("raster", "auvmission.bathymetry:Bathymetry.open", "def"),
    ("features", "auvmission.terrain.features.geometric:geometric_features", "def"),
    ("features", "auvmission.features.geometric:geometric_features", "def"),
    ("features", "auvmission.pipeline:encoded_for", "def"),
    ("features", "auvmission.pipeline:_load_features", "def"),
    ("features", "auvmission.pipeline:cached_geometric_features", "def"),
    ("space", "auvmission.featurespace.space:FeatureSpace.fit", "def"),
    ("space", "auvmission.space:FeatureSpace.fit", "def"),
    ("space", "auvmission.pipeline:fit_space", "def"),
    ("held-out fits", "auvmission.featurespace.heldout:HeldOutFits.fit", "def"),
    ("held-out fits", "auvmission.featurespace.heldout:HeldOutFits.score", "def"),
    ("held-out fits", "auvmission.featurespace.heldout:held_out_fits", "def"),
    ("held-out fits", "auvmission.heldout:HeldOutFits.fit", "def"),
    ("held-out fits", "auvmission.heldout:HeldOutFits.score", "def"),
    ("held-out fits", "auvmission.heldout:held_out_fits", "def"),
    ("held-out fits", "auvmission.pipeline:cached_held_out_fits", "def"),
    ("planning", "auvmission.pipeline:run_planner", "def"),
    ("planning", "auvmission.planners.base:plan_multistart", "def"),
    ("validation", "auvmission.predive.export:export_plan", "def"),
    ("validation", "auvmission.export:export_plan", "def"),
    ("validation", "auvmission.predive.validate:validate", "def"),
    ("validation", "auvmission.validate:validate", "def"),
    ("writing", "auvmission.formats:write_text", "def"),
    ("writing", "auvmission.predive.export:atomic_write", "local"),
    ("writing", "auvmission.export:atomic_write", "local"),
]
#: Phases whose nested calls of some other phases count for them: phase -> the phases it absorbs
#: (the held-out fits fit feature spaces of their own).
ABSORBS = {"held-out fits": ["space"]}

#: The driver one timed run executes: ``python driver.py SPEC.json`` (SPEC: args, targets, ...).
DRIVER = r'''
import functools, importlib.util, json, sys, threading, time, traceback

spec = json.load(open(sys.argv[1]))
pc = time.perf_counter
MAIN = threading.get_ident()
PHASES, CACHE = spec["phases"], spec["cache_module"]
ABSORBER = {}                   # phase -> the phases that absorb it
for outer, inner in spec["absorbs"].items():
    for p in inner:
        ABSORBER.setdefault(p, set()).add(outer)
acc = {p: 0.0 for p in PHASES + ["other"]}
calls = {p: 0 for p in PHASES}
stack = ["other"]
clock = [None]                  # the time of the last switch; None: not started
found = {}                      # target -> "patched" | why not
imported = []                   # [module, seconds] of every outermost import
name_of_import = [None]
patching = [True]
aliases = {}                    # id(original) -> (original, wrapper), for "def" functions


def enter(phase):
    if clock[0] is None or threading.get_ident() != MAIN:
        return False
    top = stack[-1]
    eff = phase
    if phase in ABSORBER:
        eff = next((s for s in reversed(stack) if s in ABSORBER[phase]), phase)
    if eff == phase and phase not in stack:
        calls[phase] += 1       # only the outermost call of a phase counts
        if phase == "imports":
            imported.append([name_of_import[0], 0.0])
    now = pc()
    acc[top] += now - clock[0]
    clock[0] = now
    stack.append(eff)
    return True


def leave(token):
    if not token:
        return
    now = pc()
    acc[stack.pop()] += now - clock[0]
    clock[0] = now


def timed(fn, phase):
    @functools.wraps(fn)
    def wrapper(*a, **k):
        token = enter(phase)
        try:
            return fn(*a, **k)
        finally:
            leave(token)
    wrapper.__bench_original__ = fn
    return wrapper


class TimedCM:
    def __init__(self, cm, phase):
        self.cm, self.phase, self.token = cm, phase, False

    def __enter__(self):
        self.token = enter(self.phase)
        try:
            return self.cm.__enter__()
        except BaseException:
            leave(self.token)
            raise

    def __exit__(self, *exc):
        try:
            return self.cm.__exit__(*exc)
        finally:
            leave(self.token)


def timed_cm(fn, phase):
    @functools.wraps(fn)
    def wrapper(*a, **k):
        token = enter(phase)
        try:
            cm = fn(*a, **k)
        finally:
            leave(token)
        return TimedCM(cm, phase)
    wrapper.__bench_original__ = fn
    return wrapper


def sweep(module):
    """Point ``module``'s names of wrapped functions at the wrappers."""
    for name, value in list(vars(module).items()):
        hit = aliases.get(id(value))
        if hit is not None and hit[0] is value:
            setattr(module, name, hit[1])


def sweep_all():
    for name, module in list(sys.modules.items()):
        if module is not None and (name == "auvmission" or name.startswith("auvmission.")):
            sweep(module)


def patch_attr(owner, name, phase, kind="def"):
    """Wrap ``owner.name`` (a function of a module, or a method of a class, looked up through
    the MRO, classmethod and staticmethod kept as they are)."""
    if isinstance(owner, type):
        raw = next((k.__dict__[name] for k in owner.__mro__ if name in k.__dict__), None)
        if raw is None:
            return "n/a (no attribute)"
        if getattr(raw, "__bench_original__", None) is not None:
            return "patched"
        if isinstance(raw, (classmethod, staticmethod)):
            new = type(raw)(timed(raw.__func__, phase))
        elif callable(raw) and not isinstance(raw, type):
            new = timed(raw, phase)
        else:
            return "n/a (not a function)"
        setattr(owner, name, new)
        return "patched"
    fn = getattr(owner, name, None)
    if fn is None:
        return "n/a (no attribute)"
    if getattr(fn, "__bench_original__", None) is not None:
        return "patched"
    if not callable(fn) or isinstance(fn, type):
        return "n/a (not a function)"
    new = (timed_cm if kind == "local" else timed)(fn, phase)
    setattr(owner, name, new)
    if kind == "def":
        aliases[id(fn)] = (fn, new)
        sweep_all()
    return "patched"


def patch_target(target, phase, kind):
    modname, qual = target.split(":")
    obj = sys.modules[modname]
    parts = qual.split(".")
    for part in parts[:-1]:
        obj = getattr(obj, part, None)
        if obj is None:
            return "n/a (no attribute)"
    return patch_attr(obj, parts[-1], phase, kind)


def patch_cache(module):
    """Every public function and method defined in the site-cache module (its private helpers
    run inside those)."""
    n = 0
    for name, value in list(vars(module).items()):
        if name.startswith("_") or getattr(value, "__module__", None) != module.__name__:
            continue
        if isinstance(value, type):
            for attr, raw in list(vars(value).items()):
                if attr.startswith("_") or isinstance(raw, property):
                    continue
                fn = raw.__func__ if isinstance(raw, (classmethod, staticmethod)) else raw
                if callable(fn) and not isinstance(fn, type):
                    n += patch_attr(value, attr, "cache") == "patched"
        elif callable(value):
            n += patch_attr(module, name, "cache") == "patched"
    return n


def on_loaded(name):
    module = sys.modules.get(name)
    if module is None or not patching[0]:
        return  # after the run: nothing more is patched
    for phase, target, kind in spec["targets"]:
        if target.split(":")[0] == name and found.get(target) != "patched":
            found[target] = patch_target(target, phase, kind)
    if name == CACHE:
        found[CACHE + ":*"] = f"patched {patch_cache(module)} functions"
    sweep(module)


# the import system: every module not loaded yet goes through _find_and_load
_bootstrap = sys.modules["_frozen_importlib"]
_find_and_load = _bootstrap._find_and_load


def find_and_load(name, *a, **k):
    name_of_import[0] = name
    outer = "imports" not in stack
    token = enter("imports")
    t = pc()
    try:
        module = _find_and_load(name, *a, **k)
        if name == "auvmission" or name.startswith("auvmission."):
            on_loaded(name)
        return module
    finally:
        if token and outer:
            imported[-1][1] = pc() - t
        leave(token)


_bootstrap._find_and_load = find_and_load

sys.argv = ["auvmission", *spec["args"]]
code, crash = 0, None
t0 = clock[0] = pc()
t_import = pc()
import auvmission.cli.main  # noqa: E402
import click  # noqa: E402  (loaded by the line above already)
t_import = pc() - t_import
try:
    rv = auvmission.cli.main.cli.main(args=spec["args"], prog_name="auvmission",
                                      standalone_mode=False)
    code = rv if isinstance(rv, int) else 0
except SystemExit as exc:
    code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
except click.exceptions.ClickException as exc:
    exc.show()
    code = exc.exit_code
except click.exceptions.Abort:
    code = 1
except BaseException as exc:  # a fault: the traceback goes to stderr, the timings still out
    traceback.print_exc()
    code, crash = 70, f"{type(exc).__name__}: {exc}"
t1 = pc()
acc[stack[-1]] += t1 - clock[0]
clock[0] = None
patching[0] = False
wall = t1 - t0

def exists(target):
    """After the run: whether a name the run never imported is there (then its phase is 0)."""
    mod, _, qual = target.partition(":")
    try:
        obj = importlib.import_module(mod)
    except Exception:
        return "n/a (no module)"
    for part in qual.split(".") if qual else ():
        obj = getattr(obj, part, None)
        if obj is None:
            return "n/a (no attribute)"
    return "there (never imported)"


for phase, target, kind in spec["targets"]:
    if target not in found:
        found[target] = exists(target)
if CACHE + ":*" not in found:
    found[CACHE + ":*"] = exists(CACHE)
have = {p: any(not found.get(t, "n/a").startswith("n/a") for ph, t, _ in spec["targets"]
               if ph == p) for p in PHASES}
have["imports"] = True
have["cache"] = not found[CACHE + ":*"].startswith("n/a")
phases = {p: (acc[p] if have[p] else None) for p in PHASES}
out = {"phases": phases, "other": acc["other"], "total": wall,
       "sum_check": sum(acc.values()) - wall, "calls": calls, "targets": found,
       "import_cli_main_s": t_import, "slowest_imports": sorted(imported, key=lambda x: -x[1])[:8],
       "exit_code": code, "crash": crash, "stack_left": stack[1:], "package": auvmission.__file__}
sys.stdout.flush()
print("\nBENCH_PHASES " + json.dumps(out), flush=True)
'''



def _error_line(stderr: str) -> str | None:
    """The first line of the error message (progress bars' carriage returns dropped)."""
    lines = [part.strip() for line in stderr.splitlines() for part in line.split("\r")]
    for line in lines:
        if line.lower().startswith("error"):
            return line
    return None


def _run(tree: Path, args: list, cache: Path, out: Path, tmp: Path) -> dict:
    """One fresh process of the driver in ``tree``; the phases, the exit and the file written."""
    spec = tmp / "spec.json"
    driver = tmp / "driver.py"
    if not driver.exists():
        driver.write_text(DRIVER)
    if out.exists():
        out.unlink()
    spec.write_text(json.dumps({
        "args": [str(out) if a == "OUT" else a for a in args], "targets": TARGETS,
        "phases": PHASES, "absorbs": ABSORBS, "cache_module": CACHE_MODULE}))
    env = dict(os.environ, PYTHONPATH=str(tree), AUVMISSION_CACHE=str(cache))
    env.pop("AUVMISSION_DEBUG", None)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, str(driver), str(spec)], env=env, cwd=tree,
                          capture_output=True, text=True)
    process = time.perf_counter() - t0
    marks = [line for line in proc.stdout.splitlines() if line.startswith("BENCH_PHASES ")]
    if not marks:
        raise SystemExit(f"the driver gave no timings (exit {proc.returncode}) in {tree}:\n"
                         f"{proc.stderr[-3000:]}")
    r = json.loads(marks[-1][len("BENCH_PHASES "):])
    if not Path(r["package"]).resolve().is_relative_to(tree.resolve()):
        raise SystemExit(f"the run in {tree} imported auvmission from {r['package']}")
    if r["crash"]:
        raise SystemExit(f"the export crashed in {tree}: {r['crash']}\n{proc.stderr[-3000:]}")
    r["process"] = process
    r["message"] = _error_line(proc.stderr)
    data = out.read_bytes() if out.exists() else None
    r["file_sha256"] = hashlib.sha256(data).hexdigest() if data is not None else None
    r["file_bytes"] = len(data) if data is not None else None
    return r


def _median(values):
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


def _fmt(v) -> str:
    return "n/a" if v is None else f"{v:.2f}"


def _summary(runs: list) -> dict:
    med = {p: _median([r["phases"][p] for r in runs]) if all(r["phases"][p] is not None
                                                          for r in runs) else None
           for p in PHASES}
    for key in ("other", "total", "process"):
        med[key] = _median([r[key] for r in runs])
    med["after loading"] = _median([r["total"] - r["phases"]["imports"]
                                    - (r["phases"]["raster"] or 0) for r in runs])
    return med


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--baseline", default="HEAD", help="the commit to compare against (HEAD)")
    ap.add_argument("--no-baseline", action="store_true", help="time this checkout only")
    ap.add_argument("--scenario", choices=["demo", "impossible", "all"], default="all")
    ap.add_argument("--no-warmup", action="store_true",
                    help="skip the untimed run per checkout (numba's cache, bytecode)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "replan.json"))
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be at least 1")
    scenarios = ["demo", "impossible"] if args.scenario == "all" else [args.scenario]
    head = _git("rev-parse", "--short", "HEAD")
    dirty = bool(_git("status", "--porcelain", "--untracked-files=no"))
    base = None if args.no_baseline else _git("rev-parse", "--short", args.baseline)
    result = {
        "baseline": base, "current": head + ("+changes" if dirty else ""),
        "repeats": args.repeats, "scenarios": scenarios,
        "commands": {s: "auvmission " + " ".join(SCENARIOS[s]).replace("OUT", "OUT.xml")
                     for s in scenarios},
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "platform": platform.platform(), "loadavg_start": list(os.getloadavg())},
        "phases": PHASES + ["other", "total"],
        "notes": "seconds; medians over the repeats; total = the phases + other (in the "
                 "process, from before importing auvmission to the exit); process = the "
                 "parent's wall time of the process (interpreter start and exit included)",
    }
    with tempfile.TemporaryDirectory(prefix="bench_replan_") as tmpdir:
        tmp = Path(tmpdir)
        out = tmp / "out" / "OUT.xml"  # one path for every run, so files compare byte for byte
        out.parent.mkdir()
        trees = [("current", ROOT)]
        if base is not None:
            wt = tmp / "baseline"
            _git("worktree", "add", "--detach", str(wt), args.baseline)
            trees.insert(0, ("baseline", wt))
        try:
            if not args.no_warmup:
                for which, tree in trees:
                    cache = Path(tempfile.mkdtemp(prefix="warmup_", dir=tmp))
                    t = time.perf_counter()
                    _run(tree, WARMUP, cache, out, tmp)
                    print(f"warm-up {which}: {time.perf_counter() - t:.1f} s", flush=True)
            runs = {s: {w: {"cold": [], "warm": []} for w, _ in trees} for s in scenarios}
            for rep in range(args.repeats):
                for s in scenarios:
                    for which, tree in trees:
                        cache = Path(tempfile.mkdtemp(prefix=f"cache_{which}_", dir=tmp))
                        for state in ("cold", "warm"):
                            r = _run(tree, SCENARIOS[s], cache, out, tmp)
                            runs[s][which][state].append(r)
                            if abs(r["sum_check"]) > 1e-6:
                                raise SystemExit(f"{s} {which} {state}: the phases add up to "
                                                 f"{r['sum_check']:+.6f} s off the total")
                            print(f"[{rep + 1}/{args.repeats}] {s} {which} {state}: "
                                  f"{r['total']:.2f} s (process {r['process']:.2f} s), exit "
                                  f"{r['exit_code']}"
                                  + (f": {r['message']}" if r["exit_code"] else ""), flush=True)
        finally:
            if base is not None:
                _git("worktree", "remove", "--force", str(wt))
    result["machine"]["loadavg_end"] = list(os.getloadavg())
    for s in scenarios:
        entry = {}
        for which, _ in trees:
            entry[which] = {}
            for state in ("cold", "warm"):
                rs = runs[s][which][state]
                entry[which][state] = {
                    "median": _summary(rs),
                    "exit_codes": sorted({r["exit_code"] for r in rs}),
                    "message": next((r["message"] for r in rs if r["message"]), None),
                    "runs": rs,
                }
        for state in ("cold", "warm"):
            if base is not None:
                b = entry["baseline"][state]["median"]["total"]
                c = entry["current"][state]["median"]["total"]
                entry.setdefault("ratio_total", {})[state] = b / c if c else None
        shas = {w: {st: {r["file_sha256"] for r in runs[s][w][st]} for st in ("cold", "warm")}
                for w, _ in trees}

        def same(a: set, b: set):
            if None in a or None in b:
                return None  # no file written
            return len(a | b) == 1

        entry["same_file"] = {f"{w}_cold_warm": same(shas[w]["cold"], shas[w]["warm"])
                              for w, _ in trees}
        if base is not None:
            entry["same_file"]["baseline_vs_current"] = same(
                shas["baseline"]["cold"] | shas["baseline"]["warm"],
                shas["current"]["cold"] | shas["current"]["warm"])
        # the phases and other telescope to the total in the process; the total lies within
        # the parent's wall time of the process
        entry["phases_add_up"] = all(abs(r["sum_check"]) <= 1e-6 and r["total"] <= r["process"]
                                     for w, _ in trees for st in ("cold", "warm")
                                     for r in runs[s][w][st])
        result[s] = entry
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    _print_tables(result, scenarios, [w for w, _ in trees])
    print(f"\nwritten {args.out}")


def _yes(v) -> str:
    return "n/a (no file)" if v is None else ("yes" if v else "no")


def _print_tables(result, scenarios, whiches):
    cols = [(w, st) for w in whiches for st in ("cold", "warm")]
    head = "| " + " | ".join(f"{w} {st}" for w, st in cols) + " |"
    rule = "|---" + "|---:" * len(cols) + "|"
    for s in scenarios:
        e = result[s]
        print(f"\n### {s}: `{result['commands'][s]}`\n")
        rows = PHASES + ["other", "total", "process"]
        if s == "impossible":
            rows = ["after loading"] + rows
        print("| phase (s) " + head)
        print(rule)
        for p in rows:
            print(f"| {p} | " + " | ".join(_fmt(e[w][st]["median"][p]) for w, st in cols) + " |")
        if s == "impossible":
            print("| exit code | " + " | ".join(",".join(map(str, e[w][st]["exit_codes"]))
                                               for w, st in cols) + " |")
        print()
        if "ratio_total" in e:
            r = e["ratio_total"]
            print(f"baseline / current, total: cold {_fmt(r['cold'])}x, warm {_fmt(r['warm'])}x")
        if s == "impossible":
            for w in whiches:
                print(f"{w} message: {e[w]['cold']['message'] or '(none)'}")
        else:
            print("same file cold and warm (current): " + _yes(e["same_file"]["current_cold_warm"]))
            if "baseline_cold_warm" in e["same_file"]:
                print("same file cold and warm (baseline): "
                      + _yes(e["same_file"]["baseline_cold_warm"]))
                print("baseline's file = current's: "
                      + _yes(e["same_file"]["baseline_vs_current"]))
        print("phases + other = total: " + ("yes" if e["phases_add_up"] else "NO"))


if __name__ == "__main__":
    main()
