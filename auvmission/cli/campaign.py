"""``auvmission campaign``: several dives, each exploring what the earlier ones did not."""

from __future__ import annotations

import sys

import click

from .common import (
    PlannerCommand,
    area_option,
    budget_option,
    cache_options,
    campaign_field_options,
    check_outputs,
    check_planner,
    crs_option,
    echo_warnings,
    force_option,
    format_option,
    handle_errors,
    launch_candidates_option,
    output_option,
    overwrite_option,
    planning_options,
    band_option,
    tide_options,
    values_option,
    vehicle_option,
    vertical_mode_option,
)


#: The most dives one campaign plans (``--dives``): each is planned against all the earlier
#: ones, and every dive's plan, mission file and metrics are kept until all are written.
MAX_DIVES = 50


def _where(d) -> str:
    """Where a dive starts, as the summary line says it: lat/lon, and which launch it is."""
    ll = d["launch"]
    how = (f"launch candidate {d['launch_candidate']}" if d["launch_candidate"] is not None
           else ll["chosen"])
    return f"{ll['lat']:.6f},{ll['lon']:.6f} ({how})"


@click.command("campaign", cls=PlannerCommand)
@click.argument("bathy", type=click.Path(dir_okay=False))
@vehicle_option()
@click.option("--dives", type=int, default=2, show_default=True,
              help=f"Dives to plan (1 to {MAX_DIVES}).")
@budget_option("campaign")
@campaign_field_options
@launch_candidates_option("campaign")
@click.option("--prior", "prior", multiple=True, type=click.Path(dir_okay=False),
              metavar="TRACK",
              help="A track flown before, whose features count as collected: a plan "
              "(.geojson), a mission file (COLA2 .xml, .waypoints, .plan, our .csv or "
              ".geojson) or a navigation log CSV with lat,lon (or latitude,longitude) "
              "columns. Repeatable.")
@click.option("--labels", default=None, type=click.Path(dir_okay=False),
              help="Habitat labels of an earlier dive: a CSV of lat, lon, class per image "
              "position. A random forest fitted on the features there weighs each k-means "
              "centre by 1 + --uncertainty-weight x its mean predictive entropy, so the dives "
              "go where the habitat model is least sure.")
@click.option("--uncertainty-weight", type=float, default=None, metavar="W",
              help="Weight of the habitat model's uncertainty (with --labels; 0 turns it off). "
              "Default: 2.")
