"""The MCAP file: schema-valid messages, poses that read back as plan.json's samples, indexes."""

from __future__ import annotations

import copy
import io
import json
import math
from collections import defaultdict
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from ccr.compile import CompileResult
from ccr.diagnostics import Diagnostic
from ccr.targets.mcap import ShowInputError, mcap_bytes, show_from_document, show_of, with_executed
from ccr.targets.mcap.messages import heading_of
from ccr.targets.mcap.writer import SCHEMA_FILES, schema_text
from ccr.verify import verify
from tests.targets.mcap.conftest import find_shared_schemas

# A dev dependency without type stubs, imported the way the plan-schema tests do.
jsonschema: Any = pytest.importorskip("jsonschema")

CCR_SCHEMAS = Path(__file__).resolve().parents[3] / "ccr" / "schemas"

Read = dict[str, list[tuple[int, dict[str, Any]]]]


@cache
def validator(schema_name: str) -> Any:
    """A validator for ``schema_name`` from the shared Foxglove copy (CCR's own for ccr.*)."""
    if schema_name.startswith("foxglove."):
        shared = find_shared_schemas()
        folder = shared if shared is not None else CCR_SCHEMAS / "foxglove"
        schema = json.loads((folder / f"{schema_name.removeprefix('foxglove.')}.json").read_text())
    else:
        schema = json.loads((CCR_SCHEMAS / SCHEMA_FILES[schema_name]).read_text())
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)
    return cls(schema)


def read_back(data: bytes) -> tuple[Read, dict[str, str]]:
    """Messages per topic (log time, decoded JSON) and each topic's schema name, via mcap's reader."""
    per_topic: Read = defaultdict(list)
    schemas: dict[str, str] = {}
    for schema, channel, message in make_reader(io.BytesIO(data)).iter_messages():
        assert schema is not None
        assert channel.message_encoding == "json"
        assert schema.encoding == "jsonschema"
        assert message.log_time == message.publish_time
        schemas[channel.topic] = schema.name
        per_topic[channel.topic].append((message.log_time, json.loads(message.data)))
    return per_topic, schemas


def synthetic_run(plan_doc: dict[str, Any], lag: float = 0.13, offset: float = 0.01) -> dict[str, Any]:
    """An executed.json as a recorder would write it: each robot a little late and off to the side,
    sampled on its own grid (not the plan's)."""
    robots = []
    for r in plan_doc["robots"]:
        s = {k: np.asarray(v) for k, v in r["samples"].items()}
        t = np.arange(0.0, plan_doc["duration"] + lag, 0.033)
        moved = {k: np.interp(t - lag, s["t"], s[k]) for k in s if k != "t"}
        moved["x"] = moved["x"] + offset
        robots.append({"name": r["name"], "samples": {"t": t.tolist(), **{k: v.tolist() for k, v in moved.items()}}})
    return {"format": "ccr-executed", "version": 1, "robots": robots}


@pytest.fixture(scope="module")
def exported(compiled: CompileResult, plan_doc: dict[str, Any]) -> tuple[Read, dict[str, str]]:
    show = show_of(compiled.plan, executed=synthetic_run(plan_doc))
    return read_back(mcap_bytes(show))


def test_every_message_validates_against_its_schema(exported: tuple[Read, dict[str, str]]) -> None:
    per_topic, schemas = exported
    assert set(schemas.values()) == set(SCHEMA_FILES)
    count = 0
    for topic, messages in per_topic.items():
        check = validator(schemas[topic])
        for _, doc in messages:
            check.validate(doc)
            count += 1
    assert count > 1000


def test_plan_poses_and_states_read_back_as_plan_json_samples(
    exported: tuple[Read, dict[str, str]], plan_doc: dict[str, Any]
) -> None:
    per_topic, schemas = exported
    for robot in plan_doc["robots"]:
        s = robot["samples"]
        poses = per_topic[f"/plan/{robot['name']}/pose"]
        states = per_topic[f"/plan/{robot['name']}/state"]
        assert schemas[f"/plan/{robot['name']}/pose"] == "foxglove.PoseInFrame"
        assert [ns for ns, _ in poses] == [round(t * 1e9) for t in s["t"]]
        assert [p["pose"]["position"]["x"] for _, p in poses] == s["x"]
        assert [p["pose"]["position"]["y"] for _, p in poses] == s["y"]
        headings = np.array([heading_of(p["pose"]["orientation"]) for _, p in poses])
        gap = (headings - np.array(s["heading"]) + 180.0) % 360.0 - 180.0
        assert np.max(np.abs(gap)) < 1e-6
        for field in ("x", "y", "heading", "v", "omega", "wheel_left", "wheel_right"):
            assert [st_[field] for _, st_ in states] == s[field], field


