"""``auvmission features``: per-cell feature bands of a bathymetry raster, as a GeoTIFF."""

from __future__ import annotations

import time

import click

from .common import (
    area_option,
    check_outputs,
    crs_option,
    handle_errors,
    overwrite_option,
    band_option,
    values_option,
)


def _summary(path, names, shape, n_valid, seconds, notes, how) -> list[str]:
    rows, cols = shape
    total = rows * cols
    pct = 100.0 * n_valid / total if total else 0.0
    lines = [
        f"bands      {len(names)}: {', '.join(names)}",
        f"grid       {cols} x {rows} cells (cols x rows)",
        f"valid      {n_valid} cells ({pct:.1f} %)",
        f"time       {seconds:.2f} s ({how})",
    ]
    lines += [f"note       {n}" for n in notes]
    lines.append(f"wrote      {path}")
    return lines


@click.command("features")
@click.argument("bathy", metavar="BATHY")
@click.option("-o", "--output", "output", required=True, metavar="OUT.tif",
              help="Feature GeoTIFF to write (one float32 band per feature, NaN = no features).")
@area_option
@values_option
@band_option
@crs_option
@click.option("--kind", type=click.Choice(["geometric", "encoded"]), default="geometric",
              show_default=True,
              help="geometric: depth (m), Horn slope (degrees), aspect northness/eastness and "
              "Wilson TRI (m); encoded: autoencoder latents (needs torch and --model or --train).")
@click.option("--tile", type=click.IntRange(min=16), default=1024, show_default=True,
              metavar="N", help="Tile size in cells for streaming large rasters (geometric kind).")
@click.option("--compress", type=click.Choice(["deflate", "zstd", "none"]), default="deflate",
              show_default=True,
              help="Compression of OUT.tif, lossless (the values are the same whatever it is): "
              "deflate, level 1 with no predictor, compressed by GDAL on every CPU (readable by "
              "any GDAL); zstd, level 1 (about 4x faster to compress than deflate, a slightly "
              "larger file; needs GDAL 2.3+ to read); none (fastest, largest). The file is tiled "
              "(512 x 512 blocks) and band-interleaved.")
@click.option("--model", "model_path", default=None, metavar="model.pt",
              help="Trained encoder to use with --kind encoded.")
@click.option("--train", is_flag=True, default=False,
              help="Train an encoder on BATHY first (--kind encoded).")
@click.option("--model-out", "model_out", default=None, metavar="PATH",
              help="Save the encoder trained with --train to PATH.")
@click.option("--epochs", type=click.IntRange(min=1), default=30, show_default=True,
              help="Training epochs for --train (early stopping may end sooner).")
@click.option("--allow-other-raster", is_flag=True, default=False,
              help="Use a --model trained on another raster (a warning instead of an error).")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Random seed for --train.")
@click.option("--progress/--no-progress", default=True, show_default=True,
              help="Show a progress bar on stderr.")
@overwrite_option
@handle_errors
def features(bathy, output, area, values, raster_crs, kind, tile, compress, model_path, train,
             model_out, epochs, allow_other_raster, seed, progress, overwrite, band):
    """Compute per-cell features of the bathymetry raster BATHY and write them to OUT.tif.

    The geometric kind streams large projected rasters tile by tile (a one-cell halo per tile),
    so memory stays at a few tiles; with --area, or for a lon/lat raster (reprojected to UTM),
    the raster is loaded whole. Cells whose 3 x 3 window touches nodata or the raster's border
    have no features (NaN in every band).
    """
    from ..core.errors import InputError
    from ..core.io import check_output

    check_outputs({"BATHY": bathy, "--model": model_path, "--area": area},
                  {"-o": output, "--model-out": model_out})
    check_output(output, overwrite)
    t0 = time.perf_counter()
    if kind == "geometric":
        if model_path or train or model_out:
            raise InputError("--model, --train and --model-out apply to --kind encoded only")
        if area is None:
            from ..terrain.features.geometric import write_geometric_tiled

            res = write_geometric_tiled(bathy, output, values=values, crs=raster_crs, tile=tile,
                                        overwrite=overwrite, progress=progress,
                                        compress=None if compress == "none" else compress,
                                        band=band)
            how = "streamed in tiles" if res["streamed"] else "in memory"
            lines = _summary(output, res["bands"], res["shape"], res["valid_cells"],
                             time.perf_counter() - t0, res["notes"], how)
            click.echo("\n".join(lines))
            return
        from ..terrain.bathymetry import Bathymetry
        from ..terrain.features.geometric import geometric_features

        b = Bathymetry.open(bathy, values=values, crs=raster_crs, area=area, band=band)
        fr = geometric_features(b)
    else:
        from ..terrain.features import encoded# optional: torch

        encoded.require_torch()
        if model_path and train:
            raise InputError("give either --model model.pt or --train, not both")
        if not model_path and not train:
            raise InputError("--kind encoded needs a trained encoder: --model model.pt, or --train")
        if model_out and not train:
            raise InputError("--model-out saves a model trained with --train; add --train")
        if model_out:
            check_output(model_out, overwrite)
        from ..terrain.bathymetry import Bathymetry

        b = Bathymetry.open(bathy, values=values, crs=raster_crs, area=area, band=band)
        if train:
            model = encoded.train(b, epochs=epochs, seed=seed, progress=progress)
        else:
            model = encoded.load_model(model_path)
            model.check_compatible(b, allow_other_raster=allow_other_raster)
        fr = encoded.encoded_features(b, model)
        if model_out:
            model.save(model_out, overwrite)
    fr.save(output, overwrite, compress=None if compress == "none" else compress)
    lines = _summary(output, fr.names, fr.shape, int(fr.valid.sum()), time.perf_counter() - t0,
                     list(b.notes), "in memory")
    if kind == "encoded" and model_out:
        lines.append(f"wrote      {model_out}")
    click.echo("\n".join(lines))