@planning_options(command="campaign")
@format_option("campaign")
@vertical_mode_option("campaign")
@force_option("campaign")
@output_option("campaign")
@area_option
@values_option
@band_option
@crs_option
@overwrite_option
@cache_options("campaign")
@tide_options("campaign")
@handle_errors
def campaign(bathy, vehicle, dives, budget, launch, recover, recover_radius, avoid, avoid_buffer,
             launch_candidates, prior, labels, uncertainty_weight, planner, features, iterations,
             time_limit, restarts, expansion, seed, params, fmt, vertical_mode, force, output,
             area, values, raster_crs, overwrite, band, cache_dir, no_cache, water_level,
             tide_range):
    """Plan --dives dives over BATHY, one after the other: dive k treats the features sampled
    along dives 1..k-1 (and along the --prior tracks) as collected, in its reward, its M_K and
    its metrics, so it goes where the earlier dives did not.

    Each dive's plan (the GeoJSON `plan` writes) and its mission file (through the validation
    gate of `export`; a dive that fails it stops the campaign, exit code 3, nothing written,
    unless --force) go into the --output folder with a map of all dives (campaign.png) and a
    table (campaign.md, campaign.json) of the campaign's M_K and M_C, held-out and in-sample,
    over the union of all samples after each dive."""
    from ..campaign import DEFAULT_UNCERTAINTY_WEIGHT
    from ..core.errors import InputError, ValidationFailed
    from ..pipeline import build_problem, parse_params, parse_point
    from .common import check_recover_radius_needs_point, site_cache, water_levels

    water_level, tide_range = water_levels(water_level, tide_range)
    check_recover_radius_needs_point(recover, recover_radius)
    kw = parse_params(params)
    check_planner(planner)
    cache = site_cache(cache_dir, no_cache)
    if uncertainty_weight is not None and labels is None:
        raise InputError("--uncertainty-weight applies with --labels; give the labels CSV")
    if launch and launch_candidates:
        raise InputError("give --launch or --launch-candidates, not both")
    if not 1 <= dives <= MAX_DIVES:
        raise InputError(f"--dives {dives}: give 1 to {MAX_DIVES} dives (each is planned "
                         "against every earlier one and its files written, all in one run); "
                         "for more, run further campaigns with the earlier dives as --prior")
    if launch and len(launch) not in (1, dives):
        raise InputError(f"{len(launch)} --launch points for {dives} dives: give one for every "
                         "dive, or one for all")
    from ..vehicle.profile import load_vehicle

    prof = load_vehicle(vehicle)
    inputs = {"BATHY": bathy, "--prior": prior, "--labels": labels,
              "--launch-candidates": launch_candidates, "--avoid": avoid, "--area": area,
              "--features": features, "--vehicle": vehicle}
    folder, paths = _outputs(output, dives, prof, fmt, overwrite, inputs)
    from .. import formats

    # a format the vehicle's software cannot load is refused before any planning
    # (given with --format and --force: written, and said after the files are)
    unloadable = formats.check_vehicle_loads(paths["format"], prof, given=bool(fmt), force=force)
    base = build_problem(bathy, prof, budget, features=features, area=area, values=values,
                         crs=raster_crs, expansion_m=expansion, seed=seed,
                         avoid=list(avoid) or None, avoid_buffer_m=avoid_buffer,
                         recover_radius_m=recover_radius, band=band, cache=cache,
                         water_level_m=water_level, tide_range_m=tide_range)
    echo_warnings(base.warnings)
    b = base.bathymetry
    launches = [parse_point(q, b, "--launch") for q in launch] or None
    cand = None
    if launch_candidates:
        from ..campaign import read_points

        cand = read_points(launch_candidates, b)
    rec = None
    if recover is not None:
        rec = "launch" if recover.strip().lower() == "launch" else parse_point(recover, b,
                                                                              "--recover")
    from ..campaign import (HabitatModel, prior_features, read_labels, table_markdown,
                            uncertainty_weights)

    z_prior = prior_features(prior, b, base.features, base.sample_spacing_m,
                             warn=lambda w: echo_warnings([w])) if prior else None
    weights, model = None, None
    if labels:
        zl, yl = read_labels(labels, b, base.features)
        model = HabitatModel(random_state=seed).fit(zl, yl)
        w = DEFAULT_UNCERTAINTY_WEIGHT if uncertainty_weight is None else uncertainty_weight
        weights = uncertainty_weights(base.space, model, w)
    from ..campaign import plan_campaign

    camp = plan_campaign(base, dives, launches=launches, candidates=cand, recover=rec,
                         planner=planner, iterations=iterations, time_limit=time_limit,
                         restarts=restarts, seed=seed, params=kw, prior=z_prior,
                         centre_weights=weights,
                         progress=lambda line: click.echo(f"planning {line} ...", err=True))
    echo_warnings(camp.warnings)
    try:
        written = _write(camp, base, prof, folder, paths, fmt, vertical_mode, force, overwrite,
                         seed, prior, labels, weights, model, cache,
                         tide=(water_level, tide_range))
    except ValidationFailed as exc:
        click.echo(exc.report.to_text())
        click.echo(f"error: {exc}", err=True)
        sys.exit(exc.exit_code)
    rows = written["rows"]
    click.echo(table_markdown(rows, written["n_fits"]), nl=False)
    for d in written["dives"]:
        click.echo(f"  dive {d['dive']}: {d['length_m']:.0f} m from {_where(d)}, {d['plan']}, "
                   f"{d['mission']} ({d['validation']})")
    click.echo(f"  written to {folder}")
    echo_warnings([unloadable] if unloadable else [])