def test_transforms_put_each_robot_where_its_pose_is(exported: tuple[Read, dict[str, str]]) -> None:
    per_topic, _ = exported
    for ns, tf in per_topic["/tf"][::97]:
        for transform in tf["transforms"]:
            assert transform["parent_frame_id"] == "stage"
            ((_, pose),) = [p for p in per_topic[f"/plan/{transform['child_frame_id']}/pose"] if p[0] == ns]
            assert transform["translation"]["x"] == pose["pose"]["position"]["x"]
            assert transform["rotation"] == pose["pose"]["orientation"]
            stamp = transform["timestamp"]
            assert stamp["sec"] * 10**9 + stamp["nsec"] == ns


def test_robot_entities_have_transforms_at_their_timestamp(exported: tuple[Read, dict[str, str]]) -> None:
    """Foxglove draws an entity only if its frame has a transform at or before the entity's stamp."""
    per_topic, _ = exported
    first_tf: dict[str, int] = {}
    for topic in ("/tf", "/executed/tf"):
        for ns, tf in per_topic[topic]:
            for transform in tf["transforms"]:
                first_tf.setdefault(transform["child_frame_id"], ns)
    for topic in ("/scene/robots", "/executed/scene/robots"):
        for ns, update in per_topic[topic]:
            for entity in update["entities"]:
                assert entity["frame_locked"]
                assert first_tf[entity["frame_id"]] <= ns


def test_executed_run_is_written_as_extra_topics(
    exported: tuple[Read, dict[str, str]], plan_doc: dict[str, Any]
) -> None:
    per_topic, _ = exported
    run = synthetic_run(plan_doc)
    for robot in run["robots"]:
        s = robot["samples"]
        poses = per_topic[f"/executed/{robot['name']}/pose"]
        assert [ns for ns, _ in poses] == [round(t * 1e9) for t in s["t"]]
        assert [p["pose"]["position"]["x"] for _, p in poses] == [round(x, 6) for x in s["x"]]
        states = per_topic[f"/executed/{robot['name']}/state"]
        assert [st_["wheel_left"] for _, st_ in states] == [round(w, 6) for w in s["wheel_left"]]
    frames = {t["child_frame_id"] for _, tf in per_topic["/executed/tf"] for t in tf["transforms"]}
    assert frames == {f"{r['name']}/executed" for r in run["robots"]}


def test_barriers_and_segments_are_logged_with_their_script_lines(exported: tuple[Read, dict[str, str]]) -> None:
    per_topic, _ = exported
    logs = [doc for _, doc in per_topic["/log"]]
    (release,) = [log for log in logs if log["name"] == "ccr.synchronize"]
    assert release["file"] == "show.py" and release["line"] == 12 and release["level"] == 2
    assert "released at" in release["message"]
    starts = [log for log in logs if log["name"].startswith("ccr.segment.")]
    assert sorted(log["line"] for log in starts) == [10, 11, 13, 14]
    times = [ns for ns, _ in per_topic["/log"]]
    assert times == sorted(times)


def test_file_is_chunked_indexed_and_byte_stable(compiled: CompileResult, plan_doc: dict[str, Any]) -> None:
    show = show_from_document(plan_doc, compiled.plan.diagnostics)
    data = mcap_bytes(show)
    assert data == mcap_bytes(show_from_document(plan_doc, compiled.plan.diagnostics))
    summary = make_reader(io.BytesIO(data)).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.chunk_indexes
    assert all(ci.message_index_length > 0 for ci in summary.chunk_indexes)
    topics = [c.topic for c in summary.channels.values()]
    assert len(topics) == len(set(topics))
    assert summary.statistics.message_start_time == 0
    assert summary.statistics.message_end_time == round(plan_doc["robots"][0]["samples"]["t"][-1] * 1e9)


