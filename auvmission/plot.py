"""Figures (matplotlib, PNG). Every figure labels its axes with units.

The dive profile and the pre-dive report's map are drawn at the size they print (A4: about
186 mm of the page's width, :data:`PRINT_WIDTH_MM`) with their text at :data:`PRINT_FONT_PT`,
so a printed tick label reads at 7 pt or more; their legends sit outside the axes, over no
data; the validator's findings are numbered on them as in the report's table (1 the first
finding of the report).
"""

from __future__ import annotations

from contextlib import contextmanager

import numpy as np

from .core.errors import FeatureError, InputError
from .core.geo import parse_crs
from .core.io import atomic_path
from .featurespace.metrics import path_points
from .featurespace.reward import farthest_first

#: Print-sized figures: their width (mm), resolution (dots per inch) and text size (points).
PRINT_WIDTH_MM = 186.0
PRINT_DPI = 200
PRINT_FONT_PT = 7.5
#: Millimetres to inches.
MM = 1.0 / 25.4
#: Colours and markers of the validator's findings (shapes tell them apart in grey print too).
SEVERITY_STYLE = {"error": ("#d62728", "v"), "warning": ("#ff9f1c", "o")}
#: Findings nearer than this on paper (mm) share one label ("3-5, 9").
LABEL_MERGE_MM = 4.5


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


@contextmanager
def _print_style():
    """Matplotlib's text sizes for a figure printed at its own size."""
    plt = _plt()
    small = PRINT_FONT_PT - 0.5
    with plt.rc_context({"font.size": PRINT_FONT_PT, "axes.titlesize": PRINT_FONT_PT + 0.5,
                         "axes.labelsize": PRINT_FONT_PT, "xtick.labelsize": small,
                         "ytick.labelsize": small, "legend.fontsize": small,
                         "axes.linewidth": 0.6, "lines.linewidth": 1.0}):
        yield


def _save(fig, path, overwrite, dpi=130, tight=True):
    with atomic_path(path, overwrite) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight" if tight else None, format="png")
    _plt().close(fig)
    return path


def number_ranges(numbers) -> str:
    """``[3, 4, 5, 9]`` -> ``"3-5, 9"`` (finding numbers sharing one label)."""
    ns = sorted({int(n) for n in numbers})
    out, i = [], 0
    while i < len(ns):
        j = i
        while j + 1 < len(ns) and ns[j + 1] == ns[j] + 1:
            j += 1
        out.append(str(ns[i]) if j == i else f"{ns[i]}-{ns[j]}")
        i = j + 1
    return ", ".join(out)


def _label_groups(ax, pts, merge_mm=LABEL_MERGE_MM):
    """Indices of ``pts`` (n, 2, data coordinates of ``ax``) grouped where they lie within
    ``merge_mm`` of each other on paper (greedy, in order): [(indices, (x, y) of the first)]."""
    if len(pts) == 0:
        return []
    fig = ax.figure
    disp = ax.transData.transform(np.asarray(pts, dtype=float))
    tol = merge_mm * MM * fig.dpi
    groups = []
    for i, p in enumerate(disp):
        for g in groups:
            if np.hypot(*(p - disp[g[0]])) <= tol:
                g.append(i)
                break
        else:
            groups.append([i])
    return [(g, tuple(pts[g[0]])) for g in groups]


def _numbered_marks(ax, marks, ms=6.5, label_offset=(4, 4)):
    """Draw the validator's findings as markers, each group of near ones labelled with the
    findings' numbers. ``marks``: (number, x, y, severity). Returns legend (handle, label)s."""
    import matplotlib.patheffects as pe
    from matplotlib.lines import Line2D

    marks = [m for m in marks if m[1] is not None and m[2] is not None
             and np.isfinite(m[1]) and np.isfinite(m[2])]
    out = []
    for sev, (colour, marker) in SEVERITY_STYLE.items():
        pts = np.array([(x, y) for _, x, y, s in marks if s == sev], dtype=float)
        if pts.size:
            ax.plot(pts[:, 0], pts[:, 1], marker=marker, ms=ms, color=colour, mec="black",
                    mew=0.6, ls="none", zorder=8)
            out.append((Line2D([], [], marker=marker, ms=ms, color=colour, mec="black", mew=0.6,
                               ls="none"), f"{sev} ({len(pts)}), numbered"))
    others = [m for m in marks if m[3] not in SEVERITY_STYLE]
    if others:
        pts = np.array([(x, y) for _, x, y, _ in others], dtype=float)
        ax.plot(pts[:, 0], pts[:, 1], marker="s", ms=ms * 0.8, color="grey", mec="black",
                ls="none", zorder=8)
    if marks:
        pts = np.array([(x, y) for _, x, y, _ in marks], dtype=float)
        halo = [pe.withStroke(linewidth=2.2, foreground="white")]
        for idx, (x, y) in _label_groups(ax, pts):
            ax.annotate(number_ranges(marks[i][0] for i in idx), (x, y),
                        xytext=label_offset, textcoords="offset points", fontsize=PRINT_FONT_PT,
                        fontweight="bold", color="black", path_effects=halo, zorder=9,
                        annotation_clip=True)
    return out


def finding_marks(report, where):
    """``(number, a, b, severity)`` of the report's findings, numbered 1... in the report's
    order; ``where(finding) -> (a, b)`` or None (not drawn)."""
    out = []
    for n, f in enumerate(report.findings, start=1):
        ab = where(f)
        if ab is not None:
            out.append((n, ab[0], ab[1], f.severity))
    return out


def plot_profile(report, path, overwrite: bool = False, title: str | None = None):
    """The dive profile along track: seafloor, vehicle depth and altitude, the findings marked
    and numbered as in the report (1 its first finding), a finding over a stretch of track
    shaded over it. Drawn at print size (:data:`PRINT_WIDTH_MM` wide), the legend under the
    axes."""
    plt = _plt()
    p = report.profile
    if p is None:
        raise ValueError("the report holds no replayed profile")
    with _print_style():
        fig = plt.figure(figsize=(PRINT_WIDTH_MM * MM, 57 * MM), layout="constrained")
        ax, ax2 = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1.4]})
        _draw_profile(fig, ax, ax2, report, p, title)
    return _save(fig, path, overwrite, dpi=PRINT_DPI, tight=False)


