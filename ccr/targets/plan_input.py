"""The one way a target reads its input: a show script (compiled here) or a ``plan.json``.

Targets work on the plan *document* (``plan.json``'s contract, ``docs/plan-format.md``), so a plan
written by an earlier run, or by another tool, plays exactly like a freshly compiled script.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from ccr.diagnostics import CCRError, Diagnostic

PLAN_FORMAT = "ccr-plan"
PLAN_VERSIONS = (1,)


def plan_document(path: str | os.PathLike[str], cache_dir: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """The plan of ``path`` as a ``plan.json`` document: compiled if it is a script, read if ``.json``.

    Raises :class:`CCRError` with a diagnostic naming the file when it cannot be used.
    """
    source = Path(path)
    if not source.exists():
        raise CCRError([_bad(source, f"{source} does not exist; give a show script or a plan.json")])
    if source.suffix == ".json":
        try:
            doc = json.loads(source.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise CCRError([_bad(source, f"{source} is not a readable plan.json ({exc})")]) from None
        if not isinstance(doc, dict) or doc.get("format") != PLAN_FORMAT:
            raise CCRError([_bad(source, f"{source} is not a CCR plan (no \"format\": \"{PLAN_FORMAT}\")")])
        if doc.get("version") not in PLAN_VERSIONS:
            raise CCRError([
                _bad(source, f"{source} has plan version {doc.get('version')!r}; this CCR reads version 1: "
                     "compile the script again")
            ])
        return doc
    from ccr.compile import compile_file

    return compile_file(source, cache_dir=cache_dir).plan.to_json()


def _bad(source: Path, message: str) -> Diagnostic:
    # The message names the file; there is no script line to point at.
    return Diagnostic(severity="error", code="script-error", message=message)
