"""Running a CCRScript file in a fresh recording context and turning it into a :class:`Script`.

Whatever goes wrong inside the script becomes a :class:`ScriptError` naming the user's line:
CCR's own traceback never reaches the director.
"""

from __future__ import annotations

import builtins
import contextlib
import difflib
import io
import os
import sys
import threading
import tokenize
import types
from collections.abc import Iterator
from pathlib import Path

from ccr.diagnostics import CCRError, ScriptError, SrcLoc, error
from ccr.frontend.recorder import Recorder, recording
from ccr.frontend.srcloc import display_name, is_ccr_file, is_user_file, traceback_srcloc
from ccr.ir import Script

#: The largest script file (bytes): ten megabytes of show is far beyond any choreography.
MAX_SCRIPT_BYTES = 10_000_000


def run_script(path: str | os.PathLike[str]) -> Script:
    """Run the script file at ``path`` and return what it recorded."""
    file = Path(path)
    shown = display_name(str(file))
    if file.exists() and not file.is_file():
        raise ScriptError(f"{shown} is not a script file (a folder or a device); check the file name", None)
    try:
        if file.stat().st_size > MAX_SCRIPT_BYTES:
            raise ScriptError(
                f"{shown} has {file.stat().st_size:,} bytes; a script has at most {MAX_SCRIPT_BYTES:,} "
                "(is it the right file?)",
                None,
            )
        raw = file.read_bytes()
    except FileNotFoundError:
        raise ScriptError(f"no script at {shown}: check the file name", None) from None
    except OSError as exc:
        raise ScriptError(f"cannot read {shown}: {exc.strerror or exc}", None) from None
    return run_source(decode_source(raw, shown), str(file))


def decode_source(raw: bytes, shown: str) -> str:
    """The script's text, decoded as Python decodes a source file.

    UTF-8 by default, a UTF-8 byte-order mark or a ``# -*- coding: ... -*-`` cookie as PEP 263
    says, so every file ``python show.py`` accepts is accepted here too.
    """
    try:
        encoding, _ = tokenize.detect_encoding(io.BytesIO(raw).readline)
        return raw.decode(encoding)
    except SyntaxError as exc:  # an unknown coding cookie, or a BOM contradicting it
        raise ScriptError(f"cannot read {shown}: {exc.msg}", SrcLoc(shown, exc.lineno or 1)) from None
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise ScriptError(
            f"cannot read {shown}: the bytes at line {line} are not {exc.encoding} text; save the file as "
            "UTF-8 (or declare its encoding with a `# -*- coding: ... -*-` line)",
            SrcLoc(shown, line),
        ) from None


def run_source(source: str, filename: str = "<script>") -> Script:
    """Run CCRScript ``source`` as if it were the file ``filename``."""
    shown = display_name(filename)
    source = source.removeprefix("\ufeff")  # a byte-order mark that survived decoding elsewhere
    if not any(line.strip() and not line.strip().startswith("#") for line in source.splitlines()):
        raise ScriptError(
            "the script is empty; a show starts with `from ccr import *` and "
            "`scene(width=10, depth=5)`",
            SrcLoc(shown, 1),
        )
    try:
        code = compile(source, filename, "exec", dont_inherit=True)
    except SyntaxError as exc:
        raise ScriptError(
            f"Python syntax error: {exc.msg}", SrcLoc(shown, exc.lineno or 1)
        ) from None
    namespace: dict[str, object] = {"__name__": "__main__", "__file__": filename}
    script_dir = os.path.dirname(os.path.abspath(filename))
    cwd = os.getcwd()
    threads_before = set(threading.enumerate())
    with recording(shown) as rec, _thread_errors_to(rec, threads_before):
        # The script may import its own helper modules from its folder, as `python show.py` would.
        sys.path.insert(0, script_dir)
        try:
            _execute(code, namespace)
            _check_no_threads_left(threads_before, shown)
        finally:
            with contextlib.suppress(ValueError):
                sys.path.remove(script_dir)
            # A script's os.chdir must not move where CCR writes or how it names files.
            with contextlib.suppress(OSError):
                os.chdir(cwd)
        return rec.to_script()