def _draw_profile(fig, ax, ax2, report, p, title):
    s = p.s
    sea = p.seafloor
    bottom = np.nanmax(sea) if np.isfinite(sea).any() else np.nanmax(p.depth)
    ax.fill_between(s, np.where(np.isfinite(sea), sea, np.nan), bottom * 1.08 + 1, color="#c8b48a",
                    label="seafloor", step=None)
    ax.plot(s, sea, color="#7a6540", lw=0.8)
    if getattr(p, "shallowest", None) is not None:
        r = p.drift_radius
        ax.fill_between(s, p.shallowest, p.deepest, color="#7a6540", alpha=0.25, lw=0,
                        label=f"seafloor within the drift radius ({r.min():.0f}-{r.max():.0f} m)")
    ax.plot(s, p.depth, color="#1f5fbf", lw=1.3, label="vehicle depth")
    ax.axhline(0, color="#6fa8dc", lw=0.8)
    ax.invert_yaxis()
    ax.set_ylabel("depth below\nsurface (m)")
    for f in report.findings:  # where a finding holds over a stretch of track: shaded there
        a, b = f.along_track_m, f.end_along_track_m
        if a is not None and b is not None and b > a:
            colour = SEVERITY_STYLE.get(f.severity, ("grey", ""))[0]
            for axis in (ax, ax2):
                axis.axvspan(a, b, color=colour, alpha=0.15, lw=0, zorder=0.5)

    def at(f):
        if f.along_track_m is None or not len(s):
            return None
        i = int(np.clip(np.searchsorted(s, f.along_track_m), 0, len(s) - 1))
        return float(s[i]), float(p.depth[i])

    # a little room round the track, so that a finding at the surface or at either end shows
    s0, s1 = (float(s[0]), float(s[-1])) if len(s) else (0.0, 1.0)
    ax.set_xlim(s0 - 0.01 * (s1 - s0), s1 + 0.01 * (s1 - s0))
    deep = float(bottom * 1.08 + 1)
    ax.set_ylim(deep, -0.08 * deep)
    ax.set_title(title or f"{report.verdict}: dive profile of {report.mission_name or 'mission'} "
                 f"for {report.vehicle}", loc="left")
    ax.grid(alpha=0.3)
    under = p.depth > 0
    alt = np.where(under, p.altitude, np.nan)  # at the surface the altitude is not flown
    ax2.plot(s, alt, color="#2ca02c", lw=1.1, label="altitude above seafloor")
    ax2.axhline(0, color="#d62728", lw=0.8)
    safe = report.totals.get("min_safe_altitude_m")
    if safe is not None:
        ax2.axhline(safe, color="#d62728", lw=0.9, ls="--",
                    label=f"minimum safe altitude ({safe:g} m)")
    finite = alt[np.isfinite(alt)]
    if finite.size:
        top = max(float(np.nanpercentile(finite, 99.5)) * 1.25, (safe or 0) * 1.5, 1.0)
        ax2.set_ylim(min(0.0, float(finite.min()) * 1.1) - 0.2, top)
    ax2.set_ylabel("altitude (m)")
    ax2.set_xlabel("along-track distance (m)")
    ax2.grid(alpha=0.3)
    fig.canvas.draw()  # the layout, so that near findings share one label on paper
    marks = _numbered_marks(ax, finding_marks(report, at))
    handles, labels = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    handles, labels = handles + h2, labels + l2
    handles += [h for h, _ in marks]
    labels += [lab for _, lab in marks]
    fig.legend(handles, labels, loc="outside lower center", ncol=min(len(handles), 3),
               frameon=False, handlelength=1.6, columnspacing=1.2)


# ---------------------------------------------------------------------------------------------
# Maps: shared pieces
# ---------------------------------------------------------------------------------------------

#: Colours of the paths drawn over a map, in order (chosen to stand out on blue-green depths and
#: on categorical cluster colours; each line gets a white halo).
PATH_COLOURS = ["#e41a1c", "#ff7f00", "#984ea3", "#000000", "#a65628", "#f781bf", "#4daf4a",
                "#377eb8"]
#: Above this map width (metres) the axes are in kilometres.
KM_AXES_ABOVE_M = 2000.0


def _crs_name(crs) -> str:
    try:

        c = parse_crs(crs)
        epsg = c.to_epsg()
        return f"{c.name}, EPSG:{epsg}" if epsg else c.name
    except Exception:  # noqa: BLE001 - a label only
        return str(crs)


def _extent(transform, shape):
    rows, cols = shape
    x0, y0 = transform.c, transform.f
    x1 = x0 + cols * transform.a
    y1 = y0 + rows * transform.e
    return (min(x0, x1), max(x0, x1), min(y0, y1), max(y0, y1))


def _map_axes(ax, extent, crs, labels=True):
    """Easting/northing axes in metres or kilometres, with the CRS named."""
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    width = extent[1] - extent[0]
    km = width >= KM_AXES_ABOVE_M
    if km:
        fmt = FuncFormatter(lambda v, _: f"{v / 1000:.1f}" if width < 20_000 else f"{v / 1000:.0f}")
        unit = "km"
    else:
        fmt = FuncFormatter(lambda v, _: f"{v:.0f}")
        unit = "m"
    ax.xaxis.set_major_formatter(fmt)
    ax.yaxis.set_major_formatter(fmt)
    ax.xaxis.set_major_locator(MaxNLocator(5))
    ax.yaxis.set_major_locator(MaxNLocator(5))
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    if labels:
        ax.set_xlabel(f"easting ({unit}), {_crs_name(crs)}")
        ax.set_ylabel(f"northing ({unit})")
    ax.tick_params(labelsize=8)


def _nice_length(target):
    if target <= 0:
        return 1.0
    p = 10 ** np.floor(np.log10(target))
    for m in (5, 2, 1):
        if m * p <= target:
            return float(m * p)
    return float(p)


