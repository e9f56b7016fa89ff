"""Show control and observers around one conductor, as the stage file asks for them.

``attach_observers(conductor, stage, plan)`` starts what the stage file names: the OSC server
(``[osc] listen``) that cues the conductor, OSC events out (``[osc.send] targets``), the live
stream to ``ccr view`` (``[live] url``) and the MCAP recording (``[live] record``); ``close()``
at the end stops them, ends the live run and writes the recording. ``ccr run``'s command calls
both around ``conductor.run()``.

One ``ccr run`` may run several conductors in turn (with ``--from-barrier``: the probe that asks
where the robots stand, the rehearsal drive, the show; a from-barrier cue starts that again). Its
OSC server stays up for all of them (:func:`start_show_control`): a :class:`CueRouter` passes each
cue to the conductor of the phase running then, and keeps a cue that comes between two phases for
the next one, so that no cue is lost in the moment between them.
"""

from __future__ import annotations

import logging
import sys
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

from ccr.targets.stage.events import ShowControl, Subscriber
from ccr.targets.stage.live import LiveFeed
from ccr.targets.stage.osc import OscAddresses, OscControl, OscEvents
from ccr.targets.stage.record import Recorder

__all__ = [
    "CueRouter",
    "Observers",
    "Phase",
    "ShowControlServer",
    "attach_observers",
    "start_show_control",
    "write_recording",
]

#: What a conductor of one ``ccr run`` does: asks the robots where they stand (``probe``), drives
#: them to a barrier's marks (``drive``), plays the show (``show``).
Phase = Literal["probe", "drive", "show"]
_PHASE_WORDS = {"probe": "while the robots are asked where they stand", "drive": "during the rehearsal drive"}


class _Conducted(ShowControl, Protocol):
    def subscribe(self, callback: Subscriber) -> None: ...

    def unsubscribe(self, callback: Subscriber) -> None: ...


class _OscSettings(Protocol):
    @property
    def listen(self) -> tuple[str, int]: ...

    @property
    def addresses(self) -> Mapping[str, str]: ...

    @property
    def send_targets(self) -> tuple[tuple[str, int], ...]: ...


class _LiveSettings(Protocol):
    @property
    def url(self) -> str | None: ...

    @property
    def record(self) -> Path | None: ...


class _Stage(Protocol):
    @property
    def osc(self) -> _OscSettings | None: ...

    @property
    def live(self) -> _LiveSettings: ...


class CueRouter:
    """Show control for a whole ``ccr run``: each cue goes to the conductor of the current phase.

    A cue that comes when no phase runs (between two, e.g. while a rehearsal drive is planned and
    verified) is kept and given to the next phase, in order. A go is the show's alone: during the
    probe or the drive (the robots are not on their marks yet) it is refused with a sentence, not
    kept for later, so that the show never starts on a go the technician gave before seeing the
    robots on their marks. Stop, emergency stop and from-barrier reach every phase.
    """

    def __init__(self, say: Callable[[str], None] | None = None) -> None:
        self.say = say or (lambda line: print(line, file=sys.stderr, flush=True))
        self._lock = threading.Lock()
        self._target: ShowControl | None = None
        self._phase: Phase = "show"
        self._held: list[tuple[str, int | None]] = []

    def attach(self, target: ShowControl, phase: Phase) -> None:
        """Route the cues to ``target`` from now on (and the cues kept since the last phase)."""
        with self._lock:
            self._target, self._phase = target, phase
            held, self._held = self._held, []
            for cue, argument in held:
                self._deliver(cue, argument)

    def detach(self, target: ShowControl) -> None:
        """``target``'s phase is over: keep the cues for the next one."""
        with self._lock:
            if self._target is target:
                self._target = None

    def go(self) -> None:
        """Start the show (the show's phase only)."""
        self._route("go", None)

    def stop(self) -> None:
        """Stop every robot (whatever the phase)."""
        self._route("stop", None)

    def estop(self) -> None:
        """Emergency stop (whatever the phase)."""
        self._route("estop", None)

    def from_barrier(self, index: int) -> None:
        """Rehearse from barrier ``index`` (whatever the phase)."""
        self._route("from_barrier", index)

    def _route(self, cue: str, argument: int | None) -> None:
        with self._lock:
            if self._target is None:
                self._held.append((cue, argument))
            else:
                self._deliver(cue, argument)

    def _deliver(self, cue: str, argument: int | None) -> None:
        target = self._target
        assert target is not None
        if cue == "go" and self._phase != "show":
            self.say(f"ccr: go {_PHASE_WORDS[self._phase]}: ignored (the robots are not on their marks yet); "
                     "send it again when the console says the show waits for it")
        elif cue == "go":
            target.go()
        elif cue == "stop":
            target.stop()
        elif cue == "estop":
            target.estop()
        elif cue == "from_barrier" and argument is not None:
            target.from_barrier(argument)


