"""UPPAAL and TChecker exports parse and have the structure of docs/verification.md.

The exporters' text is checked against goldens, and the command line's ``--uppaal`` / ``--tchecker``
(through ``ccr compile --verify`` and ``ccr verify plan.json``) against what ``verify`` returns.
"""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from ccr.cli import main
from ccr.compile import CompileResult, compile_file
from ccr.schedule import load_plan
from ccr.verify import Report, verify
from ccr.verify.tchecker import tchecker_text
from ccr.verify.timing import analyze_timing, build_network
from ccr.verify.uppaal import build_ta_model, uppaal_xml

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
    out.write_text(uppaal_xml(build_ta_model(rep.network, rep.conflicts)))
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
    model = build_ta_model(rep.network, rep.conflicts)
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
    out.write_text(tchecker_text(build_ta_model(build_network(cross_sync.plan, 0.05)[0], ())))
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


def test_a_missing_golden_fails(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without CCR_UPDATE_GOLDEN, a golden file that is not there is a failure, and none is written."""
    monkeypatch.delenv("CCR_UPDATE_GOLDEN", raising=False)
    with pytest.raises(AssertionError, match="missing"):
        _check_golden("no-such-show.xml", "<nta/>")
    assert not (GOLDEN / "no-such-show.xml").exists()


def _check_models(xml_path: Path, tck_path: Path, expected: Report, conflicts: int) -> None:
    """The written files parse, are what ``verify`` returned, and carry one query per conflict."""
    assert expected.uppaal_xml is not None and expected.tchecker_text is not None
    xml, tck = xml_path.read_text(encoding="utf-8"), tck_path.read_text(encoding="utf-8")
    assert xml == expected.uppaal_xml
    assert tck == expected.tchecker_text
    root = ET.fromstring(xml)
    assert root.tag == "nta" and [t.findtext("name") for t in root.findall("template")] == ["A", "B"]
    formulas = [q.findtext("formula") or "" for q in root.iter("query")]
    assert sum(f.startswith("A[] not ((A.") for f in formulas) == conflicts
    decls = _parse_tchecker(tck)
    # The robots, then one observer process per conflict.
    assert [f[0] for f in decls["process"]] == ["A", "B", *(f"obs_{k}" for k in range(conflicts))]
    assert sum("labels: conflict_" in f[-1] for f in decls["location"]) == conflicts


def test_cli_writes_the_models_of_compile_verify_and_of_verify_plan_json(tmp_path: Path) -> None:
    """``--uppaal`` / ``--tchecker`` through both commands: the same models ``verify`` returns."""
    out = tmp_path / "out"
    script = str(HERE / "scripts" / "cross.py")
    models = ["--uppaal", str(tmp_path / "c.xml"), "--tchecker", str(tmp_path / "c.tck")]
    assert main(["compile", script, "--out", str(out), "--verify", "--no-cache", "-q", *models]) == 1
    compiled = verify(compile_file(script).plan, export_models=True)
    _check_models(tmp_path / "c.xml", tmp_path / "c.tck", compiled, conflicts=1)

    models = ["--uppaal", str(tmp_path / "v.xml"), "--tchecker", str(tmp_path / "v.tck")]
    assert main(["verify", str(out / "plan.json"), "-q", *models]) == 1
    loaded = verify(load_plan(out / "plan.json"), export_models=True)
    _check_models(tmp_path / "v.xml", tmp_path / "v.tck", loaded, conflicts=1)
    # The plan file carries exact motions: its model is the compiled show's model.
    assert (tmp_path / "v.xml").read_text() == (tmp_path / "c.xml").read_text()
    assert (tmp_path / "v.tck").read_text() == (tmp_path / "c.tck").read_text()


def test_cli_exports_honour_the_drift_flag(tmp_path: Path) -> None:
    """At 1 % the crossing's gap stays open: no conflict query, and the model says so."""
    out = tmp_path / "out"
    script = str(HERE / "scripts" / "cross.py")
    assert main(["compile", script, "--out", str(out), "-q"]) == 0
    models = ["--uppaal", str(tmp_path / "v.xml"), "--tchecker", str(tmp_path / "v.tck")]
    assert main(["verify", str(out / "plan.json"), "-q", "--drift", "0.01", *models]) == 0
    loaded = verify(load_plan(out / "plan.json"), drift=0.01, export_models=True)
    _check_models(tmp_path / "v.xml", tmp_path / "v.tck", loaded, conflicts=0)


def test_models_need_verify(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``ccr compile --uppaal`` without ``--verify`` is a command-line error, and writes nothing."""
    xml = tmp_path / "m.xml"
    code = main(["compile", str(HERE / "scripts" / "cross.py"), "--out", str(tmp_path / "out"), "--uppaal", str(xml)])
    assert code == 2 and not xml.exists()
    assert "--verify" in capsys.readouterr().err
