"""Running a CCRScript file in a fresh recording context and turning it into a :class:`Script`.

Whatever goes wrong inside the script becomes a :class:`ScriptError` naming the user's line:
CCR's own traceback never reaches the director.
"""

from __future__ import annotations

import builtins
import contextlib
import difflib
import os
import sys
from pathlib import Path

from ccr.diagnostics import CCRError, ScriptError, SrcLoc, error
from ccr.frontend.recorder import recording
from ccr.frontend.srcloc import display_name, is_ccr_file, traceback_srcloc
from ccr.ir import Script


def run_script(path: str | os.PathLike[str]) -> Script:
    """Run the script file at ``path`` and return what it recorded."""
    file = Path(path)
    shown = display_name(str(file))
    try:
        source = file.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScriptError(f"no script at {shown}: check the file name", None) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScriptError(f"cannot read {shown}: {exc}", None) from None
    return run_source(source, str(file))


def run_source(source: str, filename: str = "<script>") -> Script:
    """Run CCRScript ``source`` as if it were the file ``filename``."""
    shown = display_name(filename)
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
    with recording(shown) as rec:
        # The script may import its own helper modules from its folder, as `python show.py` would.
        sys.path.insert(0, script_dir)
        try:
            exec(code, namespace)
        except ScriptError:
            raise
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
        finally:
            with contextlib.suppress(ValueError):
                sys.path.remove(script_dir)
        return rec.to_script()


def _script_exception(exc: Exception, namespace: dict[str, object]) -> CCRError:
    """A located diagnostic for an exception that escaped the user's script."""
    loc = traceback_srcloc(exc.__traceback__)
    tb = exc.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    raised_in_ccr = tb is not None and is_ccr_file(tb.tb_frame.f_code.co_filename)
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
