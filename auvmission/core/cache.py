"""The site cache: what planning computes from a site and would compute again the same way (the
features, the fitted feature space, the held-out fits), kept on disk and reused while nothing
that changes it has changed.

Where. ``--cache-dir DIR``, else ``$AUVMISSION_CACHE``, else the user's cache folder
(``platformdirs.user_cache_dir("auvmission")``: ``~/.cache/auvmission`` on Linux, honouring
``$XDG_CACHE_HOME``). A disabled cache (``--no-cache``) neither reads nor writes anything.

Keys. An entry's key is the SHA-256 of one canonical JSON (sorted keys, no spaces) of everything
that changes it: its kind, the entry format, the site (the raster file's SHA-256, the band, the
values reading, the CRS given, and the grid as read: its transform, shape, CRS and cells, so a
crop by an area box or polygon is another site), what was computed and how (the feature kind,
the feature space's settings and seed, the held-out fits' settings), the SHA-256 of the source
files of the code that computes it (an edit of that code is another key), and the versions of
auvmission, numpy and, for pickled scikit-learn objects, scikit-learn. The same inputs give the
same key on every run and every machine.

Layout. ``ROOT/site/KIND/KEY.entry``, KIND one of :data:`SITE_KINDS`. The encoded features keep
their own files beside them: ``ROOT/models/*.pt`` (autoencoders trained on a site) and
``ROOT/features/*.tif`` (encoded feature rasters); :meth:`SiteCache.list_entries` and
:meth:`SiteCache.clear` cover those too (kinds ``encoder`` and ``encoded``).

Format of an entry. The line :data:`MAGIC`, then one line of JSON, the header (``format``,
``key``, ``kind``, ``created`` (seconds since the epoch), ``size`` and ``sha256`` of the
payload, ``site``: the raster's file name and SHA-256, ``fields``: what the key was made of),
then the payload: a pickle (protocol 5) of ``{"value": ..., "warnings": [(category, text)]}``,
the warnings the computation raised, raised again each time the entry is reused. An entry is
written to a temporary file in its own folder and renamed into place (``os.replace``): a reader
sees a whole entry or none, and two processes writing one entry at once both succeed (the last
rename wins; both wrote the same). An entry that cannot be read (a bad header, another key or
kind inside, a payload shorter than its size or with another SHA-256, a pickle that does not
load) is deleted and computed again, with one :class:`CacheWarning`.

Size. A site of a million cells takes about 25 MB (its geometric features most of it). After
each write the entries least recently used (each use touches its file) are deleted while the
cache holds more than :data:`DEFAULT_MAX_MB` MB, or ``$AUVMISSION_CACHE_MAX_MB`` (0: no limit).
``auvmission cache list`` shows what is kept, ``auvmission cache clear`` empties it.

Trust. Entries are pickles, and reading a pickle can run code: keep the cache in a folder only
you can write to (the default is).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import pickle
import re
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from .. import __version__
from .errors import AuvMissionWarning, InputError

#: The cache root's environment variable.
ENV = "AUVMISSION_CACHE"
#: The size limit's environment variable (MB; 0: no limit).
MAX_ENV = "AUVMISSION_CACHE_MAX_MB"
#: Default size limit (MB).
DEFAULT_MAX_MB = 2048
#: Version of the entry format (part of every key: a new format never reads an old entry).
FORMAT_VERSION = 1
#: The first line of every entry.
MAGIC = b"auvmission-cache\n"
#: The longest header line read (bytes).
MAX_HEADER = 1 << 16
#: The kinds of entries this module writes, and the encoded features' own files:
#: kind -> (folder under the root, file name pattern).
SITE_KINDS = ("features", "space", "heldout")
FILE_KINDS = {
    "encoder": ("models", re.compile(r"^[0-9a-f]{0,64}-default-s-?\d+\.pt$")),
    "encoded": ("features", re.compile(r"^[0-9a-f]{20}-[0-9a-f]{16}\.tif$")),
}
KINDS = SITE_KINDS + tuple(FILE_KINDS)
#: What each kind holds, in words.
KIND_WORDS = {
    "features": "computed features of a site (geometric)",
    "space": "fitted feature space (whitening, pool, centres, clusters) of a site and seed",
    "heldout": "held-out feature-space fits of a site and seed",
    "encoder": "autoencoder trained on a site (encoded features)",
    "encoded": "encoded features of a site",
}
#: Temporary files of a write left behind (a process killed mid-write) are removed after this.
STALE_TMP_S = 3600.0
_SITE = "site"
_SUFFIX = ".entry"
_TMP_PREFIX = ".tmp-"


class CacheWarning(AuvMissionWarning):
    """A cache entry that could not be read (computed again) or written (the command goes on)."""


# ---------------------------------------------------------------------------------- keys
def default_root() -> Path:
    """``$AUVMISSION_CACHE``, else ``platformdirs.user_cache_dir("auvmission")``."""
    env = os.environ.get(ENV)
    if env:
        return Path(env).expanduser()
    import platformdirs

    return Path(platformdirs.user_cache_dir("auvmission", appauthor=False))


def _plain(v):
    """A JSON-able form of what ``json`` does not take itself (numpy scalars, paths, sets)."""
    if hasattr(v, "item") and getattr(v, "shape", None) == ():
        return v.item()
    if isinstance(v, (set, frozenset)):
        return sorted(v)
    if isinstance(v, os.PathLike):
        return os.fspath(v)
    raise TypeError(f"a cache key cannot hold {type(v).__name__} {v!r}")


def canonical_json(fields) -> str:
    """One text for one value: sorted keys, no spaces, floats as Python's shortest repr, no
    NaN."""
    return json.dumps(fields, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=False, default=_plain)


def make_key(kind: str, fields: dict) -> str:
    """The SHA-256 (hex) of the canonical JSON of ``kind``, the format and ``fields``."""
    text = canonical_json({"kind": kind, "format": FORMAT_VERSION, "fields": fields})
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def _dist_version(name: str):
    from importlib import metadata

    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def versions(sklearn: bool = False) -> dict:
    """The versions an entry depends on: auvmission, Python's major.minor, numpy, and
    scikit-learn for entries holding its objects (read without importing it)."""
    out = {"auvmission": __version__, "python": "%d.%d" % sys.version_info[:2],
           "numpy": _dist_version("numpy")}
    if sklearn:
        out["scikit-learn"] = _dist_version("scikit-learn")
    return out


def code_digest(*modules) -> str:
    """SHA-256 of the source files of ``modules``: an edit of the code that computes an entry
    makes it another entry. Read once per process."""
    h = hashlib.sha256()
    for mod in modules:
        name = getattr(mod, "__name__", "")
        h.update(name.encode())
        h.update(_source_digest(name, getattr(mod, "__file__", None)).encode())
    return h.hexdigest()


_SOURCES: dict = {}


def _source_digest(name: str, path) -> str:
    if name not in _SOURCES:
        try:
            _SOURCES[name] = hashlib.sha256(Path(path).read_bytes()).hexdigest() if path else ""
        except OSError:
            _SOURCES[name] = ""
    return _SOURCES[name]


def _crs_text(crs) -> str:
    return crs.to_wkt() if hasattr(crs, "to_wkt") else str(crs)


def _array_bytes(h, a) -> None:
    import numpy as np

    a = np.ascontiguousarray(a)
    h.update(f"{a.dtype.str}{a.shape}".encode())
    h.update(memoryview(a).cast("B"))


def grid_digest(bathy) -> str:
    """SHA-256 of a bathymetry's grid as read: transform, shape, CRS and every cell (an area
    crop or polygon mask changes it)."""
    h = hashlib.sha256()
    h.update(repr(tuple(float(v) for v in tuple(bathy.transform)[:6])).encode())
    h.update(_crs_text(bathy.crs).encode())
    _array_bytes(h, bathy.depth)
    return h.hexdigest()


def site_fields(bathy) -> dict:
    """The key fields of the site a bathymetry is (read from a file: it has ``sha256``)."""
    return {"raster_sha256": bathy.sha256, "band": getattr(bathy, "band", None),
            "values": getattr(bathy, "values", None), "crs": getattr(bathy, "given_crs", None),
            "grid": grid_digest(bathy)}


def site_words(bathy) -> dict:
    """What the listing says of the site: the raster's file name and SHA-256."""
    src = getattr(bathy, "source", None)
    return {"name": Path(src).name if src else None, "sha256": getattr(bathy, "sha256", None)}


