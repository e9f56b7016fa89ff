"""Writing output files so that a reader never sees a torn one.

The new text goes to a temporary file beside the target (``.NAME.PID.RANDOM.tmp``) that then
replaces it in one ``os.replace``.  The temporary name carries the writer's process id, so a later
write can tell the leftovers of a killed writer (their process is gone) from a write still under
way in another process, and removes them.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import stat
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

if TYPE_CHECKING:
    from hashlib import _Hash as Hash

#: A temporary file whose name carries no process id is treated as abandoned after this long (s).
STALE_AFTER = 600.0


def write_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path``: readers see the old file or the whole new one, never a part."""
    write_atomic_bytes(path, text.encode("utf-8"))


def write_atomic_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` (binary formats such as MCAP), atomically like :func:`write_atomic`.

    The file gets the permissions a plain ``open(path, "w")`` would give it: an existing file's
    mode is kept (a script annotated in place stays executable), a new one gets ``0o666`` less the
    umask (``mkstemp`` alone would make it 0600).
    """
    _write_atomic(path, lambda handle: handle.write(data))


def write_atomic_chunks(path: str | os.PathLike[str], chunks: Iterable[str]) -> None:
    """Write the text ``chunks`` join to, one after another, atomically like :func:`write_atomic`.

    A large document (a plan.json of hundreds of megabytes) never exists as one string; if
    producing a chunk fails, the temporary file is removed and ``path`` is left as it was.
    """
    _write_atomic(path, lambda handle: write_chunks_into(handle, chunks))


#: Bytes gathered before :func:`write_atomic_chunks` writes them.
_WRITE_SIZE = 1 << 20


def _write_atomic(path: str | os.PathLike[str], write: Callable[[BinaryIO], object]) -> None:
    with pending_file(path) as pending:
        with open(pending.temporary, "wb") as handle:
            write(handle)
        pending.commit()


@dataclass(frozen=True)
class PendingFile:
    """An output being written: ``temporary`` takes the text, :meth:`commit` puts it at ``target``."""

    target: Path
    temporary: Path

    def commit(self) -> None:
        """Replace ``target`` with the temporary file in one step (readers see one or the other)."""
        os.replace(self.temporary, self.target)


@contextlib.contextmanager
def pending_file(path: str | os.PathLike[str]) -> Iterator[PendingFile]:
    """A temporary file beside ``path``, already with the final file's permissions, for the block
    (or a process the block starts) to fill; the block ends with :meth:`PendingFile.commit`, and
    however else it is left (an exception, Ctrl-C, no commit) the temporary file is removed.

    ``ccr compile`` lets its worker process write the plan here, so hundreds of megabytes of
    plan text are neither held nor sent between processes; the temporary name carries this
    process's id, so other writers leave it alone while this process lives.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(target)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.{os.getpid()}.", suffix=".tmp")
    temporary = Path(tmp)
    try:
        os.fchmod(fd, _mode_for(target))
        os.close(fd)
        yield PendingFile(target, temporary)
    finally:
        if os.path.lexists(temporary):
            with contextlib.suppress(FileNotFoundError):
                os.unlink(temporary)


def write_chunks_into(handle: BinaryIO, chunks: Iterable[str], digest: Hash | None = None) -> int:
    """Write the text ``chunks`` to ``handle`` as UTF-8, gathered into writes of about a megabyte
    (fewer system calls); returns the number of bytes written.  ``digest`` (a :mod:`hashlib`
    object), if given, is fed the same bytes, so a caller gets the file's hash without reading
    it back."""
    pending: list[bytes] = []
    size = total = 0
    for chunk in chunks:
        data = chunk.encode("utf-8")
        pending.append(data)
        size += len(data)
        if size >= _WRITE_SIZE:
            _write_block(handle, b"".join(pending), digest)
            total += size
            pending, size = [], 0
    _write_block(handle, b"".join(pending), digest)
    return total + size


def _write_block(handle: BinaryIO, block: bytes, digest: Hash | None) -> None:
    handle.write(block)
    if digest is not None:
        digest.update(block)


def copy_if_digest(source: str | os.PathLike[str], handle: BinaryIO, size: int, sha256: str) -> bool:
    """Copy the file ``source`` into ``handle`` if it has exactly ``size`` bytes whose SHA-256 is
    ``sha256`` (hex), and say whether it did.

    The hash is taken of the very bytes copied, in one pass, so a file edited, truncated or
    replaced at any moment is never passed on as the one recorded.  When it returns ``False``,
    ``handle`` holds a partial copy: the caller truncates it or writes it anew.
    """
    digest = hashlib.sha256()
    copied = 0
    try:
        with open(source, "rb") as src:
            if os.fstat(src.fileno()).st_size != size:
                return False
            while block := src.read(_WRITE_SIZE):
                copied += len(block)
                if copied > size:
                    return False
                digest.update(block)
                handle.write(block)
    except OSError:
        return False
    return copied == size and digest.hexdigest() == sha256


def _mode_for(target: Path) -> int:
    try:
        return stat.S_IMODE(target.stat().st_mode)
    except OSError:
        return 0o666 & ~current_umask()


def current_umask() -> int:
    """The process's umask (read without changing it where Linux allows)."""
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text(encoding="ascii").splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)  # no /proc: the classic read-by-setting, restored at once
    os.umask(mask)
    return mask


def remove_stale_temporaries(target: Path, now: float | None = None) -> None:
    """Delete ``.NAME.*.tmp`` files beside ``target`` left by writers that were killed mid-write.

    A name with a process id is abandoned when that process is gone; an older name without one
    when it is older than :data:`STALE_AFTER`.
    """
    prefix = f".{target.name}."
    oldest = (time.time() if now is None else now) - STALE_AFTER
    try:
        candidates = [p for p in target.parent.iterdir() if p.name.startswith(prefix) and p.name.endswith(".tmp")]
    except OSError:
        return
    for candidate in candidates:
        with contextlib.suppress(OSError):
            if _abandoned(candidate, candidate.name[len(prefix) :], oldest):
                candidate.unlink()


def _abandoned(candidate: Path, rest: str, oldest: float) -> bool:
    """``rest`` is ``PID.RANDOM.tmp`` (or an older writer's ``RANDOM.tmp``)."""
    pid_text = rest.split(".", 1)[0]
    if pid_text.isdigit():
        return not _process_alive(int(pid_text))
    return candidate.stat().st_mtime < oldest


def _process_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True  # someone else's process (or a pid we cannot ask about): leave its file alone
    return True
