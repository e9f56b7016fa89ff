"""An on-disk cache of fitted paths, so a recompile re-fits only the moves that changed.

A fit depends only on the move *relative to its start* (fitting commutes with rigid motions of
the stage), the path mode, the curvature limits of the robot type, the curvatures its ``=``
neighbours pin at either end, and the fitting algorithm.  The key hashes exactly those; the
entry stores the pieces, which are frame-free (gear, length, curvature), so a hit is re-anchored
at whatever start pose the segment has now.

Entries are small JSON files written with :func:`ccr.fileio.write_atomic`, so an interrupted
compile or two compiles at once never leave a torn entry.  Every entry is validated when it is
read: an unreadable, stale or malformed one (a non-finite number, a gear other than +-1, a
negative length), one whose digest does not match (damaged or edited on disk, or stored under
another key), or one the caller's own check rejects, is deleted and counts as a miss, so a bad
entry costs one re-fit, never a broken compile.  The digest (SHA-256 of the key and the
entry's content) costs microseconds a hit; re-integrating the path to check its end pose cost
a third of a millisecond.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path as FsPath

from ccr.diagnostics import CODES, Diagnostic, SrcLoc
from ccr.fileio import write_atomic
from ccr.ir import Gear, Path, PathPiece, Profile, RobotType, Segment

#: The files whose code decides a fit's result, relative to the ``ccr`` package.
_FIT_SOURCES = ("optimize/cc_fit.py", "optimize/steering.py", "optimize/paths.py", "optimize/cache.py", "ir/path.py")


def _source_fingerprint() -> str:
    """A digest of the code that computes fits.

    Part of every key, so that an upgraded or edited CCR never serves a fit made by other code:
    bumping a constant by hand is too easy to forget (a stale cache once served fallback paths
    that the new fitter no longer produced).
    """
    package = FsPath(__file__).resolve().parent.parent
    digest = hashlib.sha256()
    for name in _FIT_SOURCES:
        try:
            digest.update((package / name).read_bytes())
        except OSError:
            digest.update(name.encode())
    return digest.hexdigest()[:16]


#: Bump when anything that changes a fit's result changes (formulation, tolerances, limits);
#: the source fingerprint covers edits of the fitting code itself.
ALGORITHM_VERSION = "cc-fit-2+" + _source_fingerprint()


@dataclass(frozen=True, slots=True)
class CachedFit:
    """What a fit produced: the pieces (frame-free) and any notes (fallback warnings)."""

    pieces: tuple[PathPiece, ...]
    notes: tuple[str, ...] = ()


#: The boundary curvatures a fit was pinned to: (gear, curvature) at the start and end, or None.
Pins = tuple[tuple[Gear, float] | None, tuple[Gear, float] | None]


def fit_key(
    mode: str,
    relative: tuple[float, float, float],
    k_max: float,
    sigma_max: float,
    pins: Pins = (None, None),
) -> str:
    """The cache key of a fit: a hex digest of everything that determines it.

    ``relative`` is the target in the start frame (ahead m, left m, yaw rad); it is rounded to
    1e-9 so that the rounding noise of re-expressing one move at another place does not split
    entries.  ``pins`` are exact (repr) floats: they are the neighbours' own curvatures.
    """
    doc = {
        "v": ALGORITHM_VERSION,
        "mode": mode,
        "rel": [round(v, 9) + 0.0 for v in relative],  # + 0.0 folds -0.0 into 0.0
        "k_max": repr(float(k_max)),
        "sigma_max": repr(float(sigma_max)),
        "pins": [None if p is None else [int(p[0]), repr(float(p[1]))] for p in pins],
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


class BadEntryError(ValueError):
    """A cache entry that does not hold a well-formed fit."""


def _finite(value: object) -> float:
    # bool is an int: an entry with true/false in it was not written by this module.
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise BadEntryError(f"not a finite number: {value!r}")
    return float(value)


def _piece(row: object) -> PathPiece:
    if not isinstance(row, Sequence) or isinstance(row, str) or len(row) != 4:
        raise BadEntryError(f"not a piece: {row!r}")
    gear, length, k0, k1 = row
    if gear not in (1, -1) or isinstance(gear, bool):
        raise BadEntryError(f"not a gear: {gear!r}")
    ln = _finite(length)
    if ln < 0.0:
        raise BadEntryError(f"negative length: {ln!r}")
    return PathPiece(1 if gear == 1 else -1, ln, _finite(k0), _finite(k1))


def _digest(key: str, pieces: object, notes: object) -> str:
    """What proves an entry holds what was stored under ``key``: a hash of both together."""
    return hashlib.sha256(json.dumps([key, pieces, notes]).encode()).hexdigest()


def parse_entry(text: str, key: str) -> CachedFit:
    """The fit an entry's text holds; :class:`BadEntryError` if it is stale, malformed, or not
    the entry stored under ``key``."""
    try:
        doc = json.loads(text)
    except ValueError as exc:  # JSONDecodeError, and NaN spelled in ways json refuses
        raise BadEntryError(str(exc)) from exc
    if not isinstance(doc, dict) or doc.get("v") != ALGORITHM_VERSION:
        raise BadEntryError("stale or foreign entry")
    rows, notes = doc.get("pieces"), doc.get("notes", [])
    if not isinstance(rows, list) or not rows:
        raise BadEntryError("no pieces")
    if not isinstance(notes, list) or not all(isinstance(n, str) for n in notes):
        raise BadEntryError("notes are not text")
    if doc.get("sum") != _digest(key, rows, notes):
        raise BadEntryError("the digest does not match: damaged, edited, or another key's entry")
    return CachedFit(tuple(_piece(r) for r in rows), tuple(notes))


# --- speed profiles ------------------------------------------------------------------------------
#
# A robot's speed profiles depend on its segments' control strings, speed settings, kinds and
# the gear phases of their paths (pieces: frame-free), its type and where barriers stop it, and
# on the profiling code.  The profile part of the cache keeps one entry per robot chain under a
# hash of exactly that; the warnings are stored without their source locations, which are put
# back from the segments of the compile that hits (a line moved in the script still hits).


def _tree_fingerprint() -> str:
    """A digest of every module the profiles depend on (all of ccr.optimize and ccr.ir, the
    defaults) and of the Ruckig release that joins their plateaus."""
    package = FsPath(__file__).resolve().parent.parent
    digest = hashlib.sha256()
    for folder in ("optimize", "ir"):
        for file in sorted((package / folder).glob("*.py")):
            digest.update(file.name.encode())
            digest.update(file.read_bytes())
    digest.update((package / "defaults.py").read_bytes())
    from importlib import metadata  # here: importing it costs more than a warm recompile's lookups

    try:
        digest.update(metadata.version("ruckig").encode())
    except metadata.PackageNotFoundError:  # a build without its metadata: the code still counts
        digest.update(b"ruckig?")
    return digest.hexdigest()[:16]


_PROFILE_VERSION: list[str] = []


def profile_version() -> str:
    """The code version every profile entry is keyed with (computed once, on first use)."""
    if not _PROFILE_VERSION:
        _PROFILE_VERSION.append("profiles-1+" + _tree_fingerprint())
    return _PROFILE_VERSION[0]


def _piece_rows(path: Path) -> list[list[float]]:
    # float(): a fresh fit's numbers may be NumPy floats, whose repr differs from a cached fit's.
    return [[int(p.gear), float(p.length), float(p.k_start), float(p.k_end)] for p in path.pieces]


def chain_key(
    segments: Sequence[Segment], paths: Sequence[Path | None], rtype: RobotType, stops_after: Sequence[bool]
) -> str:
    """The cache key of one robot's profile chain: a hex digest of everything that determines it."""
    rows = [
        [
            seg.kind,
            seg.robot,
            seg.is_wait,
            repr(seg.spec) if seg.is_wait else type(seg.spec).__name__,
            repr(seg.control),
            repr(seg.speed),
            None if path is None else _piece_rows(path),
        ]
        for seg, path in zip(segments, paths, strict=True)
    ]
    doc = [profile_version(), repr(rtype), [bool(s) for s in stops_after], rows]
    return hashlib.sha256(json.dumps(doc).encode()).hexdigest()


