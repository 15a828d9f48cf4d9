"""``auvmission cache``: what the site cache keeps (``list``), and emptying it (``clear``)."""

from __future__ import annotations

import click

from ..core.cache import KIND_WORDS, KINDS, SiteCache
from .common import cache_dir_option, handle_errors

_KIND_HELP = "; ".join(f"{k}: {w}" for k, w in KIND_WORDS.items())


@click.group("cache")
@handle_errors
def cache():
    """List or clear the site cache, where the features, fitted feature spaces and held-out
    fits of the sites planned on (`plan`, `export`, `campaign`, `evaluate`) are kept, so that
    planning on a site again does not compute them again.

    Each entry is keyed by everything that changes it (the raster's SHA-256, band, values, CRS
    and crop, the settings and seed, the code and library versions); a damaged entry is deleted
    and computed again. Its folder: --cache-dir, else $AUVMISSION_CACHE, else the user's cache
    folder. It keeps at most $AUVMISSION_CACHE_MAX_MB MB (default 2048; 0: no limit), the least
    recently used entries deleted first."""


def _size(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB"):  # of 1024
        if n < 1024 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024.0
    return f"{n:.1f} GB"  # pragma: no cover


def _age(s: float) -> str:
    if s < 60:
        return f"{s:.0f} s"
    if s < 3600:
        return f"{s / 60:.0f} min"
    if s < 86400:
        return f"{s / 3600:.1f} h"
    return f"{s / 86400:.1f} d"


def _site(entry) -> str:
    site = entry.site or {}
    sha = (site.get("sha256") or "")[:12]
    name = site.get("name")
    if entry.damaged:
        return "(damaged: deleted when next read)"
    if name:
        return f"{name} ({sha})" if sha else name
    if sha:
        return f"sha256 {sha}"
    return f"grid {site.get('grid', '?')[:12]}"


@cache.command("list")
@click.option("--kind", "kinds", multiple=True, type=click.Choice(KINDS),
              help=f"List only entries of this kind (repeatable): {_KIND_HELP}.")
@cache_dir_option("cache")
@handle_errors
def list_(kinds, cache_dir):
    """List the entries of the site cache, the most recently used first: kind, site (the
    raster's file name and the start of its SHA-256), size and age; then the total."""
    c = SiteCache.from_options(cache_dir)
    entries = [e for e in c.list_entries() if not kinds or e.kind in kinds]
    click.echo(f"site cache: {c.root}")
    if not entries:
        click.echo("  no entries")
        return
    rows = [(e.kind, _site(e), _size(e.size), _age(e.age_s)) for e in entries]
    head = ("kind", "site", "size", "age")
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(4)]
    for r in [head, *rows]:
        click.echo(f"  {r[0]:<{widths[0]}}  {r[1]:<{widths[1]}}  {r[2]:>{widths[2]}}  "
                   f"{r[3]:>{widths[3]}}".rstrip())
    total = sum(e.size for e in entries)
    limit = f" (kept under {_size(c.max_bytes)})" if c.max_bytes else " (no size limit)"
    click.echo(f"  {len(entries)} entr{'y' if len(entries) == 1 else 'ies'}, {_size(total)}"
               f"{limit}")


@cache.command("clear")
@click.option("--kind", "kinds", multiple=True, type=click.Choice(KINDS),
              help=f"Delete only entries of this kind (repeatable): {_KIND_HELP}. Default: "
              "every entry.")
@cache_dir_option("cache")
@handle_errors
def clear(kinds, cache_dir):
    """Delete the entries of the site cache (of --kind): they are computed again when next
    needed. Only the cache's own files are deleted, nothing else in its folder."""
    c = SiteCache.from_options(cache_dir)
    n = size = 0
    for kind in kinds or (None,):
        k, b = c.clear(kind)
        n, size = n + k, size + b
    click.echo(f"deleted {n} entr{'y' if n == 1 else 'ies'} ({_size(size)}) from {c.root}")
