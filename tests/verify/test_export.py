"""UPPAAL and TChecker exports parse and have the structure of docs/verification.md."""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from ccr.compile import CompileResult, compile_file
from ccr.verify.tchecker import tchecker_text
from ccr.verify.timing import analyze_timing
from ccr.verify.uppaal import ta_model_of, uppaal_xml

HERE = Path(__file__).parent
GOLDEN = HERE / "golden"


@pytest.fixture(scope="module")
def cross() -> CompileResult:
    return compile_file(str(HERE / "scripts" / "cross.py"))


@pytest.fixture(scope="module")
def cross_sync() -> CompileResult:
    return compile_file(str(HERE / "scripts" / "cross_sync.py"))


def _parse_tchecker(text: str) -> dict[str, list[list[str]]]:
    """A small parser of TChecker declarations: kind -> list of ':'-split fields (no attrs)."""
    decls: dict[str, list[list[str]]] = {}
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        m = re.fullmatch(r"([a-z]+):([^{}]*)(\{([^{}]*)\})?", line)
        assert m, f"not a TChecker declaration: {line!r}"
        kind, body, _, attrs = m.groups()
        fields = body.split(":")
        if attrs is not None:
            fields.append(attrs)
        decls.setdefault(kind, []).append(fields)
    return decls


def _check_golden(name: str, text: str) -> None:
    path = GOLDEN / name
    if os.environ.get("CCR_UPDATE_GOLDEN"):
        path.write_text(text, encoding="utf-8")
    # A missing golden is a failure, never a silent pass: write it on purpose with CCR_UPDATE_GOLDEN=1.
    assert path.exists(), f"golden file {path} is missing; review the output and run with CCR_UPDATE_GOLDEN=1"
    assert text == path.read_text(encoding="utf-8")


def test_uppaal_structure(cross_sync: CompileResult, tmp_path: Path) -> None:
    rep = analyze_timing(cross_sync.plan, 0.05)
    out = tmp_path / "model.xml"
    out.write_text(uppaal_xml(ta_model_of(cross_sync.plan, 0.05, rep.conflicts)))
    text = out.read_text()
    assert "flat-1_2.dtd" in text
    root = ET.parse(out).getroot()
    assert root.tag == "nta"
    templates = root.findall("template")
    assert [t.findtext("name") for t in templates] == ["A", "B"]
    decl = root.findtext("declaration") or ""
    assert "clock T;" in decl and "broadcast chan go_0;" in decl and "arr_0" in decl
    for t in templates:
        assert "clock x;" in (t.findtext("declaration") or "")
        committed = [loc for loc in t.findall("location") if loc.find("committed") is not None]
        assert len(committed) == 2  # entry (arr++) and the decision of the barrier
        syncs = [lab.text or "" for lab in t.iter("label") if lab.get("kind") == "synchronisation"]
        assert sorted(syncs) == ["go_0!", "go_0?"]
        for lab in t.iter("label"):
            if lab.get("kind") == "invariant":
                assert re.fullmatch(r"x <= \d+", lab.text or "")
    formulas = [q.findtext("formula") for q in root.iter("query")]
    assert formulas[0] == "A[] (deadlock imply (A.Done && B.Done))"
    assert formulas[-1] == "sup{not (A.Done && B.Done)}: T"
    assert (root.findtext("system") or "").strip() == "system A, B;"
    _check_golden("cross_sync.xml", text)


def test_conflict_queries_and_labels(cross: CompileResult, tmp_path: Path) -> None:
    rep = analyze_timing(cross.plan, 0.05)
    assert len(rep.conflicts) == 1
    xml_path, tck_path = tmp_path / "m.xml", tmp_path / "m.tck"
    model = ta_model_of(cross.plan, 0.05, rep.conflicts)
    xml_path.write_text(uppaal_xml(model))
    tck_path.write_text(tchecker_text(model))
    formulas = [q.findtext("formula") or "" for q in ET.parse(xml_path).getroot().iter("query")]
    assert any(f.startswith("A[] not ((A.") and "A.x > 0 && B.x > 0" in f for f in formulas)
    decls = _parse_tchecker(tck_path.read_text())
    labels = [f[-1] for f in decls["location"] if "labels: conflict_0" in f[-1]]
    assert len(labels) == 1
    assert ["A@c_0", "B@c_0", "obs_0@c_0"] in decls["sync"]


def test_tchecker_structure(cross_sync: CompileResult, tmp_path: Path) -> None:
    out = tmp_path / "model.tck"
    out.write_text(tchecker_text(ta_model_of(cross_sync.plan, 0.05, ())))
    text = out.read_text()
    decls = _parse_tchecker(text)
    assert decls["system"] == [["ccr_show"]]
    assert [f[0] for f in decls["process"]] == ["A", "B"]
    assert ["1", "T"] in decls["clock"]
    assert ["1", "0", "2", "0", "arr_0"] in decls["int"]
    assert decls["sync"] == [["A@go_0", "B@go_0"]]
    declared = {f[0] for f in decls["event"]}
    procs = {f[0] for f in decls["process"]}
    locs = {(f[0], f[1]) for f in decls["location"]}
    for e in decls["edge"]:
        proc, src, dst, event = e[:4]
        assert proc in procs and (proc, src) in locs and (proc, dst) in locs
        assert event in declared
    initial = [f for f in decls["location"] if len(f) > 2 and f[2].startswith("initial:")]
    assert len(initial) == 2
    _check_golden("cross_sync.tck", text)
