"""``auvmission evaluate``: planners x runs against random transects, as the paper's tables."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from .common import (
    PlannerCommand,
    area_option,
    budget_option,
    cache_options,
    check_outputs,
    crs_option,
    echo_warnings,
    features_option,
    field_options,
    habitat_option,
    handle_errors,
    interruption,
    iterations_option,
    launch_candidates_option,
    output_option,
    overwrite_option,
    param_option,
    restarts_option,
    seed_option,
    time_limit_option,
    band_option,
    values_option,
    vehicle_option,
)


def _planner_params(items, planners) -> dict:
    """``["rrt.k_nearest=30", "mcts.n_rollouts=8"]`` -> ``{"rrt": {"k_nearest": 30}, ...}``."""
    from ..core.errors import InputError
    from ..pipeline import parse_params

    out: dict = {}
    for item in items or ():
        head, _, _ = item.partition("=")
        if "." not in head:
            raise InputError(f"--param {item!r}: write it as PLANNER.KEY=VALUE "
                             "(e.g. rrt.k_nearest=30)")
        name, rest = item.split(".", 1)
        if name not in planners:
            raise InputError(f"--param {item!r}: planner {name!r} is not in --planners "
                             f"({', '.join(planners)})")
        out.setdefault(name, {}).update(parse_params([rest]))
    return out


def _numbers(text, flag, kind=float, example="1000,2500,5000,10000"):
    from ..core.errors import InputError

    try:
        vals = [kind(t) for t in str(text).replace(" ", "").split(",") if t]
    except ValueError:
        vals = []
    if not vals or any(not v > 0 for v in vals):
        raise InputError(f"{flag} {text!r}: give positive numbers separated by commas, "
                         f"e.g. {example}")
    return vals


@click.command("evaluate", cls=PlannerCommand)
@click.argument("bathy", nargs=-1, required=True, type=click.Path(dir_okay=False))
@vehicle_option()
@budget_option("evaluate")
@click.option("--budgets", default=None, metavar="B1,B2,...",
              help="Budget study instead: evaluate at each budget (m), e.g. 1000,2500,5000,10000, "
              "and plot M_K and M_C against the budget.")
@click.option("--planners", default="rrt,mcts,templates,tsp", show_default=True,
              help="Planners to compare, comma separated.")
@click.option("--runs", type=int, default=10, show_default=True,
              help="Runs per planner, each with its own seed.")
@features_option("evaluate")
@habitat_option("evaluate")
@iterations_option("evaluate")
@time_limit_option("evaluate")
@restarts_option("evaluate")
@click.option("--transects", type=int, default=100, show_default=True,
              help="Random straight transects of the budget's length averaged into L_B.")
@click.option("--jobs", "--workers", "jobs", type=int, default=None,
              help="Worker processes of the local pool or of the Dask LocalCluster "
              "(--scheduler dask). Default: one per CPU core.")
@click.option("--scheduler", default="local", show_default=True, metavar="SPEC",
              help="Where the tasks run: 'local' (a process pool), 'dask' (a Dask LocalCluster on "
              "this machine) or the address of a running Dask scheduler, e.g. "
              "tcp://10.0.0.5:8786 (needs the extra auvmission[distributed]).")
@click.option("--resume", is_flag=True, default=False,
              help="Finish an interrupted evaluation into the same -o folder: the tasks recorded "
              "in its tasks.json are not run again (failed ones are).")
@seed_option("evaluate")
@param_option("evaluate")
@output_option("evaluate")
@click.option("--eval-centres", type=int, default=10, show_default=True,
              help="K, the k-means centres of the held-out M_K.")
@click.option("--eval-fits", type=int, default=5, show_default=True,
              help="Independent held-out feature-space fits every path is scored on (at least 5).")
@click.option("--k-sweep", default="5,10,20", show_default=True, metavar="K1,K2,...",
              help="Other Ks at which the held-out M_K / L_B is also reported.")
@click.option("--no-figures", is_flag=True, default=False, help="Write only the JSON and Markdown.")
@click.option("--campaign", "campaign", is_flag=True, default=False,
              help="Instead: one dive of 2 x --budget against two dives of --budget from the "
              "best two launch points (of --launch-candidates, default the flyable points "
              "nearest the centres of the raster's four quadrants), by held-out M_K and M_C "
              "over --runs seeds; writes campaign.json and campaign.md.")
@launch_candidates_option("evaluate")
@click.option("--baseline", "baseline", default=None,
              type=click.Choice(["lawnmower", "broad-grid"]),
              help="Also score a baseline on the same held-out fits: 'lawnmower' (a full-coverage "
              "lawnmower along the site's long axis, its prefix of each budget, and the budget "
              "equivalence: the lawnmower length that reaches each planner's held-out M_K and "
              "M_C, as a ratio to the budget) or 'broad-grid' (the paper's five-segment broad "
              "grid of each budget). Writes a table into results.md / sweep.md, the numbers "
              "into results.json / sweep.json and baseline_equivalence.png.")
@click.option("--line-spacing", "line_spacing", type=float, default=None, metavar="M",
              help="Lawnmower line spacing (m). Default: the camera's across-track footprint at "
              "the survey altitude less --side-overlap.")
@click.option("--side-overlap", "side_overlap", type=float, default=20.0, show_default=True,
              metavar="PCT", help="Side overlap of neighbouring lawnmower lines' image swaths "
              "(%), for the default line spacing.")
@field_options
@area_option
@values_option
@band_option
@crs_option
@overwrite_option
@cache_options("evaluate")
@handle_errors
def evaluate(bathy, vehicle, budget, budgets, planners, runs, features, habitat, iterations,
             time_limit, restarts, transects, jobs, scheduler, resume, seed, params, eval_centres,
             eval_fits, k_sweep, output, no_figures, campaign, launch_candidates, launch, recover,
             recover_radius, avoid, avoid_buffer, area, values, raster_crs, overwrite, band,
             cache_dir, no_cache, baseline=None, line_spacing=None, side_overlap=20.0):
    """Run every planner --runs times over BATHY and compare them with the mean of --transects
    random transects (L_B): writes results.json, results.md and the figures into -o FOLDER, and
    prints the tables.

    Two tables: held-out (every path scored on --eval-fits feature-space fits the planners never
    saw: M_K, M_C and M_K / L_B, with a K sweep) and in-sample (the planners' own feature space:
    M_PD, M_K, M_C, D and M_H, as the paper's Tables 1 and 2). Quote the held-out numbers.

    With several BATHY files: every site at every budget (--budget or --budgets) in one run, one
    results.json and one results.md with the tables of each site and budget (no figures).
    Every finished task is recorded in FOLDER/tasks.json as it finishes; after an interruption,
    the same command with --resume runs only the rest."""
    from ..core.errors import AuvMissionError, InputError
    from ..evaluate import (
        FIGURES,
        JOURNAL,
        Journal,
        ProblemSpec,
        budget_sweep,
        check_results_folder,
        check_scheduler,
        evaluate_site_list,
        make_scheduler,
        with_budget,
    )
    from ..evaluate import evaluate as run_evaluation
    from ..evaluate.campaign import OUTPUTS as CAMPAIGN_OUTPUTS
    from ..featurespace.heldout import HeldOutFits
    from ..evaluate.baselines import EQUIVALENCE_FIGURE
    from .common import check_recover_radius_needs_point, site_cache

    check_recover_radius_needs_point(recover, recover_radius)
    cache = site_cache(cache_dir, no_cache)

    # every name an evaluation may write into the folder, whichever kind it is
    writes = ("results.json", "results.md", *FIGURES, JOURNAL, "sweep.json", "sweep.md",
              "budget_sweep.png", *CAMPAIGN_OUTPUTS, EQUIVALENCE_FIGURE)
    check_outputs({"BATHY": bathy, "--habitat": habitat, "--features": features,
                   "--launch-candidates": launch_candidates, "--avoid": avoid, "--area": area,
                   "--vehicle": vehicle}, {"-o": [Path(output) / n for n in writes]})

    names = [p.strip() for p in planners.split(",") if p.strip()]
    if not names:
        raise InputError("--planners: give at least one planner, e.g. rrt,mcts")
    sites = list(dict.fromkeys(bathy))
    several = len(sites) > 1
    sweep = budgets is not None
    if not sweep and budget is None:
        raise InputError("give --budget METRES (or --budgets B1,B2,... for the budget study)")
    blist = _numbers(budgets, "--budgets") if sweep else None
    scheduler = check_scheduler(scheduler)
    make_scheduler(scheduler, jobs)  # checks --jobs, and that Dask is installed, before any work
    if "://" in scheduler and jobs is not None:
        echo_warnings([f"--jobs is not used with --scheduler {scheduler}: the cluster's workers "
                       "run the tasks"])
    kw = dict(runs=runs, iterations=iterations, time_limit=time_limit, restarts=restarts,
              n_transects=transects, seed=seed, jobs=jobs, progress=True,
              params=_planner_params(params, names), n_fits=eval_fits, eval_centres=eval_centres,
              k_sweep=_numbers(k_sweep, "--k-sweep", int, "5,10,20"), scheduler=scheduler)
    HeldOutFits(n_fits=eval_fits, n_centres=eval_centres, k_sweep=tuple(kw["k_sweep"]))  # checks
    if baseline is not None:
        if several:
            raise InputError("--baseline compares with the planners on one site; give one BATHY")
        if campaign or launch_candidates:
            raise InputError("--baseline does not apply with --campaign")
        if line_spacing is not None and not (line_spacing > 0):
            raise InputError(f"--line-spacing {line_spacing:g}: give a positive distance in m")
        if not 0.0 <= side_overlap < 100.0:
            raise InputError(f"--side-overlap {side_overlap:g}: give a percentage in [0, 100)")
    elif line_spacing is not None:
        raise InputError("--line-spacing applies with --baseline lawnmower")
    if campaign or launch_candidates:
        if several:
            raise InputError("--campaign compares dives on one site; give one BATHY")
        return _campaign(sites[0], vehicle, budget, sweep, names, kw, features, area, values,
                         raster_crs, launch, recover, recover_radius, avoid, avoid_buffer,
                         launch_candidates, campaign, output, overwrite, band, cache)
    folder = check_results_folder(output, overwrite or resume, sweep=sweep and not several)
    journal_path = folder / JOURNAL
    if journal_path.exists() and not (resume or overwrite):
        raise InputError(f"{journal_path}: the tasks of an earlier evaluation are there; pass "
                         "--resume to finish it or --overwrite to start again")
    replace = overwrite or resume
    specs = [ProblemSpec(bathy=b, vehicle=vehicle, budget_m=budget or max(blist or [1.0]),
                         features=features, habitat=habitat, area=area, values=values,
                         crs=raster_crs, seed=seed, launch=launch, recover=recover,
                         recover_radius_m=recover_radius, avoid=list(avoid) or None,
                         avoid_buffer_m=avoid_buffer, band=band) for b in sites]
    try:
        # A Dask cluster is started (or reached) first: its workers start while the problems
        # are built here.
        with make_scheduler(scheduler, jobs) as sch:
            # at the largest budget of a sweep
            problems = [spec.build(cache=cache) for spec in specs]
            for b, problem in zip(sites, problems):
                warnings = []
                for bud in (blist or [problem.budget_m]):
                    try:
                        warnings += [w if not (sweep or several) else f"{b} at {bud:g} m: {w}"
                                     for w in with_budget(problem, bud).warnings]
                    except AuvMissionError:
                        pass  # the evaluation records why this budget cannot be evaluated
                echo_warnings(warnings)
            folder.mkdir(exist_ok=True)
            journal = Journal(journal_path, resume=resume)
            journal.write()
            kw["scheduler"] = sch
            fits = None
            if baseline is not None:
                # the planners' held-out fits, fitted once here and shared with the baseline
                from ..featurespace.heldout import held_out_fits

                fits = held_out_fits(problems[0], seed=seed, n_fits=eval_fits,
                                     n_centres=eval_centres, k_sweep=kw["k_sweep"])
                kw["held_out"] = fits
            if several:
                result = evaluate_site_list(problems, names, blist or [budget], journal=journal,
                                            **kw)
            elif sweep:
                result = budget_sweep(problems[0], names, budgets=blist, journal=journal, **kw)
            else:
                result = run_evaluation(problems[0], names, journal=journal, **kw)
    except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM
        if not journal_path.exists():
            raise
        what, code = interruption(exc)
        n = len(json.loads(journal_path.read_text()).get("tasks") or {})
        click.echo(f"{what}: {n} finished task(s) kept in {journal_path}; run the same "
                   "command with --resume to finish", err=True)
        sys.exit(code)
    if journal.resumed:
        click.echo(f"{journal.resumed} task(s) taken from {journal_path}", err=True)
    if baseline is not None:
        from ..evaluate.runner import attach_baseline

        click.echo(f"scoring the {baseline} baseline ...", err=True)
        attach_baseline(result, problems[0], fits, baseline, line_spacing=line_spacing,
                        overlap=side_overlap / 100.0, seed=seed)
    written = result.save(output, overwrite=replace) if several else \
        result.save(output, overwrite=replace, figures=not no_figures)
    click.echo(result.to_markdown())
    click.echo(f"{len(written)} file(s) written to {output} (and the task records, {JOURNAL})")


def _campaign(bathy, vehicle, budget, sweep, names, kw, features, area, values, raster_crs,
              launch, recover, recover_radius, avoid, avoid_buffer, candidates, campaign, output,
              overwrite, band=None, cache=None):
    """``evaluate --campaign``: one dive of 2B against two dives of B."""
    from ..core.errors import InputError
    from ..evaluate.campaign import OUTPUTS, compare_one_and_two_dives
    from ..evaluate.results import check_folder
    from ..pipeline import build_problem, parse_point

    if not campaign:
        raise InputError("--launch-candidates applies with --campaign")
    if sweep:
        raise InputError("--campaign compares at one --budget; drop --budgets")
    if launch is not None:
        raise InputError("--campaign chooses the launches; give them as --launch-candidates")
    from pathlib import Path

    folder = Path(output)
    check_folder(folder, [folder / n for n in OUTPUTS], overwrite, create=False)
    problem = build_problem(bathy, vehicle, budget, features=features, area=area, values=values,
                            crs=raster_crs, seed=kw["seed"], avoid=list(avoid) or None,
                            avoid_buffer_m=avoid_buffer, recover_radius_m=recover_radius,
                            band=band, cache=cache)
    echo_warnings(problem.warnings)
    cands = None
    if candidates:
        from ..campaign import read_points

        cands = read_points(candidates, problem.bathymetry)
    rec = None
    if recover is not None:
        rec = "launch" if recover.strip().lower() == "launch" else parse_point(
            recover, problem.bathymetry, "--recover")
    result = compare_one_and_two_dives(
        problem, names, runs=kw["runs"], candidates=cands, recover=rec,
        iterations=kw["iterations"], time_limit=kw["time_limit"], restarts=kw["restarts"],
        seed=kw["seed"], params=kw["params"], n_fits=kw["n_fits"], n_centres=kw["eval_centres"],
        progress=lambda line: click.echo(f"campaign {line} ...", err=True))
    written = result.save(output, overwrite=overwrite)
    click.echo(result.to_markdown())
    click.echo(f"{len(written)} file(s) written to {output}")