def test_start_instant_shifts_every_time(plan_doc: dict[str, Any]) -> None:
    start = 1_797_000_000 * 10**9
    per_topic, _ = read_back(mcap_bytes(show_from_document(plan_doc), start_ns=start))
    ns, pose = per_topic["/plan/Nille/pose"][1]
    assert ns == start + round(plan_doc["dt"] * 1e9)
    assert pose["timestamp"] == {"sec": ns // 10**9, "nsec": ns % 10**9}


def test_vendored_schemas_are_foxglove_s_own() -> None:
    shared = find_shared_schemas()
    if shared is None:
        pytest.skip("no shared/foxglove-jsonschema beside this checkout")
    for name, file in SCHEMA_FILES.items():
        if name.startswith("foxglove."):
            assert schema_text(name) == (shared / Path(file).name).read_bytes(), name


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (lambda run: run["robots"][0].update(name="Nobody"), "not in the plan"),
        (lambda run: run["robots"][0]["samples"].pop("wheel_left"), "no samples wheel_left"),
        (lambda run: run["robots"][0]["samples"]["x"].pop(), "as long as samples.t"),
        (lambda run: run["robots"][0]["samples"]["t"].reverse(), "must start at or after 0 and increase"),
        (lambda run: run.pop("robots"), "expected"),
        (lambda run: run["robots"].append(run["robots"][0]), "appears twice"),
    ],
)
def test_bad_recordings_are_named_not_crashed(plan_doc: dict[str, Any], change: Any, words: str) -> None:
    run = synthetic_run(plan_doc)
    change(run)
    with pytest.raises(ShowInputError, match=words) as info:
        with_executed(show_from_document(plan_doc), run, "run.json")
    assert str(info.value).startswith("run.json")


def test_not_a_plan_is_named() -> None:
    with pytest.raises(ShowInputError, match=r"x\.json: not a CCR plan"):
        show_from_document({"format": "something"}, origin="x.json")


def short_plan(plan_doc: dict[str, Any]) -> dict[str, Any]:
    """The plan cut to its first two samples: the property below is about the recording."""
    doc = copy.deepcopy(plan_doc)
    doc["duration"] = plan_doc["dt"]
    for robot in doc["robots"]:
        robot["samples"] = {k: v[:2] for k, v in robot["samples"].items()}
    return doc


@settings(max_examples=40)
@given(
    st.lists(
        st.tuples(
            st.floats(-50, 50, allow_nan=False),
            st.floats(-50, 50, allow_nan=False),
            st.floats(0, 360, allow_nan=False, exclude_max=True),
        ),
        min_size=1,
        max_size=30,
    ),
    st.integers(0, 2**62),
)
def test_any_recorded_pose_reads_back(
    plan_doc: dict[str, Any], poses: list[tuple[float, float, float]], start: int
) -> None:
    n = len(poses)
    xs, ys, hs = (list(col) for col in zip(*poses, strict=True))
    samples = {"t": [0.5 * i for i in range(n)], "x": xs, "y": ys, "heading": hs}
    samples |= {k: [0.0] * n for k in ("v", "omega", "wheel_left", "wheel_right")}
    run = {"robots": [{"name": "Frederik", "samples": samples}]}
    per_topic, _ = read_back(mcap_bytes(with_executed(show_from_document(short_plan(plan_doc)), run), start_ns=start))
    got = per_topic["/executed/Frederik/pose"]
    assert [ns - start for ns, _ in got] == [round(t * 1e9) for t in samples["t"]]
    for (_, p), (x, y, h) in zip(got, poses, strict=True):
        assert p["pose"]["position"]["x"] == pytest.approx(x, abs=1e-6)
        assert p["pose"]["position"]["y"] == pytest.approx(y, abs=1e-6)
        assert math.isclose((heading_of(p["pose"]["orientation"]) - h + 180) % 360 - 180, 0, abs_tol=1e-6)


def test_names_that_differ_in_punctuation_get_distinct_topics(plan_doc: dict[str, Any]) -> None:
    doc = short_plan(plan_doc)
    doc["robots"][0]["name"], doc["robots"][1]["name"] = "Anna B.", "Anna-B"
    per_topic, _ = read_back(mcap_bytes(show_from_document(doc)))
    assert {"/plan/Anna_B/pose", "/plan/Anna_B_2/pose"} <= set(per_topic)
    labels = {e["texts"][0]["text"] for e in per_topic["/scene/robots"][0][1]["entities"]}
    assert labels == {"Anna B.", "Anna-B"}


def test_every_diagnostic_is_logged_at_its_time_with_its_line(compiled: CompileResult) -> None:
    found = verify(compiled.plan).diagnostics
    assert any(d.code == "forbidden-area" for d in found)
    timeless = Diagnostic("warning", "limit", "a finding with neither time nor place")
    per_topic, _ = read_back(mcap_bytes(show_of(compiled.plan, [*found, timeless])))
    logs = per_topic["/log"]
    for d in found:
        ((ns, log),) = [(ns, log) for ns, log in logs if log["message"] == d.message]
        assert ns == round((d.t_start or 0.0) * 1e9)
        assert (log["file"], log["line"], log["name"]) == (d.src[0].file, d.src[0].line, f"ccr.{d.code}")
        assert log["level"] == (4 if d.severity == "error" else 3)
    ((ns, log),) = [(ns, log) for ns, log in logs if log["message"] == timeless.message]
    assert (ns, log["file"], log["line"]) == (0, "", 0)