def features_digest(features) -> str:
    """SHA-256 of a feature raster's content (kind, band names, grid, cells), or of an (n, d)
    array."""
    h = hashlib.sha256()
    if hasattr(features, "data") and hasattr(features, "names"):
        h.update(canonical_json({"kind": getattr(features, "kind", None),
                                 "names": [str(n) for n in features.names],
                                 "transform": [float(v) for v in tuple(features.transform)[:6]],
                                 "crs": _crs_text(features.crs)}).encode())
        _array_bytes(h, features.data)
    else:
        _array_bytes(h, features)
    return h.hexdigest()


# ---------------------------------------------------------------------------------- entries
@dataclass
class Entry:
    """One file of the cache as :meth:`SiteCache.list_entries` finds it."""

    kind: str
    path: Path
    size: int  # bytes of the file
    used: float  # last use (the file's modification time), seconds since the epoch
    key: str | None = None
    created: float | None = None
    site: dict = field(default_factory=dict)
    damaged: bool = False

    @property
    def age_s(self) -> float:
        return max(0.0, time.time() - (self.created if self.created is not None else self.used))


class _Damaged(Exception):
    pass


def _read_header(fh) -> dict:
    if fh.readline(len(MAGIC) + 1) != MAGIC:
        raise _Damaged("not a cache entry")
    line = fh.readline(MAX_HEADER)
    if not line.endswith(b"\n"):
        raise _Damaged("truncated header")
    try:
        header = json.loads(line)
    except ValueError:
        raise _Damaged("bad header") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT_VERSION:
        raise _Damaged("another entry format")
    return header