def _outputs(output, dives, prof, fmt, overwrite, inputs):
    """The output folder and every file the campaign writes, all checked before any work:
    none may be one of the ``inputs`` (a --prior dive of an earlier campaign in the same folder
    would be replaced by the new dive of that number)."""
    from pathlib import Path

    from .. import formats
    from ..core.errors import InputError
    from ..core.io import check_output

    folder = Path(output)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{folder}: is a file; give a folder for -o")
    parent = folder.parent if str(folder.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"{folder}: folder {parent} does not exist; create it first")
    name = formats.get(fmt).name if fmt else formats.get(prof.default_format).name
    ext = formats.get(name).extensions[0]
    if ext == ".geojson":  # the plan has that name
        ext = ".mission.geojson"
    paths = {"dives": [(folder / f"dive{k}.geojson", folder / f"dive{k}{ext}")
                       for k in range(1, dives + 1)],
             "map": folder / "campaign.png", "md": folder / "campaign.md",
             "json": folder / "campaign.json", "format": name}
    files = [q for pair in paths["dives"] for q in pair] + [paths["map"], paths["md"],
                                                            paths["json"]]
    check_outputs(inputs, {"-o": files})
    if folder.is_dir():
        for p in files:
            check_output(p, overwrite)
    return folder, paths