def _note_row(note: Diagnostic) -> list[object]:
    return [note.severity, note.code, note.message, list(note.robots), note.t_start, note.t_end]


def _note(row: object, segment: Segment) -> Diagnostic:
    if not isinstance(row, list) or len(row) != 6:
        raise BadEntryError(f"not a note: {row!r}")
    severity, code, message, robots, t_start, t_end = row
    if severity not in ("error", "warning") or code not in CODES or not isinstance(message, str):
        raise BadEntryError(f"not a note: {row!r}")
    if not isinstance(robots, list) or not all(isinstance(r, str) for r in robots):
        raise BadEntryError(f"not a note: {row!r}")
    times = [None if t is None else _finite(t) for t in (t_start, t_end)]
    src = (segment.src,) if isinstance(segment.src, SrcLoc) else tuple(segment.src or ())
    return Diagnostic(severity, code, message, tuple(robots), times[0], times[1], src)


def _profile(row: object) -> Profile:
    if not isinstance(row, list) or len(row) != 3 or not isinstance(row[2], list):
        raise BadEntryError(f"not a profile: {row!r}")
    try:
        pieces = tuple((float(d), float(a), float(j)) for d, a, j in row[2])
        v0, length = float(row[0]), float(row[1])
    except (TypeError, ValueError) as exc:  # not three numbers
        raise BadEntryError(f"not a profile: {row!r}") from exc
    if not all(map(math.isfinite, (v0, length, *(x for p in pieces for x in p)))):
        raise BadEntryError(f"not finite: {row!r}")
    return Profile(pieces, v0, length)