def _scale_bar(ax, extent):
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    length = _nice_length(0.2 * (extent[1] - extent[0]))
    label = f"{length / 1000:g} km" if length >= 1000 else f"{length:g} m"
    bar = AnchoredSizeBar(ax.transData, length, label, "lower left", pad=0.4, borderpad=0.6,
                          sep=3, color="black", frameon=True, size_vertical=0,
                          fontproperties={"size": 8})
    bar.patch.set_alpha(0.8)
    ax.add_artist(bar)


def _draw_paths(ax, paths, lw=1.8, halo_colour="white"):
    import matplotlib.patheffects as pe

    halo = [pe.Stroke(linewidth=lw + 3.4, foreground="black"),
            pe.Stroke(linewidth=lw + 1.8, foreground="white"), pe.Normal()]
    if halo_colour == "white":
        halo = halo[1:]
    for i, (name, xy) in enumerate(paths.items()):
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if len(xy) == 0:
            continue
        c = PATH_COLOURS[i % len(PATH_COLOURS)]
        ax.plot(xy[:, 0], xy[:, 1], color=c, lw=lw, label=name, path_effects=halo, zorder=4)
        ax.plot(xy[0, 0], xy[0, 1], marker="*", ms=13, color=c, mec=halo_colour, mew=1.0,
                ls="none", zorder=5)
        # the end hollow and larger than the start's star: both show where they coincide
        ax.plot(xy[-1, 0], xy[-1, 1], marker="s", ms=12, mfc="none", mec=c, mew=1.8,
                ls="none", zorder=5, path_effects=[pe.withStroke(linewidth=3.2,
                                                                 foreground=halo_colour)])


def _hillshade_rgba(depth, cell_size, cmap, norm):
    """Depth colours shaded by a hillshade of the seafloor (sun from the north-west)."""
    from matplotlib.colors import LightSource

    elev = -np.asarray(depth, dtype=float)
    ok = np.isfinite(elev)
    filled = np.where(ok, elev, np.nanmean(elev) if ok.any() else 0.0)
    ls = LightSource(azdeg=315, altdeg=45)
    rgb = cmap(norm(np.where(ok, depth, np.nan)))[..., :3]
    shaded = ls.shade_rgb(rgb, filled, blend_mode="soft", vert_exag=3.0, dx=cell_size,
                          dy=cell_size)
    rgba = np.dstack([shaded, ok.astype(float)])
    return rgba


def _depth_cmap():
    import matplotlib

    base = matplotlib.colormaps["YlGnBu"]
    from matplotlib.colors import ListedColormap

    return ListedColormap(base(np.linspace(0.12, 0.95, 256)), name="depth")


def _cluster_colours(n):
    import matplotlib

    cmap = matplotlib.colormaps["tab10" if n <= 10 else "tab20"]
    return [cmap(i % cmap.N) for i in range(max(n, 1))]


def _draw_background(ax, fig, bathy, background, clusters=None, n_clusters=None, cax=None):
    """The map's background; ``cax``: the axes of the depth colourbar (default: taken from
    ``ax``'s side)."""
    from matplotlib.colors import BoundaryNorm, ListedColormap, Normalize

    extent = _extent(bathy.transform, bathy.shape)
    if background == "depth":
        depth = bathy.depth
        lo, hi = (np.nanpercentile(depth, [1, 99]) if np.isfinite(depth).any() else (0, 1))
        if hi <= lo:
            hi = lo + 1.0
        cmap, norm = _depth_cmap(), Normalize(lo, hi)
        rgba = _hillshade_rgba(depth, bathy.cell_size, cmap, norm)
        ax.imshow(rgba, extent=extent, origin="upper", interpolation="nearest", zorder=1)
        sm = _plt().cm.ScalarMappable(norm=norm, cmap=cmap)
        cb = (fig.colorbar(sm, cax=cax, extend="both") if cax is not None else
              fig.colorbar(sm, ax=ax, fraction=0.035, pad=0.02, extend="both"))
        cb.set_label("depth below surface (m)")
        cb.ax.invert_yaxis()
        cb.ax.tick_params(labelsize=8)
        return None
    if background == "clusters":

        if clusters is None:
            raise InputError("a cluster background needs the cluster raster (clusters=...)")
        lab = np.asarray(clusters)
        if lab.shape != bathy.shape:
            raise InputError(f"cluster raster shape {lab.shape} differs from the bathymetry's "
                             f"{bathy.shape}")
        n = int(n_clusters or (lab.max() + 1 if (lab >= 0).any() else 1))
        # Lightened so that the paths drawn on top stay visible.
        colours = [tuple(0.6 * np.asarray(c[:3]) + 0.4) + (1.0,) for c in _cluster_colours(n)]
        cmap = ListedColormap(colours).with_extremes(bad=(1, 1, 1, 0))
        norm = BoundaryNorm(np.arange(-0.5, n + 0.5), n)
        masked = np.ma.masked_less(lab, 0)
        ax.imshow(masked, extent=extent, origin="upper", interpolation="nearest", cmap=cmap,
                  norm=norm, zorder=1)
        return [( _plt().Rectangle((0, 0), 1, 1, color=colours[i]), f"cluster {i}")
                for i in range(n)]

    raise InputError(f"background must be 'depth' or 'clusters', not {background!r}")