def _max_bytes_from_env() -> int | None:
    text = os.environ.get(MAX_ENV, "").strip()
    if not text:
        return DEFAULT_MAX_MB * 1024 * 1024
    try:
        mb = float(text)
    except ValueError:
        mb = -1.0
    if not (mb >= 0 and mb == mb and mb != float("inf")):
        raise InputError(f"{MAX_ENV}={text!r}: give the cache's largest size in MB (0: no limit)")
    return None if mb == 0 else int(mb * 1024 * 1024)


class SiteCache:
    """The site cache at ``root`` (None: :func:`default_root`); ``enabled`` False reads and
    writes nothing. ``max_bytes``: the size kept after each write (None: from
    ``$AUVMISSION_CACHE_MAX_MB``, default :data:`DEFAULT_MAX_MB` MB; 0: no limit)."""

    def __init__(self, root=None, enabled: bool = True, max_bytes: int | None = None):
        self.root = Path(root).expanduser() if root is not None else default_root()
        self.enabled = bool(enabled)
        self.max_bytes = _max_bytes_from_env() if max_bytes is None else (int(max_bytes) or None)
        self.hits = 0
        self.misses = 0

    @classmethod
    def from_options(cls, cache_dir=None, no_cache: bool = False) -> "SiteCache":
        """The cache of a command's ``--cache-dir`` and ``--no-cache``."""
        if cache_dir is not None:
            p = Path(cache_dir).expanduser()
            if p.exists() and not p.is_dir():
                raise InputError(f"--cache-dir {cache_dir}: is a file; give a folder (created "
                                 "if missing)")
        if no_cache:
            return cls(cache_dir, enabled=False, max_bytes=0) if cache_dir is not None else \
                cls.disabled()
        return cls(cache_dir)

    @classmethod
    def disabled(cls) -> "SiteCache":
        """A cache that reads and writes nothing (its root is never looked up)."""
        obj = cls.__new__(cls)
        obj.root, obj.enabled, obj.max_bytes, obj.hits, obj.misses = None, False, None, 0, 0
        return obj

    def __repr__(self):
        return f"SiteCache({str(self.root)!r}, enabled={self.enabled})"

    # -------------------------------------------------------------- one entry
    def path_for(self, kind: str, key: str) -> Path:
        if kind not in SITE_KINDS:
            raise ValueError(f"unknown cache kind {kind!r}")
        return self.root / _SITE / kind / f"{key}{_SUFFIX}"

    def get_or_compute(self, kind: str, fields: dict, compute, site=None):
        """``compute()``, or the value an earlier call with the same ``kind`` and ``fields``
        stored. The warnings ``compute`` raised are raised again on every reuse."""
        if not self.enabled:
            return compute()
        key = make_key(kind, fields)
        found, payload = self.load(kind, key)
        if found:
            self.hits += 1
            _replay(payload.get("warnings") or ())
            return payload["value"]
        self.misses += 1
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                value = compute()
        except BaseException:
            _replay([(w.category, str(w.message)) for w in caught])  # said before it failed
            raise
        said = [(w.category, str(w.message)) for w in caught]
        self.store(kind, key, value, site=site, fields=fields, warned=said)
        _replay(said)
        return value

    def load(self, kind: str, key: str):
        """``(True, payload)`` of a whole entry, else ``(False, None)``; a damaged entry is
        deleted (one :class:`CacheWarning`)."""
        path = self.path_for(kind, key)
        try:
            fh = open(path, "rb")
        except FileNotFoundError:
            return False, None
        except OSError as exc:
            _warn(f"site cache: cannot read {path} ({exc.strerror or exc}); computing the "
                  f"{kind} again")
            return False, None
        try:
            with fh:
                header = _read_header(fh)
                if header.get("key") != key or header.get("kind") != kind:
                    raise _Damaged("it holds another entry")
                size = header.get("size")
                data = fh.read(size + 1) if isinstance(size, int) and size >= 0 else b""
                if not isinstance(size, int) or len(data) != size:
                    raise _Damaged("truncated")
                if hashlib.sha256(data).hexdigest() != header.get("sha256"):
                    raise _Damaged("its checksum does not match")
                try:
                    payload = pickle.loads(data)
                except Exception as exc:  # noqa: BLE001 - any unpickling failure is damage
                    raise _Damaged(f"unreadable: {type(exc).__name__}") from None
                if not isinstance(payload, dict) or "value" not in payload:
                    raise _Damaged("no value inside")
        except (_Damaged, OSError) as exc:
            why = str(exc) if isinstance(exc, _Damaged) else (exc.strerror or str(exc))
            with contextlib.suppress(OSError):
                path.unlink()
            _warn(f"site cache: damaged {kind} entry {path.name[:16]}... ({why}) deleted; "
                  "computing it again")
            return False, None
        with contextlib.suppress(OSError):
            os.utime(path)  # used now: the last to be pruned
        return True, payload

    def store(self, kind: str, key: str, value, site=None, fields=None, warned=()) -> Path | None:
        """Write an entry atomically; a failure to write is one :class:`CacheWarning` (the
        command goes on without the cache). Returns the entry's path, or None."""
        if not self.enabled:
            return None
        path = self.path_for(kind, key)
        try:
            data = pickle.dumps({"value": value, "warnings": _picklable(warned)}, protocol=5)
        except Exception as exc:  # noqa: BLE001 - an object that does not pickle is not kept
            _warn(f"site cache: the {kind} cannot be kept ({type(exc).__name__}: {exc})")
            return None
        header = {"format": FORMAT_VERSION, "key": key, "kind": kind, "created": time.time(),
                  "size": len(data), "sha256": hashlib.sha256(data).hexdigest(),
                  "site": dict(site or {}), "fields": fields}
        try:
            head = canonical_json(header).encode("ascii") + b"\n"
        except (TypeError, ValueError):
            header["fields"] = None
            head = canonical_json(header).encode("ascii") + b"\n"
        tmp = None
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=_TMP_PREFIX, suffix=".part", dir=path.parent)
            with os.fdopen(fd, "wb") as fh:
                fh.write(MAGIC)
                fh.write(head)
                fh.write(data)
            os.replace(tmp, path)
            tmp = None
        except OSError as exc:
            _warn(f"site cache: cannot write {path.parent} ({exc.strerror or exc}); going on "
                  "without it (--cache-dir elsewhere, or --no-cache)")
            return None
        finally:
            if tmp is not None:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
        if self.max_bytes:
            self.prune(self.max_bytes, keep=(path,))
        return path

    # -------------------------------------------------------------- the whole cache
    def _files(self):
        """``(kind, path)`` of every file of the cache (none when it is disabled or absent)."""
        if self.root is None or not self.root.is_dir():
            return
        for kind in SITE_KINDS:
            folder = self.root / _SITE / kind
            if folder.is_dir():
                for p in sorted(folder.iterdir()):
                    if p.suffix == _SUFFIX and p.is_file():
                        yield kind, p
        for kind, (sub, pattern) in FILE_KINDS.items():
            folder = self.root / sub
            if folder.is_dir():
                for p in sorted(folder.iterdir()):
                    if pattern.match(p.name) and p.is_file():
                        yield kind, p

    def _temporaries(self):
        if self.root is None:
            return
        for kind in SITE_KINDS:
            folder = self.root / _SITE / kind
            if folder.is_dir():
                yield from (p for p in folder.iterdir() if p.name.startswith(_TMP_PREFIX))

    def list_entries(self, kind: str | None = None) -> list:
        """Every :class:`Entry` (of ``kind``), the most recently used first. Only headers are
        read: listing loads nothing the entries hold."""
        out = []
        for k, p in self._files():
            if kind is not None and k != kind:
                continue
            try:
                st = p.stat()
            except OSError:
                continue  # deleted meanwhile
            e = Entry(kind=k, path=p, size=st.st_size, used=st.st_mtime)
            if k in SITE_KINDS:
                try:
                    with open(p, "rb") as fh:
                        h = _read_header(fh)
                    e.key, e.created = h.get("key"), h.get("created")
                    e.site = h.get("site") or {}
                    e.damaged = h.get("kind") != k or h.get("key") != p.stem
                except (_Damaged, OSError):
                    e.damaged = True
            else:
                prefix = p.name.split("-", 1)[0]
                e.site = {"sha256": prefix} if k == "encoder" else {"grid": prefix}
            out.append(e)
        out.sort(key=lambda e: e.used, reverse=True)
        return out

    def total_bytes(self) -> int:
        return sum(e.size for e in self.list_entries())

    def clear(self, kind: str | None = None) -> tuple:
        """Delete every entry (of ``kind``); ``(entries, bytes)`` deleted. Only the cache's own
        files are touched, never anything else in its folder."""
        if kind is not None and kind not in KINDS:
            raise InputError(f"--kind {kind!r}: choose one of {', '.join(KINDS)}")
        n = size = 0
        for e in self.list_entries(kind):
            try:
                e.path.unlink()
            except FileNotFoundError:
                continue
            n += 1
            size += e.size
        if kind is None or kind in SITE_KINDS:
            for p in self._temporaries():
                with contextlib.suppress(OSError):
                    p.unlink()
        return n, size

    def prune(self, max_bytes: int, keep=()) -> int:
        """Delete the least recently used entries while the cache holds more than
        ``max_bytes`` (never those in ``keep``), and write leftovers older than an hour;
        the number deleted."""
        now = time.time()
        for p in self._temporaries():
            with contextlib.suppress(OSError):
                if now - p.stat().st_mtime > STALE_TMP_S:
                    p.unlink()
        entries = self.list_entries()
        total = sum(e.size for e in entries)
        kept = {Path(k) for k in keep}
        n = 0
        for e in sorted(entries, key=lambda e: e.used):
            if total <= max_bytes:
                break
            if e.path in kept:
                continue
            with contextlib.suppress(FileNotFoundError):
                e.path.unlink()
                n += 1
            total -= e.size
        return n


def _warn(text: str) -> None:
    warnings.warn(text, CacheWarning, stacklevel=3)


def _picklable(said) -> list:
    """The warnings as stored: a category that cannot be pickled (defined inside a function)
    is kept as the nearest one that can."""
    out = []
    for category, text in said:
        try:
            pickle.dumps(category)
        except Exception:  # noqa: BLE001
            category = AuvMissionWarning if issubclass(category, AuvMissionWarning) else \
                UserWarning
        out.append((category, text))
    return out


def _replay(said) -> None:
    for category, text in said:
        if not (isinstance(category, type) and issubclass(category, Warning)):
            category = UserWarning
        warnings.warn(text, category, stacklevel=3)
