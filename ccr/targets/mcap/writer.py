"""Writing a :class:`Show` as an MCAP file that Foxglove opens with nothing to set up.

Layout of the file (see ``docs/mcap.md``): one channel per topic, JSON messages under Foxglove's
well-known schema names (the schema text is Foxglove's published JSON Schema, shipped in
``ccr/schemas/foxglove/``), zstd-compressed chunks with chunk and message indexes so readers
seek, and log times on the show clock: ``start_ns + t * 1e9`` for show time ``t``. The default
start instant is 0 (the Unix epoch), so the log clock reads the show clock directly.

Topics (``NAME`` is the robot's name, made topic-safe):

- ``/tf`` (``foxglove.FrameTransforms``): stage -> ``NAME`` at every plan sample;
- ``/scene/stage`` (``foxglove.SceneUpdate``): outline, grid, forbidden areas, reference
  points, planned paths; once, at 0;
- ``/scene/robots`` (``foxglove.SceneUpdate``): each robot's box, arrow and name, frame-locked;
  at 0 and every second (so a player that only looks back a little still finds them);
- ``/plan/NAME/pose`` (``foxglove.PoseInFrame``) and ``/plan/NAME/state`` (``ccr.RobotState``:
  speed, angular rate, wheel speeds, commanded);
- ``/log`` (``foxglove.Log``): diagnostics, barrier releases, segment starts, with script lines;
- for a recording, the same under ``/executed/...``: ``/executed/tf`` (stage -> ``NAME/executed``),
  ``/executed/scene/robots``, ``/executed/NAME/pose``, ``/executed/NAME/state`` (measured).
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Iterator
from dataclasses import dataclass
from importlib import resources
from typing import Any

from mcap.writer import CompressionType, IndexType, Writer

from ccr.fileio import write_atomic_bytes
from ccr.targets.mcap import messages as msg
from ccr.targets.mcap.show import RobotLook, Show, Track

#: A fixed library string: the same show always gives the same bytes (golden files, diffs).
LIBRARY = "ccr export mcap 1"
#: Robots' scene entities are re-sent this often (s).
ROBOTS_REPUBLISH = 1.0

#: Schema name -> the file of its JSON Schema under ``ccr/schemas``.
SCHEMA_FILES = {
    "foxglove.FrameTransforms": "foxglove/FrameTransforms.json",
    "foxglove.SceneUpdate": "foxglove/SceneUpdate.json",
    "foxglove.PoseInFrame": "foxglove/PoseInFrame.json",
    "foxglove.Log": "foxglove/Log.json",
    "ccr.RobotState": "ccr.RobotState.json",
}


def schema_text(name: str) -> bytes:
    """The JSON Schema that the file embeds for schema ``name``."""
    return (resources.files("ccr") / "schemas" / SCHEMA_FILES[name]).read_bytes()


@dataclass(frozen=True)
class Message:
    """One message before writing: its topic, schema, show time (ns from start) and content."""

    topic: str
    schema: str
    ns: int
    data: dict[str, Any]


def show_messages(show: Show, start_ns: int = 0) -> list[Message]:
    """Every message of the show, in log-time order (ties in a fixed topic order)."""
    out: list[Message] = []
    looks = {look.name: look for look in show.robots}
    out.append(Message("/scene/stage", "foxglove.SceneUpdate", start_ns, msg.stage_update(start_ns, show)))
    out.extend(_robot_scene(show, start_ns, "/scene/robots", list(show.robots), executed=False, t0=0.0))
    out.extend(_tracks(show.planned, looks, start_ns, prefix="/plan", tf_topic="/tf", executed=False))
    if show.executed:
        run_looks = [looks[t.robot] for t in show.executed]
        t0 = min(float(t.t[0]) for t in show.executed)
        out.extend(_robot_scene(show, start_ns, "/executed/scene/robots", run_looks, executed=True, t0=t0))
        out.extend(_tracks(show.executed, looks, start_ns, prefix="/executed", tf_topic="/executed/tf", executed=True))
    out.extend(
        Message("/log", "foxglove.Log", ns, msg.log(ns, entry))
        for entry in show.logs
        for ns in (start_ns + _ns(entry.t),)
    )
    order = {topic: i for i, topic in enumerate(dict.fromkeys(m.topic for m in out))}
    out.sort(key=lambda m: (m.ns, order[m.topic]))
    return out


def show_metadata(show: Show, start_ns: int) -> dict[str, str]:
    """The file's ``ccr.show`` metadata record: what it shows and how to read its clock."""
    return {
        "source": show.source,
        "duration_s": f"{show.duration:.6f}",
        "start_ns": str(start_ns),
        "clock": "log_time = start_ns + show time * 1e9 (ns); message timestamps are the same",
        "recording": "yes" if show.executed else "no",
    }