def plot_paths(bathy, paths: dict, path, background: str = "depth", clusters=None,
               title: str | None = None, overwrite: bool = False, n_clusters: int | None = None,
               field=None, corridors: dict | None = None, points: dict | None = None,
               view=None, marks=None):
    """Planned paths over the bathymetry (``background="depth"``: hillshaded depth colours with a
    colourbar in metres) or over the cluster raster (``"clusters"``: categorical colours), with a
    scale bar and easting/northing axes in the raster's CRS. ``paths``: name -> (n, 2) x, y.
    ``field``: the operating area and no-go zones (with their buffers) drawn over it;
    ``corridors``: name -> the drift corridor polygon of a path; ``points``: label -> (x, y)
    (the launch, the recovery point). ``view``: (xmin, xmax, ymin, ymax) shown (default: the
    whole raster). ``marks``: (x, y, severity) of validator findings, marked as on the profile."""
    plt = _plt()
    extent = _extent(bathy.transform, bathy.shape)
    if view is not None:
        extent = (max(view[0], extent[0]), min(view[1], extent[1]),
                  max(view[2], extent[2]), min(view[3], extent[3]))
    aspect = (extent[3] - extent[2]) / max(extent[1] - extent[0], 1e-9)
    width = 10.0
    fig, ax = plt.subplots(figsize=(width, float(np.clip(width * aspect * 0.78, 3.5, 12.0)) + 0.8))
    patches = _draw_background(ax, fig, bathy, background, clusters, n_clusters)
    _map_axes(ax, extent, bathy.crs)
    _scale_bar(ax, extent)
    _draw_field(ax, field, corridors, points, frame=extent)
    _draw_paths(ax, paths, halo_colour="white" if background == "depth" else "black")
    for sev, colour, marker in (("error", "#d62728", "v"), ("warning", "#ff9f1c", "o")):
        pts = np.array([(x, y) for x, y, sv in (marks or ()) if sv == sev], dtype=float)
        if pts.size:
            ax.plot(pts[:, 0], pts[:, 1], marker=marker, ms=8, color=colour, mec="black",
                    ls="none", zorder=8, label=f"{sev} ({len(pts)})")
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    handles, labels = ax.get_legend_handles_labels()
    from matplotlib.lines import Line2D

    if paths:
        handles += [Line2D([], [], marker="*", ms=10, color="grey", ls="none"),
                    Line2D([], [], marker="s", ms=9, mfc="none", mec="grey", mew=1.6,
                           ls="none")]
        labels += ["start", "end"]
    if patches:
        handles += [p for p, _ in patches]
        labels += [lab for _, lab in patches]
    if handles:
        from matplotlib.transforms import offset_copy

        # below the tick labels and the axis label whatever the figure's height: a fixed
        # distance under the axes, not a fraction of their height
        under = offset_copy(ax.transAxes, fig=fig, y=-0.62, units="inches")
        ax.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.0),
                  bbox_transform=under, fontsize=8, framealpha=0.95,
                  ncol=min(len(handles), 6), borderaxespad=0.0)
    if title is None:
        title = "planned paths over the " + ("bathymetry" if background == "depth"
                                             else "feature-space clusters")
    ax.set_title(title, fontsize=11)
    return _save(fig, path, overwrite)


def _polygons(geom):
    """The exterior rings (n, 2) of a shapely (Multi)Polygon."""
    if geom is None or geom.is_empty:
        return []
    polys = list(geom.geoms) if hasattr(geom, "geoms") else [geom]
    return [np.asarray(p.exterior.coords) for p in polys if hasattr(p, "exterior")]


def _first_shown(rings, frame, filled) -> int | None:
    """Index of the first of ``rings`` that shows in ``frame`` (xmin, xmax, ymin, ymax; None:
    the whole map), as an area (``filled``) or as a line; None when none does."""
    if frame is None:
        return 0 if rings else None
    import shapely

    box = shapely.box(frame[0], frame[2], frame[1], frame[3])
    for i, ring in enumerate(rings):
        g = shapely.Polygon(ring) if filled else shapely.LineString(ring)
        if g.intersects(box):
            return i
    return None


def _draw_field(ax, field, corridors, points, frame=None):
    """No-go zones (red, hatched; their buffer dashed), the operating area (black outline),
    the drift corridors (translucent) and the launch/recovery points. With ``frame`` (xmin,
    xmax, ymin, ymax: the part of the map shown), the legend names only what shows in it: each
    kind is labelled on the first of its rings in the frame."""
    from matplotlib.patches import Polygon as MplPolygon

    for name, geom in (corridors or {}).items():
        rings = _polygons(geom)
        first = _first_shown(rings, frame, True)
        for i, ring in enumerate(rings):
            ax.add_patch(MplPolygon(ring, closed=True, fc="#ffd54f", ec="#b8860b", lw=0.6,
                                    alpha=0.35, zorder=3,
                                    label=f"drift corridor ({name})" if i == first else None))
    if field is not None:
        rings = _polygons(field.forbidden)
        first = _first_shown(rings, frame, True)
        for i, ring in enumerate(rings):
            ax.add_patch(MplPolygon(ring, closed=True, fc="#d62728", ec="#8b0000", lw=1.0,
                                    alpha=0.45, hatch="//", zorder=4,
                                    label="no-go zone" if i == first else None))
        if field.forbidden is not None and field.buffer_m > 0:
            rings = _polygons(field.forbidden.buffer(field.buffer_m))
            first = _first_shown(rings, frame, False)
            for i, ring in enumerate(rings):
                ax.plot(ring[:, 0], ring[:, 1], color="#8b0000", lw=0.9, ls="--", zorder=4,
                        label=f"zone buffer ({field.buffer_m:g} m)" if i == first else None)
        rings = _polygons(field.area)
        first = _first_shown(rings, frame, False)
        for i, ring in enumerate(rings):
            ax.plot(ring[:, 0], ring[:, 1], color="black", lw=1.4, zorder=4,
                    label="operating area" if i == first else None)
    for label, xy in (points or {}).items():
        ax.plot([xy[0]], [xy[1]], marker="P", ms=12, color="#ff7f0e", mec="black", zorder=7,
                ls="none", label=label)


# ---------------------------------------------------------------------------------------------
# The pre-dive report's map
# ---------------------------------------------------------------------------------------------

#: Zones and the operating area's boundary within this distance (m) of the track are in the
#: report map's frame.
MAP_NEAR_M = 500.0
#: The report map's axes box (mm): widest, tallest, and the least of each; the frame is widened
#: in its short direction to fill the box, never cut.
MAP_AXES_MM = (140.0, 68.0, 90.0, 48.0)
#: The width (mm) a legend right of the colourbar takes, where the figure leaves room for it.
MAP_LEGEND_MM = 58.0


