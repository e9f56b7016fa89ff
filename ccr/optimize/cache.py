"""An on-disk cache of fitted paths, so a recompile re-fits only the moves that changed.

A fit depends only on the move *relative to its start* (fitting commutes with rigid motions of
the stage), the path mode, the curvature limits of the robot type and the fitting algorithm.
The key hashes exactly those; the entry stores the pieces, which are frame-free (gear, length,
curvature), so a hit is re-anchored at whatever start pose the segment has now.

Entries are small JSON files, written atomically (temporary file + ``os.replace``) so that an
interrupted compile or two compiles at once never leave a torn entry; an unreadable entry is a
miss, never an error.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path as FsPath

from ccr.ir import PathPiece


def _source_fingerprint() -> str:
    """A digest of the code that computes fits.

    Part of every key, so that an upgraded or edited CCR never serves a fit made by other code:
    bumping a constant by hand is too easy to forget (a stale cache once served fallback paths
    that the new fitter no longer produced).
    """
    here = FsPath(__file__).resolve().parent
    digest = hashlib.sha256()
    for name in ("cc_fit.py", "steering.py", "paths.py", "path.py", "cache.py"):
        try:
            digest.update((here / name).read_bytes())
        except OSError:
            digest.update(name.encode())
    return digest.hexdigest()[:16]


#: Bump when anything that changes a fit's result changes (formulation, tolerances, limits);
#: the source fingerprint covers edits of the fitting code itself.
ALGORITHM_VERSION = "cc-fit-1+" + _source_fingerprint()


@dataclass(frozen=True, slots=True)
class CachedFit:
    """What a fit produced: the pieces (frame-free) and any notes (fallback warnings)."""

    pieces: tuple[PathPiece, ...]
    notes: tuple[str, ...] = ()


def fit_key(
    mode: str,
    relative: tuple[float, float, float],
    k_max: float,
    sigma_max: float,
) -> str:
    """The cache key of a fit: a hex digest of everything that determines it.

    ``relative`` is the target in the start frame (ahead m, left m, yaw rad); it is rounded to
    1e-9 so that the rounding noise of re-expressing one move at another place does not split
    entries.
    """
    doc = {
        "v": ALGORITHM_VERSION,
        "mode": mode,
        "rel": [round(v, 9) + 0.0 for v in relative],  # + 0.0 folds -0.0 into 0.0
        "k_max": repr(float(k_max)),
        "sigma_max": repr(float(sigma_max)),
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


class PathCache:
    """A directory of fitted paths with hit and miss counters.

    The caller chooses the directory (the compiler uses ``<outdir>/.ccr-cache/``); it is
    created on the first store.
    """

    def __init__(self, directory: str | os.PathLike[str]) -> None:
        self.directory = FsPath(directory)
        self.hits = 0
        self.misses = 0

    def _file(self, key: str) -> FsPath:
        return self.directory / key[:2] / f"{key}.json"

    def load(self, key: str) -> CachedFit | None:
        """The entry for ``key``, or ``None`` (counted as a miss) if absent or unreadable."""
        try:
            doc = json.loads(self._file(key).read_text(encoding="utf-8"))
            if doc.get("v") != ALGORITHM_VERSION:
                raise ValueError("stale entry")
            pieces = tuple(
                PathPiece(1 if int(g) == 1 else -1, float(ln), float(k0), float(k1))
                for g, ln, k0, k1 in doc["pieces"]
            )
            notes = tuple(str(n) for n in doc.get("notes", ()))
        except (OSError, ValueError, KeyError, TypeError):
            self.misses += 1
            return None
        if not pieces:
            self.misses += 1
            return None
        self.hits += 1
        return CachedFit(pieces, notes)

    def store(self, key: str, fit: CachedFit) -> None:
        """Write the entry for ``key`` atomically; a failure to write only loses the entry."""
        doc = {
            "v": ALGORITHM_VERSION,
            # repr-exact floats: JSON round-trips Python floats exactly.
            "pieces": [[p.gear, p.length, p.k_start, p.k_end] for p in fit.pieces],
            "notes": list(fit.notes),
        }
        target = self._file(key)
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=".tmp-", suffix=".json")
            try:
                with os.fdopen(fd, "w", encoding="utf-8") as fh:
                    json.dump(doc, fh)
                os.replace(tmp, target)
            except BaseException:
                os.unlink(tmp)
                raise
        except OSError:
            return

    def __repr__(self) -> str:
        return f"PathCache({str(self.directory)!r}, hits={self.hits}, misses={self.misses})"