def _execute(code: types.CodeType, namespace: dict[str, object]) -> None:
    """Run the script; whatever escapes it becomes a located :class:`CCRError`."""
    try:
        exec(code, namespace)
    except CCRError:
        raise
    except SystemExit as exc:
        raise ScriptError(
            f"the script stopped itself with exit({exc.code!r}); remove the exit() call",
            traceback_srcloc(exc.__traceback__),
        ) from None
    except RecursionError as exc:
        raise ScriptError(
            "the script recursed too deeply (a function calling itself without end?)",
            traceback_srcloc(exc.__traceback__),
        ) from None
    except Exception as exc:
        raise _script_exception(exc, namespace) from None
    except KeyboardInterrupt:
        raise  # Ctrl-C: the CLI stops with exit 130
    except BaseException as exc:  # raise BaseException(), GeneratorExit ...: still the script's
        raise ScriptError(
            f"{type(exc).__name__}: {exc}" if str(exc) else f"the script raised {type(exc).__name__}",
            traceback_srcloc(exc.__traceback__),
        ) from None


@contextlib.contextmanager
def _thread_errors_to(rec: Recorder, before: set[threading.Thread]) -> Iterator[None]:
    """An exception that ends a thread the script started fails the script at its line.

    Python would print it as a traceback and go on as if nothing happened.
    """
    previous = threading.excepthook

    def hook(args: threading.ExceptHookArgs) -> None:
        if args.thread in before or args.exc_value is None:
            previous(args)
            return
        exc = args.exc_value
        if isinstance(exc, ScriptError):
            if exc not in rec.foreign_calls:
                rec.foreign_calls.append(exc)
            return
        located = traceback_srcloc(exc.__traceback__)
        rec.foreign_calls.append(ScriptError(f"{type(exc).__name__} in a thread of the script: {exc}", located))

    threading.excepthook = hook
    try:
        yield
    finally:
        threading.excepthook = previous


def _check_no_threads_left(before: set[threading.Thread], shown: str) -> None:
    """A thread the script started and left running could still call instructions later."""
    left = [t for t in threading.enumerate() if t not in before and t.is_alive()]
    if left:
        raise ScriptError(
            f"the script ended with {len(left)} of its threads still running ({left[0].name}); "
            "join them before the script ends (and call instructions from the script itself)",
            SrcLoc(shown, 1),
        )


def _raised_in_ccr(tb: types.TracebackType | None) -> bool:
    """True when CCR's code ran below the user's innermost frame (even if a library raised)."""
    files: list[str] = []
    while tb is not None:
        files.append(tb.tb_frame.f_code.co_filename)
        tb = tb.tb_next
    below_user: list[str] = []
    for name in files:
        below_user = [] if is_user_file(name) else [*below_user, name]
    return any(is_ccr_file(name) for name in below_user)


def _script_exception(exc: Exception, namespace: dict[str, object]) -> CCRError:
    """A located diagnostic for an exception that escaped the user's script."""
    loc = traceback_srcloc(exc.__traceback__)
    raised_in_ccr = _raised_in_ccr(exc.__traceback__)
    if isinstance(exc, NameError) and not raised_in_ccr:
        name = getattr(exc, "name", None)
        if name:
            known = [n for n in namespace if not n.startswith("__")] + dir(builtins)
            close = difflib.get_close_matches(name, known, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            if "scene" not in namespace:
                hint += " (does the script start with `from ccr import *`?)"
            return ScriptError(f"unknown name {name!r}{hint}", loc)
    if raised_in_ccr:
        return CCRError(
            error(
                "internal-error",
                f"CCR failed while running this line ({type(exc).__name__}: {exc}); "
                "this is a bug in CCR, please report it with the script",
                loc,
            )
        )
    return ScriptError(f"{type(exc).__name__}: {exc}", loc)