def map_frame(xy, field=None, corridor=None, near_m: float = MAP_NEAR_M, box_mm=MAP_AXES_MM):
    """The part of the map a pre-dive report shows, ``(xmin, xmax, ymin, ymax)``: the track
    ``xy`` (n, 2) and its drift ``corridor``, every no-go zone and the operating area's
    boundary where they lie within ``near_m`` of the track (a long zone: its part within
    ``near_m`` of the track's bounding box), with a margin, widened in its short direction to
    the shape of the axes box (``box_mm``: widest, tallest, least width, least height)."""
    import shapely

    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    xy = xy[np.isfinite(xy).all(axis=1)]
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    bounds = [(lo[0], lo[1], hi[0], hi[1])]
    if corridor is not None and not corridor.is_empty:
        bounds.append(corridor.bounds)
    near = shapely.box(lo[0] - near_m, lo[1] - near_m, hi[0] + near_m, hi[1] + near_m)
    track = shapely.linestrings(xy) if len(xy) > 1 else shapely.points(xy[0])
    if field is not None:
        for z in getattr(field, "zones", ()):
            g = z.geometry
            if g is not None and not g.is_empty and g.distance(track) <= near_m:
                part = g.intersection(near)
                if not part.is_empty:
                    bounds.append(part.bounds)
        area = getattr(field, "area", None)
        if area is not None and not area.is_empty:
            part = area.boundary.intersection(near)
            if not part.is_empty and area.boundary.distance(track) <= near_m:
                bounds.append(part.bounds)
    b = np.array(bounds, dtype=float)
    x0, y0 = b[:, 0].min(), b[:, 1].min()
    x1, y1 = b[:, 2].max(), b[:, 3].max()
    pad = max(0.06 * max(x1 - x0, y1 - y0), 30.0)
    x0, x1, y0, y1 = x0 - pad, x1 + pad, y0 - pad, y1 + pad
    w_mm, h_mm = _map_box_mm(x1 - x0, y1 - y0, box_mm)
    want = h_mm / w_mm  # the frame's height over width, as the box's
    w, h = x1 - x0, y1 - y0
    if h / w < want:
        grow = (w * want - h) / 2
        y0, y1 = y0 - grow, y1 + grow
    else:
        grow = (h / want - w) / 2
        x0, x1 = x0 - grow, x1 + grow
    return (float(x0), float(x1), float(y0), float(y1))


def _map_box_mm(w, h, box_mm=MAP_AXES_MM):
    """The axes box (width, height, mm) for a frame ``w`` x ``h`` metres."""
    wmax, hmax, wmin, hmin = box_mm
    aspect = h / max(w, 1e-9)
    if aspect * wmax <= hmax:
        return wmax, max(aspect * wmax, hmin)
    return max(hmax / aspect, wmin), hmax


def plot_dive_map(bathy, xy, path, frame=None, field=None, corridor=None, marks=(),
                  launch=None, recover=None, recover_radius_m=None, name="track",
                  overwrite: bool = False, title: str | None = None):
    """The pre-dive report's map, drawn at print size: the track ``xy`` (n, 2, the replayed
    samples) over the hillshaded bathymetry, its drift ``corridor``, the no-go zones (named)
    and the operating area, the start (star) and the end (hollow square), the ``launch`` and
    ``recover`` points (x, y; the recovery radius drawn), and the findings ``marks``
    ``(number, x, y, severity)`` numbered as in the report. ``frame``: the part shown (default
    :func:`map_frame`); outside the raster the map is grey. The colourbar is right of the axes
    and the legend under them."""
    import matplotlib.patheffects as pe
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    plt = _plt()
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    frame = frame or map_frame(xy, field, corridor)
    ax_w, ax_h = _map_box_mm(frame[1] - frame[0], frame[3] - frame[2])
    left, right, top = 19.0, 17.0, 5.0 if title else 2.0
    # the legend right of the colourbar where the page leaves room for it, else under the axes
    side = left + ax_w + right + MAP_LEGEND_MM <= PRINT_WIDTH_MM
    bottom = 11.0 if side else 30.0
    fig_w = left + ax_w + right + (MAP_LEGEND_MM if side else 0.0)
    fig_h = top + ax_h + bottom
    with _print_style():
        fig = plt.figure(figsize=(fig_w * MM, fig_h * MM))
        ax = fig.add_axes((left / fig_w, bottom / fig_h, ax_w / fig_w, ax_h / fig_h))
        cax = fig.add_axes(((left + ax_w + 3.0) / fig_w, bottom / fig_h, 2.5 / fig_w,
                            ax_h / fig_h))
        ax.set_facecolor("#dcdcdc")  # no bathymetry
        _draw_background(ax, fig, bathy, "depth", cax=cax)
        cax.tick_params(labelsize=PRINT_FONT_PT - 0.5)
        _map_axes(ax, frame, bathy.crs)
        ax.tick_params(labelsize=PRINT_FONT_PT - 0.5)
        _scale_bar(ax, frame)
        _draw_field(ax, field, {"the track": corridor} if corridor is not None else None, None,
                    frame=frame)
        _zone_names(ax, field, frame)
        halo = [pe.Stroke(linewidth=3.4, foreground="white"), pe.Normal()]
        ax.plot(xy[:, 0], xy[:, 1], color=PATH_COLOURS[0], lw=1.4, label=name,
                path_effects=halo, zorder=5)
        handles, labels = ax.get_legend_handles_labels()
        if len(xy):
            ax.plot(*xy[0], marker="*", ms=11, color=PATH_COLOURS[0], mec="white", mew=0.8,
                    ls="none", zorder=6)
            ax.plot(*xy[-1], marker="s", ms=13, mfc="none", mec="black", mew=1.6, ls="none",
                    zorder=6)
            handles += [Line2D([], [], marker="*", ms=9, color=PATH_COLOURS[0], ls="none"),
                        Line2D([], [], marker="s", ms=9, mfc="none", mec="black", mew=1.4,
                               ls="none")]
            labels += ["start of the dive", "end of the dive"]
        if launch is not None:
            ax.plot(*launch, marker="o", ms=17, mfc="none", mec="#6a1b9a", mew=1.6, ls="none",
                    zorder=6)
            handles.append(Line2D([], [], marker="o", ms=11, mfc="none", mec="#6a1b9a",
                                  mew=1.4, ls="none"))
            labels.append("launch point")
        if recover is not None:
            ax.plot(*recover, marker="x", ms=9, color="#6a1b9a", mew=1.6, ls="none", zorder=6)
            if recover_radius_m:
                ax.add_patch(Circle(recover, recover_radius_m, fill=False, ec="#6a1b9a",
                                    lw=0.9, ls=":", zorder=6))
            handles.append(Line2D([], [], marker="x", ms=8, color="#6a1b9a", mew=1.4,
                                  ls="none"))
            labels.append("recovery point" + (f" ({recover_radius_m:g} m radius, dotted)"
                                              if recover_radius_m else ""))
        ax.set_xlim(frame[0], frame[1])
        ax.set_ylim(frame[2], frame[3])
        marked = _numbered_marks(ax, marks)
        handles += [h for h, _ in marked]
        labels += [lab for _, lab in marked]
        if title:
            ax.set_title(title, loc="left")
        if side:
            fig.legend(handles, labels, loc="upper left", ncol=1, frameon=False,
                       bbox_to_anchor=((left + ax_w + right) / fig_w, (bottom + ax_h) / fig_h),
                       handlelength=1.8, borderaxespad=0.0)
        else:  # under the tick labels and the axis label: a fixed distance below the axes
            fig.legend(handles, labels, loc="upper center", ncol=3, frameon=False,
                       bbox_to_anchor=(0.5, (bottom - 11.0) / fig_h), handlelength=1.8,
                       columnspacing=1.2, borderaxespad=0.0)
    return _save(fig, path, overwrite, dpi=PRINT_DPI, tight=False)