#: A robot's profiles and, per segment, its warnings.
Chain = tuple[list[Profile], list[list[Diagnostic]]]


def _chain_text(key: str, chain: Chain) -> str:
    """An entry's text: a header line (version, digest of the body and the key), then the body."""
    profiles, notes = chain
    body = json.dumps(
        {
            "profiles": [[p.v0, p.length, [list(piece) for piece in p.pieces]] for p in profiles],
            "notes": [[_note_row(n) for n in seg_notes] for seg_notes in notes],
        }
    )
    return json.dumps({"v": profile_version(), "sum": _text_digest(key, body)}) + "\n" + body


def _text_digest(key: str, body: str) -> str:
    # Over the text itself: checking it costs one hash, not a re-encoding of what was parsed.
    return hashlib.sha256(key.encode() + b"\n" + body.encode()).hexdigest()


def parse_chain(text: str, key: str, segments: Sequence[Segment]) -> Chain:
    """The profiles and warnings a chain entry holds, the warnings placed at ``segments``'
    locations; :class:`BadEntryError` if the entry is stale, malformed or not ``key``'s."""
    header_text, _, body = text.partition("\n")
    try:
        header = json.loads(header_text)
    except ValueError as exc:
        raise BadEntryError(str(exc)) from exc
    if not isinstance(header, dict) or header.get("v") != profile_version():
        raise BadEntryError("stale or foreign entry")
    if header.get("sum") != _text_digest(key, body):
        raise BadEntryError("the digest does not match: damaged, edited, or another key's entry")
    try:
        doc = json.loads(body)
    except ValueError as exc:
        raise BadEntryError(str(exc)) from exc
    if not isinstance(doc, dict):
        raise BadEntryError("not an entry")
    rows, notes = doc.get("profiles"), doc.get("notes")
    if not isinstance(rows, list) or not isinstance(notes, list) or not len(rows) == len(notes) == len(segments):
        raise BadEntryError("not one profile per segment")
    if not all(isinstance(n, list) for n in notes):
        raise BadEntryError("notes are not lists")
    return (
        [_profile(r) for r in rows],
        [[_note(n, seg) for n in seg_notes] for seg_notes, seg in zip(notes, segments, strict=True)],
    )