def mcap_bytes(show: Show, start_ns: int = 0) -> bytes:
    """The MCAP file of ``show`` as bytes (chunked, zstd, chunk and message indexes)."""
    buffer = io.BytesIO()
    writer = Writer(
        buffer,
        compression=CompressionType.ZSTD,
        index_types=IndexType.CHUNK | IndexType.MESSAGE | IndexType.METADATA,
    )
    writer.start(profile="", library=LIBRARY)
    writer.add_metadata("ccr.show", show_metadata(show, start_ns))
    schema_ids: dict[str, int] = {}
    channel_ids: dict[str, int] = {}
    sequence: dict[str, int] = {}
    for m in show_messages(show, start_ns):
        if m.schema not in schema_ids:
            schema_ids[m.schema] = writer.register_schema(m.schema, "jsonschema", schema_text(m.schema))
        if m.topic not in channel_ids:
            channel_ids[m.topic] = writer.register_channel(m.topic, "json", schema_ids[m.schema])
            sequence[m.topic] = 0
        data = json.dumps(m.data, separators=(",", ":"), allow_nan=False).encode("utf-8")
        channel = channel_ids[m.topic]
        writer.add_message(channel, log_time=m.ns, data=data, publish_time=m.ns, sequence=sequence[m.topic])
        sequence[m.topic] += 1
    writer.finish()  # type: ignore[no-untyped-call]  # mcap's Writer.finish has no annotations
    return buffer.getvalue()


def write_mcap(show: Show, path: str | os.PathLike[str], start_ns: int = 0) -> int:
    """Write the show's MCAP file to ``path`` atomically; returns its size in bytes."""
    data = mcap_bytes(show, start_ns)
    write_atomic_bytes(path, data)
    return len(data)


def _ns(t: float) -> int:
    return round(t * 1e9)


def _robot_scene(
    show: Show, start_ns: int, topic: str, looks: list[RobotLook], executed: bool, t0: float
) -> Iterator[Message]:
    t = t0
    while True:
        ns = start_ns + _ns(t)
        yield Message(topic, "foxglove.SceneUpdate", ns, msg.robots_update(ns, looks, executed))
        t += ROBOTS_REPUBLISH
        if t > show.duration + 1e-9:
            return


def _tracks(
    tracks: tuple[Track, ...], looks: dict[str, RobotLook], start_ns: int, prefix: str, tf_topic: str, executed: bool
) -> Iterator[Message]:
    # One transforms message per instant for all robots sampled then: the 3D panel reads one
    # topic, and it comes first among messages of the same instant.
    by_instant: dict[int, list[tuple[RobotLook, Track, int]]] = {}
    for track in tracks:
        look = looks[track.robot]
        for i, t in enumerate(track.t.tolist()):
            by_instant.setdefault(start_ns + _ns(t), []).append((look, track, i))
    for ns, entries in by_instant.items():
        yield Message(tf_topic, "foxglove.FrameTransforms", ns, msg.frame_transforms(ns, entries, executed))
    for track in tracks:
        look = looks[track.robot]
        pose_topic, state_topic = f"{prefix}/{look.slug}/pose", f"{prefix}/{look.slug}/state"
        for i, t in enumerate(track.t.tolist()):
            ns = start_ns + _ns(t)
            yield Message(pose_topic, "foxglove.PoseInFrame", ns, msg.pose_in_frame(ns, track, i))
            yield Message(state_topic, "ccr.RobotState", ns, msg.robot_state(ns, track, i))