def _zone_names(ax, field, frame):
    """Each no-go zone's name written on it, inside the frame (white halo)."""
    import matplotlib.patheffects as pe
    import shapely

    if field is None:
        return
    box = shapely.box(frame[0], frame[2], frame[1], frame[3])
    halo = [pe.withStroke(linewidth=2.4, foreground="white")]
    for z in getattr(field, "zones", ()):
        if not z.name or z.geometry is None:
            continue
        part = z.geometry.intersection(box)
        if part.is_empty:
            continue
        p = part.representative_point()
        ax.text(p.x, p.y, str(z.name), ha="center", va="center", fontsize=PRINT_FONT_PT,
                fontweight="bold", color="#8b0000", path_effects=halo, zorder=7, clip_on=True)


# ---------------------------------------------------------------------------------------------
# Feature-distance maps
# ---------------------------------------------------------------------------------------------

#: Largest number of cells whose feature distance is computed for a map; bigger rasters are
#: decimated on a regular stride (the map is shown at the coarser resolution).
MAX_MAP_CELLS = 300_000
#: Cells per chunk of nearest-feature queries.
DISTANCE_CHUNK = 65_536


def _features_space(problem_or_pair):
    if isinstance(problem_or_pair, (tuple, list)):
        features, space = problem_or_pair
        spacing = abs(float(features.transform.a))
    else:
        features, space = problem_or_pair.features, problem_or_pair.space
        spacing = float(getattr(problem_or_pair, "sample_spacing_m", None)
                        or abs(float(features.transform.a)))
    return features, space, spacing


def path_features_w(features, space, path_xy, spacing=None) -> np.ndarray:
    """Whitened features collected along a path sampled every ``spacing`` metres (default the
    cell size); samples without features are dropped."""

    if spacing is None:
        spacing = abs(float(features.transform.a))
    pts = path_points(np.asarray(path_xy, dtype=float).reshape(-1, 2), spacing)
    z = features.sample(pts[:, 0], pts[:, 1])
    z = z[np.isfinite(z).all(axis=1)]
    return space.transform(z) if len(z) else np.empty((0, space.n_features_))


def feature_distance_map(features, space, path_xy, spacing=None, max_cells: int = MAX_MAP_CELLS):
    """Each valid cell's Mahalanobis distance to the nearest feature collected on the path.

    Returns ``(dist, transform)``: a float (rows', cols') raster (NaN where a cell has no
    features) and its affine transform; rasters with more than ``max_cells`` valid cells are
    decimated on a regular stride first.
    """
    from affine import Affine


    collected = path_features_w(features, space, path_xy, spacing)
    if len(collected) == 0:
        raise FeatureError("no sample along the path falls on a cell with features; check that "
                           "the path is in the feature raster's CRS and inside its valid area")
    n_valid = int(features.valid.sum())
    step = max(1, int(np.ceil(np.sqrt(n_valid / max_cells)))) if max_cells else 1
    data = np.asarray(features.data)[:, ::step, ::step]
    valid = np.isfinite(data).all(axis=0)
    out = np.full(valid.shape, np.nan)
    idx = np.flatnonzero(valid.ravel())
    flat = data.reshape(data.shape[0], -1)
    res = np.empty(idx.size)
    for s in range(0, idx.size, DISTANCE_CHUNK):
        sel = idx[s:s + DISTANCE_CHUNK]
        res[s:s + sel.size] = farthest_first(space.transform(flat[:, sel].T.astype(np.float64)),
                                                 collected)
    out.ravel()[idx] = res
    t = features.transform
    return out, t @ Affine.scale(step)


def _distance_map_axes(ax, fig, dist, transform, crs, path_xy, vmax, cmap, show_path=True,
                       colourbar=True, title=None):
    extent = _extent(transform, dist.shape)
    im = ax.imshow(np.ma.masked_invalid(dist), extent=extent, origin="upper", cmap=cmap,
                   vmin=0.0, vmax=vmax, interpolation="nearest")
    _map_axes(ax, extent, crs)
    _scale_bar(ax, extent)
    if show_path and path_xy is not None:
        import matplotlib.patheffects as pe

        xy = np.asarray(path_xy, dtype=float).reshape(-1, 2)
        ax.plot(xy[:, 0], xy[:, 1], color="#00e5ff", lw=1.3,
                path_effects=[pe.Stroke(linewidth=2.8, foreground="black"), pe.Normal()])
        ax.plot(xy[0, 0], xy[0, 1], marker="*", ms=11, color="#00e5ff", mec="black", ls="none")
    if title:
        ax.set_title(title, fontsize=10)
    if colourbar:
        cb = fig.colorbar(im, ax=ax, fraction=0.04, pad=0.02, extend="max")
        cb.set_label("feature distance\n(Mahalanobis, unitless)", fontsize=8)
        cb.ax.tick_params(labelsize=8)
    return im