@dataclass
class ShowControlServer:
    """The OSC server of one ``ccr run`` and the router behind it; :meth:`close` at the run's end."""

    cues: CueRouter
    osc: OscControl | None = None

    def close(self) -> None:
        """Stop listening."""
        if self.osc is not None:
            self.osc.close()


def start_show_control(
    stage: _Stage, barriers: int, say: Callable[[str], None] | None = None
) -> ShowControlServer:
    """The stage file's OSC server (none without ``[osc]``) for a whole run of a show with
    ``barriers`` barriers; a ``ValueError`` when the port cannot be had."""
    cues = CueRouter(say)
    if stage.osc is None:
        return ShowControlServer(cues)
    return ShowControlServer(cues, _osc_server(cues, stage.osc, barriers))


@dataclass
class Observers:
    """What :func:`attach_observers` started; :meth:`close` stops it all (and writes the recording)."""

    conductor: _Conducted
    osc: OscControl | None = None
    osc_out: OscEvents | None = None
    live: LiveFeed | None = None
    recorder: Recorder | None = None
    say: Callable[[str], None] = field(default=lambda line: print(line, file=sys.stderr))
    cues: CueRouter | None = None

    def close(self) -> Path | None:
        """Stop show control and the observers; returns the recording's path when one was written.

        A recording that cannot be written is reported in one line (the show's result stands).
        """
        if self.osc is not None:
            self.osc.close()
        if self.cues is not None:
            self.cues.detach(self.conductor)
        for sub in (self.osc_out, self.live, self.recorder):
            if sub is not None:
                self.conductor.unsubscribe(sub)
        if self.osc_out is not None:
            self.osc_out.close()
        if self.live is not None:
            self.live.close()
        if self.recorder is not None:
            return write_recording(self.recorder, self.say)
        return None


def write_recording(recorder: Recorder, say: Callable[[str], None] | None = None) -> Path | None:
    """Write ``recorder``'s file and say so in one line (or why it could not be written)."""
    tell = say or (lambda line: print(line, file=sys.stderr))
    try:
        size = recorder.write()
    except OSError as exc:
        tell(f"ccr: error: cannot write the recording {recorder.path}: {exc.strerror or exc}")
        return None
    tell(f"recorded the run to {recorder.path} ({size / 1024:.0f} KiB; Foxglove opens it)")
    return recorder.path


def attach_observers(
    conductor: _Conducted,
    stage: _Stage,
    plan: Mapping[str, Any],
    say: Callable[[str], None] | None = None,
    *,
    cues: CueRouter | None = None,
    phase: Phase = "show",
    recorder: Recorder | None = None,
) -> Observers:
    """Start the stage file's show control and observers on ``conductor`` (see the module).

    ``plan`` is the plan.json document. With ``cues`` (the run's :func:`start_show_control`), the
    run's OSC server cues ``conductor`` as its ``phase`` (no server of its own). ``recorder``
    records into that recorder (one made before, e.g. holding a rehearsal drive) instead of a new
    one. A ``ValueError`` says what is wrong (an OSC port that is taken, a target that does not
    resolve) with nothing left running.
    """
    out = Observers(conductor) if say is None else Observers(conductor, say=say)
    try:
        if cues is not None:
            cues.attach(conductor, phase)
            out.cues = cues
        elif stage.osc is not None:
            out.osc = _osc_server(conductor, stage.osc, len(plan["barriers"]))
        if stage.osc is not None and stage.osc.send_targets:
            out.osc_out = OscEvents(stage.osc.send_targets)
            conductor.subscribe(out.osc_out)
        if stage.live.url is not None:
            out.live = LiveFeed(stage.live.url).start()
            conductor.subscribe(out.live)
        if recorder is None and stage.live.record is not None:
            recorder = Recorder(plan, stage.live.record)
        if recorder is not None:
            out.recorder = recorder
            conductor.subscribe(recorder)
    except ValueError:
        out.recorder = None  # nothing was recorded: write nothing
        out.close()
        raise
    # The OSC module logs its refusals; show them to the technician like the console's lines.
    if not logging.getLogger("ccr.stage").handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("ccr: %(message)s"))
        logging.getLogger("ccr.stage").addHandler(handler)
        logging.getLogger("ccr.stage").setLevel(logging.INFO)
    return out


def _osc_server(control: ShowControl, osc: _OscSettings, barriers: int) -> OscControl:
    addresses = OscAddresses.from_table(dict(osc.addresses))
    server = OscControl(control, osc.listen, addresses, barriers=barriers)
    try:
        return server.start()
    except OSError as exc:
        host, port = osc.listen
        raise ValueError(
            f"[osc] listen = \"{host}:{port}\": cannot listen there ({exc.strerror or exc}); "
            "is another ccr run (or QLab) using the port? choose another"
        ) from None