class _ChainStore:
    """The profile-chain half of :class:`PathCache` (entries under ``<directory>/profiles/``)."""

    directory: FsPath
    dropped: int
    #: Robot chains whose profiles came from the cache, and those profiled afresh.
    chain_hits = 0
    chain_misses = 0

    def _chain_file(self, key: str) -> FsPath:
        return self.directory / "profiles" / f"{key}.json"

    def load_chain(self, key: str, segments: Sequence[Segment]) -> Chain | None:
        """The chain stored under ``key`` with its warnings at ``segments``' locations, or ``None``."""
        file = self._chain_file(key)
        try:
            text = file.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            self.chain_misses += 1
            return None
        try:
            chain = parse_chain(text, key, segments)
        except BadEntryError:
            self.chain_misses += 1
            self.dropped += 1
            with contextlib.suppress(OSError):
                file.unlink()
            return None
        self.chain_hits += 1
        return chain

    def store_chain(self, key: str, chain: Chain, segments: Sequence[Segment]) -> None:
        """Store a chain; one whose warnings would not come back as they are is not stored."""
        text = _chain_text(key, chain)
        try:
            again = parse_chain(text, key, segments)
        except BadEntryError:
            return
        if again[1] != chain[1] or any(a.pieces != b.pieces for a, b in zip(again[0], chain[0], strict=True)):
            return
        with contextlib.suppress(OSError):
            write_atomic(self._chain_file(key), text)


class PathCache(_ChainStore):
    """A directory of fitted paths (and of robots' speed profiles) with hit and miss counters.

    The caller chooses the directory (the compiler uses ``<outdir>/.ccr-cache/``); it is
    created on the first store.  ``dropped`` counts entries deleted because they were bad.
    """

    def __init__(self, directory: str | os.PathLike[str]) -> None:
        self.directory = FsPath(directory)
        self.hits = 0
        self.misses = 0
        self.dropped = 0

    def _file(self, key: str) -> FsPath:
        return self.directory / key[:2] / f"{key}.json"

    def load(self, key: str, accept: Callable[[CachedFit], bool] | None = None) -> CachedFit | None:
        """The entry for ``key``, or ``None`` (a miss) if absent, unreadable or bad.

        A bad entry (malformed, stale, or refused by ``accept``, the caller's check that the
        fit still does its job) is deleted so that the re-fit replaces it.
        """
        file = self._file(key)
        try:
            text = file.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            self.misses += 1
            return None
        try:
            fit = parse_entry(text, key)
            if accept is not None and not accept(fit):
                raise BadEntryError("refused by the caller's check")
        except BadEntryError:
            self.misses += 1
            self.dropped += 1
            # Another compile may have dropped or replaced it already: either is fine.
            with contextlib.suppress(OSError):
                file.unlink()
            return None
        self.hits += 1
        return fit

    def store(self, key: str, fit: CachedFit) -> None:
        """Write the entry for ``key`` atomically; a failure to write only loses the entry.

        A fit with a non-finite number is not stored (it would be dropped on reading anyway).
        """
        if not all(math.isfinite(v) for p in fit.pieces for v in (p.length, p.k_start, p.k_end)):
            return
        # repr-exact floats: JSON round-trips Python floats exactly.
        pieces = [[p.gear, p.length, p.k_start, p.k_end] for p in fit.pieces]
        notes = list(fit.notes)
        doc = {"v": ALGORITHM_VERSION, "pieces": pieces, "notes": notes, "sum": _digest(key, pieces, notes)}
        with contextlib.suppress(OSError):
            write_atomic(self._file(key), json.dumps(doc))

    def __repr__(self) -> str:
        return (
            f"PathCache({str(self.directory)!r}, hits={self.hits}, misses={self.misses}, "
            f"dropped={self.dropped}, chain_hits={self.chain_hits}, chain_misses={self.chain_misses})"
        )