def _hist_bins(values, n=50):
    """Bins from 0 to the 99.9th percentile (x 1.1); larger values go into the last bin."""
    values = values[np.isfinite(values)]
    if values.size == 0:
        return np.linspace(0.0, 1.0, n + 1)
    top = float(np.percentile(values, 99.9)) * 1.1
    top = max(top, 1e-6)
    return np.linspace(0.0, top, n + 1)


def _hist_axes(ax, values, bins, label=None, colour=None, step=False):
    values = values[np.isfinite(values)]
    n_over = int((values > bins[-1]).sum())
    values = np.minimum(values, bins[-1])
    if label is not None and n_over:
        label = f"{label} ({n_over} {'cell' if n_over == 1 else 'cells'} > {bins[-1]:.1f} in " \
                "the last bin)"
    if step:
        ax.hist(values, bins=bins, histtype="step", lw=1.6, color=colour, label=label)
    else:
        ax.hist(values, bins=bins, color=colour or "#4c72b0", alpha=0.85, label=label)
    ax.set_yscale("log")
    ax.set_xlim(0.0, bins[-1])
    ax.set_xlabel("feature distance to the path (Mahalanobis, unitless)")
    ax.set_ylabel("cells (count, log scale)")
    ax.grid(alpha=0.3)
    ax.tick_params(labelsize=8)
    return n_over


def plot_feature_distance(problem_or_pair, path_xy, path, title: str | None = None,
                          overwrite: bool = False, max_cells: int = MAX_MAP_CELLS,
                          show_path: bool = True):
    """The feature-distance map of a path and its histogram, side by side.

    ``problem_or_pair``: a SurveyProblem or ``(features, space)``.
    """
    plt = _plt()
    features, space, spacing = _features_space(problem_or_pair)
    dist, transform = feature_distance_map(features, space, path_xy, spacing, max_cells)
    vals = dist[np.isfinite(dist)]
    vmax = float(np.percentile(vals, 99)) if vals.size else 1.0
    fig, (ax, axh) = plt.subplots(1, 2, figsize=(14, 5.2),
                                  gridspec_kw={"width_ratios": [1.45, 1.0]})
    _distance_map_axes(ax, fig, dist, transform, features.crs, path_xy, vmax, "magma",
                       show_path=show_path, title="distance of every cell to the path's features")
    bins = _hist_bins(vals)
    n_over = _hist_axes(axh, vals, bins)
    if vals.size:
        axh.axvline(float(np.median(vals)), color="#d62728", lw=1.2,
                    label=f"median {np.median(vals):.2f}")
        if n_over:
            axh.plot([], [], ls="none", label=f"{n_over} cells > {bins[-1]:.1f} in the last bin")
        axh.legend(fontsize=8)
    axh.set_title(f"histogram of {vals.size:,} cells", fontsize=10)
    fig.suptitle(title or "feature distance to the path", fontsize=12)
    fig.tight_layout()
    return _save(fig, path, overwrite)


def plot_feature_distance_grid(problem_or_pair, paths: dict, path, title: str | None = None,
                               overwrite: bool = False, max_cells: int = MAX_MAP_CELLS,
                               show_path: bool = True, ncols: int | None = None):
    """Feature-distance maps of several paths (e.g. each planner and a random transect) on one
    colour scale, plus their histograms overlaid in the last panel, as the paper shows them."""
    plt = _plt()
    features, space, spacing = _features_space(problem_or_pair)
    maps = {name: feature_distance_map(features, space, xy, spacing, max_cells)
            for name, xy in paths.items()}
    allv = np.concatenate([d[np.isfinite(d)] for d, _ in maps.values()]) if maps else np.zeros(1)
    vmax = float(np.percentile(allv, 99)) if allv.size else 1.0
    n = len(maps) + 1
    ncols = ncols or (2 if n <= 4 else 3)
    nrows = int(np.ceil(n / ncols))
    d0, t0 = next(iter(maps.values()))
    ext = _extent(t0, d0.shape)
    aspect = (ext[3] - ext[2]) / max(ext[1] - ext[0], 1e-9)
    panel_w = 6.0
    # The map keeps its aspect in the ~78 % of the panel width its colourbar leaves it.
    panel_h = float(np.clip(0.78 * panel_w * aspect, 2.6, 7.0)) + 0.9
    fig, axes = plt.subplots(nrows, ncols, figsize=(panel_w * ncols, panel_h * nrows),
                             squeeze=False, layout="constrained")
    axes = axes.ravel()
    letters = "abcdefghijklmnopqrstuvwxyz"
    for i, (name, (dist, transform)) in enumerate(maps.items()):
        _distance_map_axes(axes[i], fig, dist, transform, features.crs, paths[name], vmax,
                           "magma", show_path=show_path, colourbar=True,
                           title=f"({letters[i % 26]}) {name}")
    bins = _hist_bins(allv)
    axh = axes[len(maps)]
    for i, (name, (dist, _)) in enumerate(maps.items()):
        _hist_axes(axh, dist.ravel(), bins, label=name, colour=PATH_COLOURS[i % len(PATH_COLOURS)],
                   step=True)
    axh.legend(fontsize=8)
    axh.set_title(f"({letters[len(maps) % 26]}) histograms", fontsize=10)
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.suptitle(title or "feature distance of every cell to the features collected on each path",
                 fontsize=12)
    with atomic_path(path, overwrite) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    plt.close(fig)
    return path


# ---------------------------------------------------------------------------------------------
# t-SNE of the feature space
# ---------------------------------------------------------------------------------------------

#: Pool points embedded with the paths' features.
TSNE_POOL_POINTS = 2500
#: Most features embedded per path (evenly spaced along it).
TSNE_PATH_POINTS = 300