def _write(camp, base, prof, folder, paths, fmt, vertical_mode, force, overwrite, seed, prior,
           labels, weights, model, cache=None, tide=(0.0, None)):
    """Export every dive through the validation gate into temporary files, then write the map
    and the tables and move everything into place (nothing is left half-written)."""
    import contextlib
    import json
    import os
    import tempfile
    from pathlib import Path

    from ..predive.export import export_plan
    from ..featurespace.heldout import summarise
    from ..core.io import atomic_write, jsonable
    from ..pipeline import cached_held_out_fits
    from ..plot import plot_paths

    from ..campaign import campaign_metrics, table_markdown

    created = not folder.exists()
    folder.mkdir(exist_ok=True)
    fits = cached_held_out_fits(base, seed=seed, cache=cache)
    tmp = Path(tempfile.mkdtemp(prefix=".campaign-", dir=folder))
    moves, dives, done = [], [], False
    try:
        for d, (plan_path, mission_path) in zip(camp.dives, paths["dives"]):
            plan = d.plan
            own = base.evaluate(d.result.path)  # this dive alone
            own.pop("objective", None)
            held = summarise(fits.score(d.result.path, base.features, base.sample_spacing_m))
            plan.metrics = {**own, "time_s": plan.metrics.get("time_s"),
                            "iterations": plan.metrics.get("iterations"),
                            "held_out": {**held, "n_fits": fits.n_fits,
                                         "n_centres": fits.n_centres, "seeds": fits.seeds_},
                            "campaign": {"dive": d.index, "dives": len(camp.dives),
                                         "m_k": d.result.metrics["m_k"],
                                         "m_c": d.result.metrics["m_c"],
                                         "objective": d.result.metrics.get("objective")}}
            # beside its final place, so the bathymetry's relative path holds
            t_plan = folder / f".{plan_path.stem}.{tmp.name}.geojson"
            plan.save(t_plan)
            moves.append((t_plan, plan_path))
            t_mission = tmp / mission_path.name
            res = export_plan(plan, prof, base.bathymetry, t_mission, fmt=paths["format"],
                              vertical_mode=vertical_mode, force=force,
                              water_level_m=tide[0], tide_range_m=tide[1])
            moves.append((t_mission, mission_path))
            start = d.launch if d.launch is not None else d.result.path[0]
            ll = base.bathymetry.xy_to_lonlat([start[0]], [start[1]])
            dives.append({
                "dive": d.index, "plan": str(plan_path), "mission": str(mission_path),
                "format": res.fmt, "validation": res.report.verdict,
                "length_m": float(d.result.length_m), "status": d.result.status,
                "n_samples": int(len(d.features)),
                "launch": {"lat": float(ll[1][0]), "lon": float(ll[0][0]),
                           "xy": [float(v) for v in start],
                           "chosen": ("--launch" if d.launch is not None and d.candidate is None
                                      else "--launch-candidates" if d.candidate is not None
                                      else "informative start")},
                "launch_candidate": None if d.candidate is None else d.candidate + 1,
                "candidates_tried": [{"candidate": c + 1, "objective": o}
                                     for c, o in d.tried if c is not None],
                "own": {"m_k": own["m_k"], "m_c": own["m_c"], "m_k_held_out": held["m_k"],
                        "m_c_held_out": held["m_c"]},
            })
        rows = campaign_metrics(camp, base.space, fits)
        tracks = {f"dive {d.index}": d.result.path for d in camp.dives}
        if prior:
            from ..campaign import read_track_lonlat

            for i, t in enumerate(prior, start=1):
                ll = read_track_lonlat(t)
                x, y = base.bathymetry.lonlat_to_xy(ll[:, 0], ll[:, 1])
                tracks[f"prior {i}"] = list(zip(x, y))
        launches: dict = {}  # one marker per launch point, naming the dives that start there
        for d in camp.dives:
            if d.launch is not None:
                launches.setdefault(tuple(float(v) for v in d.launch), []).append(str(d.index))
        points = {f"launch (dive{'s' if len(ix) > 1 else ''} {', '.join(ix)})": xy
                  for xy, ix in launches.items()}
        t_map = tmp / paths["map"].name
        plot_paths(base.bathymetry, tracks, t_map, field=base.field_geometry, points=points or None,
                   title=f"campaign: {len(camp.dives)} dives of {base.budget_m:g} m")
        moves.append((t_map, paths["map"]))
        record = {"dives": dives, "table": rows, "budget_m": float(base.budget_m),
                  "vehicle": prof.name, "planner": camp.dives[0].plan.planner,
                  "seed": seed, "held_out": fits.settings(),
                  "prior_tracks": [str(t) for t in prior],
                  "prior_samples": int(len(camp.prior)),
                  "labels": None if labels is None else {
                      "file": str(labels), "classes": model.classes_,
                      "centre_weights": [float(w) for w in weights]},
                  "warnings": list(camp.warnings)}
        t_json, t_md = tmp / paths["json"].name, tmp / paths["md"].name
        with atomic_write(t_json) as fh:
            fh.write(json.dumps(jsonable(record), indent=1) + "\n")
        moves.append((t_json, paths["json"]))
        with atomic_write(t_md) as fh:
            fh.write(f"# Campaign: {len(camp.dives)} dives of {base.budget_m:g} m "
                     f"({camp.dives[0].plan.planner}, {prof.name})\n\n")
            fh.write(table_markdown(rows, fits.n_fits))
        moves.append((t_md, paths["md"]))
        from ..core.errors import OutputExistsError

        for _, final in moves:  # re-checked right before anything is moved
            if final.exists() and not overwrite:
                raise OutputExistsError(f"{final}: already exists; choose another folder or "
                                        "pass --overwrite")
        for src, final in moves:
            os.replace(src, final)
        done = True
    finally:
        for src, _ in moves:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(src)
        for p in tmp.glob("*"):
            with contextlib.suppress(OSError):
                p.unlink()
        with contextlib.suppress(OSError):
            tmp.rmdir()
        if created and not done:  # a folder this run made is not left behind empty
            with contextlib.suppress(OSError):
                folder.rmdir()
    return {"rows": rows, "dives": dives, "n_fits": fits.n_fits}