def tsne_embedding(space, paths_features: dict, n_pool: int = TSNE_POOL_POINTS,
                   max_path_points: int = TSNE_PATH_POINTS, random_state: int = 0):
    """Joint 2-D t-SNE of a seeded sample of the pool and every path's whitened features.

    Returns ``(pool_xy (n, 2), pool_labels (n,), {name: (xy (m, 2), labels (m,))})``.
    """
    from sklearn.manifold import TSNE

    rng = np.random.default_rng(random_state)
    pool = np.asarray(space.pool_w_)
    idx = np.arange(len(pool))
    if len(pool) > n_pool:
        idx = np.sort(rng.choice(len(pool), size=n_pool, replace=False))
    parts = [pool[idx]]
    sizes = []
    for z in paths_features.values():
        z = np.asarray(z, dtype=float).reshape(-1, pool.shape[1])
        z = z[np.isfinite(z).all(axis=1)]
        if len(z) > max_path_points:
            z = z[np.linspace(0, len(z) - 1, max_path_points).round().astype(int)]
        parts.append(z)
        sizes.append(len(z))
    x = np.vstack(parts)
    perplexity = float(min(30.0, max(5.0, (len(x) - 1) / 3.0)))
    from threadpoolctl import threadpool_limits

    # One thread: on a busy machine OpenMP threads spinning against each other cost far more
    # than they gain for a few thousand points (measured on 2 shared cores: 47 s vs 4 s for
    # 1 100 points).
    with threadpool_limits(limits=1):
        emb = TSNE(n_components=2, perplexity=perplexity, init="pca", random_state=random_state,
                   learning_rate="auto", n_jobs=1).fit_transform(x)
    pool_xy = emb[:len(idx)]
    out = {}
    start = len(idx)
    for name, m in zip(paths_features, sizes):
        z = parts[1 + list(paths_features).index(name)]
        lab = space.labels_w(z) if len(z) else np.empty(0, dtype=int)
        out[name] = (emb[start:start + m], lab)
        start += m
    return pool_xy, np.asarray(space.pool_labels_)[idx], out


def plot_tsne(space, paths_features: dict, path, title: str | None = None,
              overwrite: bool = False, n_pool: int = TSNE_POOL_POINTS,
              max_path_points: int = TSNE_PATH_POINTS, random_state: int = 0):
    """The feature space in 2-D: a t-SNE of sampled features coloured by cluster (transparent),
    with each path's features overlaid (opaque, black edges), one panel per path.

    ``paths_features``: name -> (m, d) WHITENED features collected along the path.
    """
    plt = _plt()
    pool_xy, pool_lab, emb = tsne_embedding(space, paths_features, n_pool, max_path_points,
                                            random_state)
    n_cl = int(space.n_clusters_)
    colours = np.array(_cluster_colours(n_cl))
    n = max(len(emb), 1)
    ncols = min(n, 2 if n == 4 else 3)
    nrows = int(np.ceil(n / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(5.2 * ncols, 4.9 * nrows), squeeze=False,
                             sharex=True, sharey=True)
    axes = axes.ravel()
    names = list(emb) or ["feature space"]
    for i, name in enumerate(names):
        ax = axes[i]
        ax.scatter(pool_xy[:, 0], pool_xy[:, 1], c=colours[pool_lab % n_cl], s=6, alpha=0.25,
                   linewidths=0, rasterized=True)
        if name in emb:
            xy, lab = emb[name]
            ax.scatter(xy[:, 0], xy[:, 1], c=colours[lab % n_cl] if len(lab) else "k", s=22,
                       edgecolors="black", linewidths=0.7, zorder=3)
            ax.set_title(f"{name}: {len(xy)} path features", fontsize=10)
        ax.set_xlabel("t-SNE dimension 1 (arbitrary units)", fontsize=8)
        ax.set_ylabel("t-SNE dimension 2 (arbitrary units)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.2)
    for ax in axes[len(names):]:
        ax.set_visible(False)
    handles = [plt.Line2D([], [], marker="o", ls="none", color=colours[k], ms=6,
                          label=f"cluster {k}") for k in range(n_cl)]
    handles.append(plt.Line2D([], [], marker="o", ls="none", mfc="white", mec="black", ms=6,
                              label="path feature"))
    fig.legend(handles=handles, loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8,
               title="GMM cluster", title_fontsize=8)
    fig.suptitle(title or f"t-SNE of the feature space ({len(pool_xy):,} sampled cells, "
                 "transparent) and the features collected on each path (opaque)", fontsize=11)
    fig.tight_layout()
    return _save(fig, path, overwrite)


# ---------------------------------------------------------------------------------------------
# Budget study
# ---------------------------------------------------------------------------------------------

def plot_budget_sweep(budgets, stats: dict, path, title: str | None = None,
                      overwrite: bool = False):
    """M_K and M_C against the distance budget, one line per method (mean, +- 1 std bars).

    ``stats``: name -> {"m_k": [(mean, std) | None per budget], "m_c": [...]}; None where the
    method has no result at that budget (e.g. no random transect of that length fits).
    """
    plt = _plt()
    budgets = np.asarray(budgets, dtype=float)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6))
    spec = (("m_k", "$M_K$: sum of centre distances (Mahalanobis, lower is better)"),
            ("m_c", "$M_C$: fraction of clusters visited (higher is better)"))
    for ax, (key, label) in zip(axes, spec):
        for i, (name, st) in enumerate(stats.items()):
            vals = st.get(key) or []
            pts = [(b, v[0], v[1] or 0.0) for b, v in zip(budgets, vals)
                   if v is not None and v[0] is not None and np.isfinite(v[0])]
            if not pts:
                continue
            b, m, s = (np.array(c, dtype=float) for c in zip(*pts))
            dashed = name in ("L_B", "transect")
            ax.errorbar(b, m, yerr=s, marker="o", ms=5, capsize=3, lw=1.6,
                        ls="--" if dashed else "-",
                        color="#555555" if dashed else PATH_COLOURS[i % len(PATH_COLOURS)],
                        label="$L_B$ (random transects)" if name == "L_B" else name)
        ax.set_xlabel("distance budget (m)")
        ax.set_ylabel(label, fontsize=9)
        ax.set_xticks(budgets)
        ax.set_xticklabels([f"{b:g}" for b in budgets], fontsize=8)
        ax.grid(alpha=0.3)
        if key == "m_c":
            ax.set_ylim(-0.02, 1.05)
        ax.legend(fontsize=8)
    fig.suptitle(title or "feature-space coverage against the distance budget", fontsize=12)
    fig.tight_layout()
    return _save(fig, path, overwrite)
